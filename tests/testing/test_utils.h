#pragma once
/// Shared test helpers: data paths, temporary folders, Eigen comparisons, running the CLI.
#include <exception>
#include <filesystem>
#include <string>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "core/error.h"

namespace drapelab::testing {

/// Root of the source tree (for datasets/real/, datasets/scenes/).
std::filesystem::path SourceDir();
/// A fresh, empty temporary folder unique to the running test; removed at process exit is not
/// guaranteed — tests live under the build tree's "test_tmp/".
std::filesystem::path TempDir();
/// Path of the drapelab executable built with the tests.
std::filesystem::path Executable();

struct CommandResult {
  int exit_code = -1;
  std::string output;  ///< stdout and stderr, merged
};
/// Runs `command` through /bin/sh and captures its merged stdout and stderr; exit_code is -1
/// when the command could not be started or did not exit normally.
CommandResult RunShell(const std::string& command);
/// Runs `drapelab <args>` through the shell (args are passed verbatim) and captures its output.
CommandResult RunDrapelab(const std::string& args);
/// `path` in single quotes for the shell (paths here never contain a single quote).
std::string ShellQuote(const std::filesystem::path& path);

/// Runs `fn` and returns the message of the InputError it throws, "no exception" when it throws
/// nothing, and "unexpected exception type: ..." for any other exception.
template <typename Fn>
std::string InputErrorMessage(Fn&& fn) {
  try {
    fn();
  } catch (const InputError& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("unexpected exception type: ") + e.what();
  }
  return "no exception";
}

/// Max absolute difference between two matrices of equal shape (∞ when shapes differ).
template <typename A, typename B>
double MaxAbsDiff(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) return std::numeric_limits<double>::infinity();
  if (a.size() == 0) return 0.0;
  return (a.template cast<double>() - b.template cast<double>()).cwiseAbs().maxCoeff();
}

}  // namespace drapelab::testing
