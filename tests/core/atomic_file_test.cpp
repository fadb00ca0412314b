#include "core/atomic_file.h"

#include <fstream>
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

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

}  // namespace
}  // namespace drapelab
