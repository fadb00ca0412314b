#include "core/atomic_file.h"

#include <fstream>
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>

#include "core/error.h"
#include "testing/test_utils.h"

namespace drapelab {
namespace {

using drapelab::testing::TempDir;

int CountFiles(const std::filesystem::path& dir) {
  int n = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir)) ++n;
  return n;
}

TEST(AtomicOutput, WithoutCommitLeavesNothingBehind) {
  const auto dir = TempDir();
  {
    AtomicOutput out(dir / "result.csv");
    std::ofstream(out.temp_path()) << "half-written";
    EXPECT_EQ(out.temp_path().parent_path(), dir);
    EXPECT_FALSE(std::filesystem::exists(dir / "result.csv"));
    EXPECT_EQ(CountFiles(dir), 1);
  }
  EXPECT_EQ(CountFiles(dir), 0);
}

TEST(AtomicOutput, CommitReplacesTheFinalFile) {
  const auto dir = TempDir();
  std::ofstream(dir / "result.csv") << "old";
  {
    AtomicOutput out(dir / "result.csv");
    std::ofstream(out.temp_path()) << "new";
    out.Commit();
  }
  std::ifstream in(dir / "result.csv");
  std::string text;
  in >> text;
  EXPECT_EQ(text, "new");
  EXPECT_EQ(CountFiles(dir), 1);
}

TEST(AtomicOutput, MissingOutputFolderIsAnInputError) {
  const auto dir = TempDir();
  try {
    AtomicOutput out(dir / "no_such_folder" / "x.h5");
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("output folder"));
    EXPECT_THAT(e.what(), ::testing::HasSubstr("does not exist"));
  }
}

TEST(RequireReadableFile, NamesTheFileAndTheProblem) {
  const auto dir = TempDir();
  try {
    RequireReadableFile(dir / "missing.ply", "PLY file");
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), (dir / "missing.ply").string() + ": PLY file not found");
  }
  EXPECT_THROW(RequireReadableFile(dir, "PLY file"), InputError);  // a folder
}

TEST(RequireWritableOutput, NamesThePathTheOptionAndTheProblem) {
  const auto dir = TempDir();
  EXPECT_NO_THROW(RequireWritableOutput(dir / "mesh.h5", "--out"));
  EXPECT_EQ(drapelab::testing::InputErrorMessage(
                [&] { RequireWritableOutput(dir / "missing" / "o.png", "--overlay"); }),
            (dir / "missing" / "o.png").string() + ": --overlay output folder '" +
                (dir / "missing").string() + "' does not exist");
  EXPECT_EQ(drapelab::testing::InputErrorMessage([&] { RequireWritableOutput(dir, "--out"); }),
            dir.string() + ": --out is a folder, not a file");
  EXPECT_THAT(drapelab::testing::InputErrorMessage([&] { RequireWritableOutput("", "--csv"); }),
              ::testing::HasSubstr("--csv"));
  EXPECT_EQ(CountFiles(dir), 0);  // nothing created
}

TEST(RequireWritableFolder, AcceptsNewFoldersAndRejectsAFileInTheWay) {
  const auto dir = TempDir();
  EXPECT_NO_THROW(RequireWritableFolder(dir, "--out"));
  EXPECT_NO_THROW(RequireWritableFolder(dir / "a" / "b", "--out"));  // created later
  EXPECT_FALSE(std::filesystem::exists(dir / "a"));                  // not by the check
  std::ofstream(dir / "file") << "x";
  EXPECT_EQ(drapelab::testing::InputErrorMessage(
                [&] { RequireWritableFolder(dir / "file" / "sub", "--debug-dir"); }),
            (dir / "file" / "sub").string() + ": --debug-dir cannot be created: '" +
                (dir / "file").string() + "' is a file");
  EXPECT_THROW(RequireWritableFolder(dir / "file", "--out"), InputError);
}

