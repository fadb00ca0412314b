#include "core/atomic_file.h"

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <fstream>
#include <system_error>
#include <unistd.h>

#include "core/error.h"

namespace drapelab {

namespace {
std::atomic<int> g_temp_counter{0};  // Only makes temporary names unique within a process.

/// Whether a file can be created in `folder`: creates one and removes it. access() does not tell
/// for root, who passes it also where creating fails (/proc, an NFS export squashing root); the
/// command then failed at its second output with the first one written.
bool CanCreateFileIn(const std::filesystem::path& folder, std::string* error) {
  std::string name(".drapelab-write-check-");
  name.append(std::to_string(::getpid())).append("-").append(std::to_string(g_temp_counter++));
  const std::filesystem::path probe = folder / name;
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL, 0600);
  if (fd < 0) {
    *error = std::strerror(errno);
    return false;
  }
  ::close(fd);
  ::unlink(probe.c_str());
  return true;
}
}  // namespace

AtomicOutput::AtomicOutput(std::filesystem::path final_path) : final_path_(std::move(final_path)) {
  DRAPELAB_CHECK_INPUT(!final_path_.empty(), "output path is empty");
  const auto parent =
      final_path_.has_parent_path() ? final_path_.parent_path() : std::filesystem::path(".");
  std::error_code ec;
  DRAPELAB_CHECK_INPUT(std::filesystem::is_directory(parent, ec),
                       final_path_.string()
                           << ": output folder '" << parent.string() << "' does not exist");
  // Built with append(): GCC 12 warns falsely (-Wrestrict) on "literal" + std::string.
  std::string name(".");
  name.append(final_path_.filename().string())
      .append(".tmp-")
      .append(std::to_string(::getpid()))
      .append("-")
      .append(std::to_string(g_temp_counter++));
  temp_path_ = parent / name;
}

AtomicOutput::~AtomicOutput() {
  if (!committed_) {
    std::error_code ec;
    std::filesystem::remove(temp_path_, ec);
  }
}

void AtomicOutput::Commit() {
  std::error_code ec;
  std::filesystem::rename(temp_path_, final_path_, ec);
  DRAPELAB_CHECK_INPUT(!ec, final_path_.string() << ": cannot write output: " << ec.message());
  committed_ = true;
}

void WriteTextFileAtomically(const std::filesystem::path& path, const std::string& text) {
  AtomicOutput out(path);
  {
    std::ofstream f(out.temp_path(), std::ios::binary);
    DRAPELAB_CHECK_INPUT(f.good(), path.string() << ": cannot write");
    f << text;
    f.close();
    DRAPELAB_CHECK_INPUT(f.good(), path.string() << ": write failed");
  }
  out.Commit();
}

void RequireReadableFile(const std::filesystem::path& path, const std::string& what) {
  std::error_code ec;
  DRAPELAB_CHECK_INPUT(std::filesystem::exists(path, ec), path.string()
                                                              << ": " << what << " not found");
  DRAPELAB_CHECK_INPUT(std::filesystem::is_regular_file(path, ec),
                       path.string() << ": " << what << " is not a regular file");
  std::ifstream probe(path, std::ios::binary);
  DRAPELAB_CHECK_INPUT(probe.good(), path.string()
                                         << ": " << what << " cannot be opened for reading");
}

void RequireWritableOutput(const std::filesystem::path& path, const std::string& what) {
  DRAPELAB_CHECK_INPUT(!path.empty(), what << ": output path is empty");
  std::error_code ec;
  DRAPELAB_CHECK_INPUT(!std::filesystem::is_directory(path, ec),
                       path.string() << ": " << what << " is a folder, not a file");
  const auto parent = path.has_parent_path() ? path.parent_path() : std::filesystem::path(".");
  DRAPELAB_CHECK_INPUT(
      std::filesystem::is_directory(parent, ec),
      path.string() << ": " << what << " output folder '" << parent.string() << "' does not exist");
  std::string error = "permission denied";
  DRAPELAB_CHECK_INPUT(
      ::access(parent.c_str(), W_OK | X_OK) == 0 && CanCreateFileIn(parent, &error),
      path.string() << ": " << what << " output folder '" << parent.string()
                    << "' is not writable (" << error << ")");
}

void RequireWritableFolder(const std::filesystem::path& dir, const std::string& what) {
  DRAPELAB_CHECK_INPUT(!dir.empty(), what << ": output folder is empty");
  std::error_code ec;
  // The folder itself, or the nearest ancestor that exists.
  std::filesystem::path existing = dir;
  while (!std::filesystem::exists(existing, ec) && existing.has_parent_path() &&
         existing.parent_path() != existing)
    existing = existing.parent_path();
  if (!std::filesystem::exists(existing, ec)) existing = ".";
  DRAPELAB_CHECK_INPUT(std::filesystem::is_directory(existing, ec),
                       dir.string() << ": " << what << " cannot be created: '" << existing.string()
                                    << "' is a file");
  std::string error = "permission denied";
  DRAPELAB_CHECK_INPUT(
      ::access(existing.c_str(), W_OK | X_OK) == 0 && CanCreateFileIn(existing, &error),
      dir.string() << ": " << what << " folder '" << existing.string() << "' is not writable ("
                   << error << ")");
}

}  // namespace drapelab
