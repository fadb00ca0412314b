#pragma once
/// Write-to-temporary-then-rename, so that a crash or an error never leaves a half-written
/// output file (DESIGN.md "Nothing is half-written").
#include <filesystem>
#include <string>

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

}  // namespace drapelab