TEST(RequireWritableOutput, RejectsAReadOnlyFolder) {
  if (::geteuid() == 0) GTEST_SKIP() << "root may write into read-only folders";
  const auto dir = TempDir();
  std::filesystem::create_directory(dir / "ro");
  std::filesystem::permissions(
      dir / "ro", std::filesystem::perms::owner_read | std::filesystem::perms::owner_exec);
  EXPECT_THAT(drapelab::testing::InputErrorMessage(
                  [&] { RequireWritableOutput(dir / "ro" / "m.h5", "--out"); }),
              ::testing::HasSubstr("is not writable"));
  EXPECT_THROW(RequireWritableFolder(dir / "ro" / "new", "--out"), InputError);
  std::filesystem::permissions(dir / "ro", std::filesystem::perms::owner_all);
}

// /proc lets root pass access(W_OK) but creates no file: the check used to accept it, and the
// command failed at that output with the earlier ones already written.
TEST(RequireWritableOutput, RejectsAFolderWhereNoFileCanBeCreated) {
  if (!std::filesystem::exists("/proc/self")) GTEST_SKIP() << "no /proc";
  EXPECT_THAT(drapelab::testing::InputErrorMessage(
                  [] { RequireWritableOutput("/proc/o.png", "--overlay"); }),
              ::testing::HasSubstr("--overlay output folder '/proc' is not writable"));
  EXPECT_THAT(
      drapelab::testing::InputErrorMessage([] { RequireWritableFolder("/proc/new", "--export"); }),
      ::testing::HasSubstr("--export folder '/proc' is not writable"));
}

// The audit's cases: an output that is an input, or another output, or a device, exited 0 with the
// input overwritten, one output lost, or /dev/full replaced by a regular file.
TEST(RequireSeparateOutputs, RefusesAnOutputThatIsAnInputNamingBothOptions) {
  const auto dir = TempDir();
  std::ofstream(dir / "scene.json") << "{}";
  const auto scene = dir / "scene.json";
  EXPECT_NO_THROW(RequireSeparateOutputs({{scene, "--scene"}},
                                         {{dir / "r.h5", "--out"}, {dir / "v.csv", "--csv"}}));
  EXPECT_EQ(drapelab::testing::InputErrorMessage([&] {
              RequireSeparateOutputs({{scene, "--scene"}}, {{scene, "--out"}});
            }),
            scene.string() + ": --out is the same file as the --scene input '" + scene.string() +
                "'; give the output another path");
  // The same file under another name: a detour through a folder, a symbolic link, a hard link.
  std::filesystem::create_directory(dir / "sub");
  std::filesystem::create_symlink(scene, dir / "link.json");
  std::filesystem::create_hard_link(scene, dir / "hard.json");
  for (const std::filesystem::path& other :
       {dir / "sub" / ".." / "scene.json", dir / "link.json", dir / "hard.json"}) {
    const std::string message = drapelab::testing::InputErrorMessage([&] {
      RequireSeparateOutputs({{scene, "--scene"}}, {{other, "--out"}});
    });
    EXPECT_THAT(message, ::testing::HasSubstr("--out is the same file as the --scene input"))
        << other;
  }
  // A relative path and the absolute one.
  const auto cwd = std::filesystem::current_path();
  std::filesystem::current_path(dir);
  const std::string relative = drapelab::testing::InputErrorMessage([&] {
    RequireSeparateOutputs({{scene, "--capture"}}, {{"scene.json", "--overlay"}});
  });
  std::filesystem::current_path(cwd);
  EXPECT_THAT(relative, ::testing::HasSubstr("--overlay is the same file as the --capture input"));
  // Options not given (empty paths) are skipped.
  EXPECT_NO_THROW(RequireSeparateOutputs({{"", "--calib"}, {scene, "--scene"}},
                                         {{"", "--csv"}, {"", "--ply"}, {dir / "r.h5", "--out"}}));
  std::ifstream in(scene);
  std::string text;
  in >> text;
  EXPECT_EQ(text, "{}");  // the check writes nothing
}

