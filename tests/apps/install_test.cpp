// The exported CMake package works: install drapelab to a temporary prefix, then configure, build
// and run a consumer project (tests/install/consumer) that does find_package(drapelab).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/videoio.hpp>

#include "testing/test_utils.h"

namespace drapelab {
namespace {

using drapelab::testing::SourceDir;
using drapelab::testing::TempDir;

using Result = drapelab::testing::CommandResult;
using drapelab::testing::RunShell;
const auto Quote = drapelab::testing::ShellQuote;

TEST(Install, FindPackageWorksFromAConsumerProject) {
  const auto dir = TempDir();
  const auto prefix = dir / "prefix";
  const auto build = dir / "consumer-build";
  const Result install =
      RunShell("cmake --install " + Quote(DRAPELAB_BINARY_DIR) + " --prefix " + Quote(prefix));
  ASSERT_EQ(install.exit_code, 0) << install.output;
  EXPECT_TRUE(
      std::filesystem::exists(prefix / "lib" / "cmake" / "drapelab" / "drapelabConfig.cmake") ||
      std::filesystem::exists(prefix / "lib64" / "cmake" / "drapelab" / "drapelabConfig.cmake") ||
      std::filesystem::exists(prefix / "lib" / "x86_64-linux-gnu" / "cmake" / "drapelab" /
                              "drapelabConfig.cmake"))
      << install.output;
  EXPECT_TRUE(std::filesystem::exists(prefix / "include" / "drapelab" / "core" / "mesh_io.h"));
  EXPECT_TRUE(std::filesystem::exists(prefix / "bin" / "drapelab"));

  const Result configure = RunShell(
      "cmake -S " + Quote(SourceDir() / "tests" / "install" / "consumer") + " -B " + Quote(build) +
      " -DCMAKE_BUILD_TYPE=Release" + " -DCMAKE_PREFIX_PATH=" + Quote(prefix));
  ASSERT_EQ(configure.exit_code, 0) << configure.output;
  const Result compile = RunShell("cmake --build " + Quote(build));
  ASSERT_EQ(compile.exit_code, 0) << compile.output;
  const Result run = RunShell(Quote(build / "consumer") + " " + Quote(dir));
  EXPECT_EQ(run.exit_code, 0) << run.output;
  // FromRectangle(0.42, 0.5, 0.02): 22 × 26 vertices, 2 · 21 · 25 triangles.
  EXPECT_EQ(run.output, "consumer ok 572 1050\n");
  // The installed CLI runs too.
  const Result version = RunShell(Quote(prefix / "bin" / "drapelab") + " --version");
  EXPECT_EQ(version.exit_code, 0) << version.output;
  EXPECT_THAT(version.output, ::testing::StartsWith("drapelab "));

  // The installed CLI opens videos through its installed plugin (found from its own folder).
  std::filesystem::path plugin;
  for (const char* libdir : {"lib", "lib64", "lib/x86_64-linux-gnu"})
    if (std::filesystem::exists(prefix / libdir / "drapelab" / "drapelab_video.so"))
      plugin = prefix / libdir / "drapelab" / "drapelab_video.so";
  ASSERT_FALSE(plugin.empty()) << install.output;
  const auto video = dir / "sbs.avi";
  {
    cv::VideoWriter w(video.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10,
                      cv::Size(128, 48));
    ASSERT_TRUE(w.isOpened());
    w.write(cv::Mat(48, 128, CV_8UC3, cv::Scalar::all(90)));
  }
  const Result opened =
      RunShell("LD_DEBUG=files " + Quote(prefix / "bin" / "drapelab") + " capture --sbs-video " +
               Quote(video) + " --rectified --out " + Quote(dir / "cap.h5"));
  EXPECT_THAT(opened.output, ::testing::HasSubstr("file=" + plugin.string() + " "))
      << opened.output.substr(0, 4000);
}

}  // namespace
}  // namespace drapelab
