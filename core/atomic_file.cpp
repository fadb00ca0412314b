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

/// What a file that is not a regular file is, for the messages ("a character device").
const char* FileKindName(std::filesystem::file_type type) {
  switch (type) {
    case std::filesystem::file_type::directory:
      return "a folder";
    case std::filesystem::file_type::character:
      return "a character device";
    case std::filesystem::file_type::block:
      return "a block device";
    case std::filesystem::file_type::fifo:
      return "a fifo";
    case std::filesystem::file_type::socket:
      return "a socket";
    default:
      return "not a regular file";
  }
}

/// The type of the file at `path` (symbolic links followed); not_found when there is none.
std::filesystem::file_type TypeOf(const std::filesystem::path& path) {
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(path, ec);
  return ec ? std::filesystem::file_type::not_found : status.type();
}

/// Refuses an existing `path` that is not a regular file (for an output file `what`).
void RequireRegularOrAbsent(const std::filesystem::path& path, const std::string& what) {
  const std::filesystem::file_type type = TypeOf(path);
  if (type == std::filesystem::file_type::not_found || type == std::filesystem::file_type::regular)
    return;
  // The same message as RequireWritableOutput's for a folder.
  DRAPELAB_CHECK_INPUT(type != std::filesystem::file_type::directory,
                       path.string() << ": " << what << " is a folder, not a file");
  throw InputError(path.string() + ": " + what + " is " + FileKindName(type) +
                   ", not a regular file");
}

/// The path with symbolic links resolved as far as it exists, absolute and normalised.
std::filesystem::path ComparablePath(const std::filesystem::path& path) {
  std::error_code ec;
  std::filesystem::path absolute = std::filesystem::absolute(path, ec);
  if (ec) absolute = path;
  std::filesystem::path canonical = std::filesystem::weakly_canonical(absolute, ec);
  if (ec) canonical = absolute.lexically_normal();
  // "dir/" and "dir" name one folder.
  if (!canonical.has_filename() && canonical.has_parent_path() &&
      canonical != canonical.root_path())
    canonical = canonical.parent_path();
  return canonical;
}

/// Whether `a` and `b` name one file: the same inode when both exist, else the same path once
/// symbolic links are resolved.
bool SameFile(const std::filesystem::path& a, const std::filesystem::path& b) {
  std::error_code ec;
  if (std::filesystem::exists(a, ec) && std::filesystem::exists(b, ec)) {
    const bool same = std::filesystem::equivalent(a, b, ec);
    if (!ec) return same;
  }
  return ComparablePath(a) == ComparablePath(b);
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
  // The rename would replace a device (/dev/full) or a fifo with a regular file.
  const std::filesystem::file_type type = TypeOf(final_path_);
  DRAPELAB_CHECK_INPUT(type == std::filesystem::file_type::not_found ||
                           type == std::filesystem::file_type::regular ||
                           type == std::filesystem::file_type::directory,
                       final_path_.string()
                           << ": the output is " << FileKindName(type) << ", not a regular file");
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
  RequireRegularOrAbsent(path, what);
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

void RequireSeparateOutputs(const std::vector<PathOption>& inputs,
                            const std::vector<PathOption>& output_files,
                            const std::vector<PathOption>& output_folders) {
  for (size_t k = 0; k < output_files.size(); ++k) {
    const PathOption& out = output_files[k];
    if (out.path.empty()) continue;
    for (const PathOption& in : inputs) {
      DRAPELAB_CHECK_INPUT(in.path.empty() || !SameFile(out.path, in.path),
                           out.path.string() << ": " << out.option << " is the same file as the "
                                             << in.option << " input '" << in.path.string()
                                             << "'; give the output another path");
    }
    for (size_t e = 0; e < k; ++e) {
      const PathOption& earlier = output_files[e];
      DRAPELAB_CHECK_INPUT(earlier.path.empty() || !SameFile(out.path, earlier.path),
                           out.path.string()
                               << ": " << out.option << " is the same file as the "
                               << earlier.option << " output '" << earlier.path.string()
                               << "'; give each output its own path");
    }
    RequireRegularOrAbsent(out.path, out.option);
  }
  for (size_t k = 0; k < output_folders.size(); ++k) {
    const PathOption& dir = output_folders[k];
    if (dir.path.empty()) continue;
    for (const PathOption& in : inputs) {
      DRAPELAB_CHECK_INPUT(in.path.empty() || !SameFile(dir.path, in.path),
                           dir.path.string() << ": the " << dir.option
                                             << " output folder is the same path as the "
                                             << in.option << " input '" << in.path.string() << "'");
    }
    for (const PathOption& file : output_files) {
      DRAPELAB_CHECK_INPUT(
          file.path.empty() || !SameFile(dir.path, file.path),
          dir.path.string() << ": the " << dir.option << " output folder is the same path as the "
                            << file.option << " output '" << file.path.string() << "'");
    }
    for (size_t e = 0; e < k; ++e) {
      const PathOption& earlier = output_folders[e];
      DRAPELAB_CHECK_INPUT(earlier.path.empty() || !SameFile(dir.path, earlier.path),
                           dir.path.string() << ": the " << dir.option
                                             << " output folder is the same path as the "
                                             << earlier.option << " output folder");
    }
  }
}

}  // namespace drapelab