TEST(RequireSeparateOutputs, RefusesTwoOutputsOfOneFile) {
  const auto dir = TempDir();
  // Neither exists yet.
  EXPECT_EQ(drapelab::testing::InputErrorMessage([&] {
              RequireSeparateOutputs({}, {{dir / "r.h5", "--out"}, {dir / "r.h5", "--csv"}});
            }),
            (dir / "r.h5").string() + ": --csv is the same file as the --out output '" +
                (dir / "r.h5").string() + "'; give each output its own path");
  EXPECT_THAT(drapelab::testing::InputErrorMessage([&] {
                RequireSeparateOutputs({}, {{dir / "d.json", "--out"},
                                            {dir / "s.png", "--picture"},
                                            {dir / "." / "d.json", "--profile"}});
              }),
              ::testing::HasSubstr("--profile is the same file as the --out output"));
}

TEST(RequireSeparateOutputs, RefusesAnOutputThatIsNoRegularFile) {
  const auto dir = TempDir();
  EXPECT_EQ(drapelab::testing::InputErrorMessage([&] {
              RequireSeparateOutputs({}, {{dir, "--out"}});
            }),
            dir.string() + ": --out is a folder, not a file");
  ASSERT_EQ(::mkfifo((dir / "fifo").c_str(), 0600), 0);
  EXPECT_EQ(drapelab::testing::InputErrorMessage([&] {
              RequireSeparateOutputs({}, {{dir / "fifo", "--csv"}});
            }),
            (dir / "fifo").string() + ": --csv is a fifo, not a regular file");
  // (The check only looks at the device: it writes nothing.)
  if (std::filesystem::exists("/dev/full")) {
    EXPECT_EQ(drapelab::testing::InputErrorMessage([&] {
                RequireSeparateOutputs({}, {{"/dev/full", "--out"}});
              }),
              "/dev/full: --out is a character device, not a regular file");
  }
  EXPECT_TRUE(std::filesystem::is_fifo(dir / "fifo"));
}

TEST(RequireSeparateOutputs, RefusesAnOutputFolderThatIsAnInputOrAnOutputFile) {
  const auto dir = TempDir();
  std::ofstream(dir / "mesh.h5") << "x";
  // An existing folder, or one to be created, is fine as an output folder.
  EXPECT_NO_THROW(RequireSeparateOutputs({{dir / "mesh.h5", "--mesh"}}, {}, {{dir, "--out"}}));
  EXPECT_NO_THROW(RequireSeparateOutputs({{dir / "mesh.h5", "--mesh"}}, {{dir / "r.h5", "--out"}},
                                         {{dir / "frames", "--ply-frames"}}));
  EXPECT_EQ(
      drapelab::testing::InputErrorMessage([&] {
        RequireSeparateOutputs({{dir / "mesh.h5", "--mesh"}}, {}, {{dir / "mesh.h5", "--out"}});
      }),
      (dir / "mesh.h5").string() + ": the --out output folder is the same path as the " +
          "--mesh input '" + (dir / "mesh.h5").string() + "'");
  EXPECT_THAT(
      drapelab::testing::InputErrorMessage([&] {
        RequireSeparateOutputs({}, {{dir / "cap.h5", "--out"}}, {{dir / "cap.h5/", "--export"}});
      }),
      ::testing::HasSubstr("the --export output folder is the same path as the --out "
                           "output"));
}

TEST(AtomicOutput, RefusesToReplaceAFifo) {
  const auto dir = TempDir();
  ASSERT_EQ(::mkfifo((dir / "fifo").c_str(), 0600), 0);
  EXPECT_EQ(drapelab::testing::InputErrorMessage([&] { AtomicOutput out(dir / "fifo"); }),
            (dir / "fifo").string() + ": the output is a fifo, not a regular file");
  EXPECT_EQ(
      drapelab::testing::InputErrorMessage([&] { WriteTextFileAtomically(dir / "fifo", "text"); }),
      (dir / "fifo").string() + ": the output is a fifo, not a regular file");
  EXPECT_THAT(drapelab::testing::InputErrorMessage(
                  [&] { RequireWritableOutput(dir / "fifo", "--profile"); }),
              ::testing::HasSubstr("--profile is a fifo, not a regular file"));
  EXPECT_TRUE(std::filesystem::is_fifo(dir / "fifo"));
  EXPECT_EQ(CountFiles(dir), 1);
}

}  // namespace
}  // namespace drapelab
