#include "testing/test_utils.h"

#include <array>
#include <cstdio>
#include <unistd.h>

#include <sys/wait.h>

namespace drapelab::testing {

std::filesystem::path SourceDir() {
  return DRAPELAB_SOURCE_DIR;
}
std::filesystem::path Executable() {
  return DRAPELAB_EXECUTABLE;
}

std::filesystem::path TempDir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "global";
  for (char& c : name) {
    if (c == '/') c = '_';
  }
  const auto dir = std::filesystem::path(DRAPELAB_BINARY_DIR) / "test_tmp" /
                   (name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

CommandResult RunShell(const std::string& command) {
  CommandResult result;
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return result;
  std::array<char, 4096> buffer{};
  size_t n = 0;
  while ((n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0)
    result.output.append(buffer.data(), n);
  const int status = ::pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

CommandResult RunDrapelab(const std::string& args) {
  return RunShell(ShellQuote(Executable()) + " " + args);
}

std::string ShellQuote(const std::filesystem::path& path) {
  return "'" + path.string() + "'";
}

}  // namespace drapelab::testing
