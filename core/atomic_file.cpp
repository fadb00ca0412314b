#include "core/atomic_file.h"

#include <atomic>
#include <fstream>
#include <system_error>
#include <unistd.h>

#include "core/error.h"

namespace drapelab {

namespace {
std::atomic<int> g_temp_counter{0};  // Only makes temporary names unique within a process.
}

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

}  // namespace drapelab
