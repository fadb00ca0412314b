// drapelab inspect and the top-level CLI flags, run as a user would (through the shell).
#include <fstream>
#include <random>
#include <regex>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/cloth_mesh.h"
#include "datasets/h5_store.h"
#include "testing/test_utils.h"

namespace drapelab {
namespace {

using drapelab::testing::RunDrapelab;
using drapelab::testing::SourceDir;
using drapelab::testing::TempDir;
using ::testing::HasSubstr;
using ::testing::MatchesRegex;

std::string Quote(const std::filesystem::path& path) {
  std::string quoted = "'";
  quoted += path.string();
  quoted += '\'';
  return quoted;
}

int Lines(const std::string& text) {
  return static_cast<int>(std::count(text.begin(), text.end(), '\n'));
}

bool PythonHasH5py() {
  return std::system("/usr/bin/python3 -c 'import h5py, numpy' >/dev/null 2>&1") == 0;
}

TEST(Inspect, ListsEveryDatasetOfAFileWrittenByH5py) {
  if (!PythonHasH5py()) GTEST_SKIP() << "/usr/bin/python3 has no h5py";
  const auto dir = TempDir();
  const auto path = dir / "from_python.h5";
  std::ofstream(dir / "write.py") << R"(
import sys, h5py, numpy as np
with h5py.File(sys.argv[1], 'w') as f:
    f.attrs['creator'] = 'h5py'
    d = f.create_dataset('measurements/depth', data=np.zeros((48, 64), np.float32),
                         chunks=(16, 64), compression='gzip')
    d.attrs['units'] = 'm'
    f['measurements/ids'] = np.arange(12, dtype=np.int64).reshape(3, 4)
    f['measurements/ids'].attrs['scale'] = np.array([1.5, 2.5])
    f['flags'] = np.array([1, 0, 1], np.uint8)
    f['note'] = 'hello'
)";
  ASSERT_EQ(
      std::system(("/usr/bin/python3 " + Quote(dir / "write.py") + " " + Quote(path)).c_str()), 0);
  const auto result = RunDrapelab("inspect " + Quote(path));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  const std::string& out = result.output;
  EXPECT_THAT(out, HasSubstr(path.string() + ": HDF5 file\n"));
  EXPECT_THAT(out, MatchesRegex("(.|\n)*\n/ +group +creator=h5py\n(.|\n)*"));
  EXPECT_THAT(out, MatchesRegex("(.|\n)*\n/measurements +group\n(.|\n)*"));
  EXPECT_THAT(out,
              MatchesRegex("(.|\n)*\n/measurements/depth +float32 \\(48, 64\\) +units=m\n(.|\n)*"));
  EXPECT_THAT(
      out,
      MatchesRegex("(.|\n)*\n/measurements/ids +int64 \\(3, 4\\) +scale=\\[1.5, 2.5\\]\n(.|\n)*"));
  EXPECT_THAT(out, MatchesRegex("(.|\n)*\n/flags +uint8 \\(3,\\)\n(.|\n)*"));
  EXPECT_THAT(out, MatchesRegex("(.|\n)*\n/note +string \\(\\)\n(.|\n)*"));
  EXPECT_EQ(Lines(out), 1 + 6);  // header + six objects
}

TEST(Inspect, ShowsShapesDtypesUnitsAndSchemaOfADrapelabFile) {
  const auto path = TempDir() / "mesh.h5";
  datasets::WriteMeshFile(path, ClothMesh::FromGrid(21, 25, 0.02, 0.02));
  const auto result = RunDrapelab("inspect " + Quote(path));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr(": HDF5 file, drapelab schema version 1\n"));
  EXPECT_THAT(result.output,
              MatchesRegex("(.|\n)*\n/mesh/uv +float64 \\(525, 2\\) +units=m\n(.|\n)*"));
  EXPECT_THAT(result.output,
              MatchesRegex("(.|\n)*\n/mesh/triangles +int32 \\(960, 3\\) +units=1\n(.|\n)*"));
  EXPECT_THAT(result.output,
              MatchesRegex("(.|\n)*\n/mesh/valid +uint8 \\(525,\\) +units=1\n(.|\n)*"));
}

// Exit code 2 and one line naming the file and the problem.
void ExpectOneLineInputError(const std::string& args, const std::string& expected) {
  const auto result = RunDrapelab(args);
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_EQ(Lines(result.output), 1) << result.output;
  EXPECT_THAT(result.output, HasSubstr(expected));
}

TEST(Inspect, MissingCorruptAndTruncatedFilesExitWith2AndOneLine) {
  const auto dir = TempDir();
  ExpectOneLineInputError("inspect " + Quote(dir / "missing.h5"),
                          (dir / "missing.h5").string() + ": HDF5 file not found");
  {
    std::mt19937 rng(5);
    std::ofstream out(dir / "random.h5", std::ios::binary);
    for (int k = 0; k < 10000; ++k) out.put(static_cast<char>(rng()));
  }
  ExpectOneLineInputError("inspect " + Quote(dir / "random.h5"),
                          (dir / "random.h5").string() + ": not an HDF5 file");
  datasets::WriteMeshFile(dir / "good.h5", ClothMesh::FromRectangle(0.4, 0.4, 0.01));
  std::filesystem::copy_file(dir / "good.h5", dir / "cut.h5");
  std::filesystem::resize_file(dir / "cut.h5", std::filesystem::file_size(dir / "good.h5") / 2);
  ExpectOneLineInputError("inspect " + Quote(dir / "cut.h5"), (dir / "cut.h5").string() + ": ");
  ExpectOneLineInputError("inspect " + Quote(dir / "cut.h5"), "truncated");
  ExpectOneLineInputError("inspect " + Quote(dir), "is not a regular file");
}

TEST(Inspect, UsageErrorsExitWith2AndHelpWorks) {
  EXPECT_EQ(RunDrapelab("inspect").exit_code, 2);
  EXPECT_EQ(RunDrapelab("inspect a.h5 b.h5").exit_code, 2);
  const auto help = RunDrapelab("inspect --help");
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_THAT(help.output, HasSubstr("shape, dtype, units"));
}

// The version printed is the one the top-level CMakeLists.txt declares.
TEST(Cli, VersionFlagPrintsTheProjectVersion) {
  std::ifstream in(SourceDir() / "CMakeLists.txt");
  const std::string cmake((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::smatch match;
  ASSERT_TRUE(
      std::regex_search(cmake, match, std::regex(R"(project\(drapelab VERSION ([0-9.]+))")));
  const auto result = RunDrapelab("--version");
  EXPECT_EQ(result.exit_code, 0);
  EXPECT_EQ(result.output, "drapelab " + match[1].str() + "\n");
}

TEST(Cli, HelpListsInspectAndUnknownSubcommandsExitWith2) {
  const auto help = RunDrapelab("--help");
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_THAT(help.output, HasSubstr("inspect"));
  EXPECT_EQ(RunDrapelab("no-such-command").exit_code, 2);
  EXPECT_EQ(RunDrapelab("").exit_code, 2);
}

}  // namespace
}  // namespace drapelab
