// The CLI's start-up (bench/results/io.md "Start-up of the CLI"): drapelab links neither
// OpenCV's videoio (GStreamer, FFmpeg, ...; reached through the video plugin only when a video
// or a camera is opened) nor imgcodecs (GDAL, GDCM, ...; images go through capture/image_io.h).
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "testing/test_utils.h"

namespace drapelab {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

TEST(Startup, CliLoadsNeitherVideoioNorImgcodecs) {
  // What the dynamic loader maps at start-up (what ldd prints).
  const auto r =
      testing::RunShell("LD_TRACE_LOADED_OBJECTS=1 " + testing::ShellQuote(testing::Executable()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("libopencv_core"));
  for (const char* heavy : {"libopencv_videoio", "libopencv_imgcodecs", "libgstreamer",
                            "libavcodec", "libgdal", "libgdcm", "drapelab_video"})
    EXPECT_THAT(r.output, Not(HasSubstr(heavy))) << heavy;
}

TEST(Startup, VersionDoesNotOpenTheVideoPlugin) {
  // LD_DEBUG=files lists every object loaded, dlopen'ed ones included.
  const auto r = testing::RunShell("LD_DEBUG=files " + testing::ShellQuote(testing::Executable()) +
                                   " --version");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("drapelab "));
  EXPECT_THAT(r.output, Not(HasSubstr("drapelab_video.so")));
  EXPECT_THAT(r.output, Not(HasSubstr("libopencv_videoio")));
}

}  // namespace
}  // namespace drapelab
