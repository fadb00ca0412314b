#pragma once
/// Write-to-temporary-then-rename, so that a crash or an error never leaves a half-written
/// output file (DESIGN.md "Nothing is half-written").
#include <filesystem>
#include <string>
#include <vector>

namespace drapelab {

/// Usage:
///   AtomicOutput out(path);            // reserves "<path>.tmp-<pid>-<n>" in the same folder
///   Write(out.temp_path());            // write everything to the temporary name
///   out.Commit();                      // rename onto `path`
/// If Commit() is not reached the destructor deletes the temporary file.
class AtomicOutput {
 public:
  explicit AtomicOutput(std::filesystem::path final_path);
  ~AtomicOutput();
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  const std::filesystem::path& temp_path() const { return temp_path_; }
  const std::filesystem::path& final_path() const { return final_path_; }
  /// Renames the temporary file onto the final path. Throws InputError if that fails.
  void Commit();

 private:
  std::filesystem::path final_path_;
  std::filesystem::path temp_path_;
  bool committed_ = false;
};

/// Writes `text` to `path` through an AtomicOutput; throws InputError naming `path` when the
/// write fails.
void WriteTextFileAtomically(const std::filesystem::path& path, const std::string& text);

/// Throws InputError naming `path` unless it exists and is a regular, readable file.
void RequireReadableFile(const std::filesystem::path& path, const std::string& what);

/// Checks, before any work is done, that an output file can be written at `path`: the path is
/// not a folder nor any other file that is not a regular file (a device such as /dev/full, a
/// fifo: the rename of an atomic write would replace it), and its folder exists and is writable. A
/// command with several outputs checks them all first, so that a mistyped later path does not leave
/// the earlier outputs written and the command failed. Throws InputError naming `path` and `what`
/// (e.g. "--overlay").
void RequireWritableOutput(const std::filesystem::path& path, const std::string& what);

/// The same for an output folder, created by the command if missing: an existing `dir` must be a
/// writable folder; otherwise the nearest existing folder above it must be writable (and no file
/// may stand in the way). Creates nothing. Throws InputError naming `dir` and `what`.
void RequireWritableFolder(const std::filesystem::path& dir, const std::string& what);

/// A path a command was given, and the option that gave it (for the messages).
struct PathOption {
  std::filesystem::path path;  ///< empty: the option was not given (skipped)
  std::string option;          ///< e.g. "--out"
};

/// Checks, before any work is done, that no output of a command destroys one of its own files:
///  - an output file may not be the same file as an input (`simulate --out` the `--scene` file)
///    nor as another output file (`--csv` the `--out` file);
///  - an output file that exists must be a regular file: not a folder, a device (/dev/full) or a
///    fifo, which the rename of an atomic write would replace;
///  - an output folder (created by the command) may not be an input or an output file either.
/// Two paths are the same when std::filesystem::equivalent says so (both exist: also hard links)
/// or their std::filesystem::weakly_canonical forms are equal (symbolic links resolved, also for
/// paths not created yet). Output folders otherwise keep their own checks
/// (RequireWritableFolder). Throws InputError naming both paths and both options.
void RequireSeparateOutputs(const std::vector<PathOption>& inputs,
                            const std::vector<PathOption>& output_files,
                            const std::vector<PathOption>& output_folders = {});

}  // namespace drapelab
