#pragma once
/// Shared test helpers: data paths, temporary folders, Eigen comparisons, running the CLI.
#include <filesystem>
#include <string>

#include <Eigen/Core>
#include <gtest/gtest.h>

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
/// Runs `drapelab <args>` through the shell (args are passed verbatim) and captures its output.
CommandResult RunDrapelab(const std::string& args);

/// Max absolute difference between two matrices of equal shape (∞ when shapes differ).
template <typename A, typename B>
double MaxAbsDiff(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) return std::numeric_limits<double>::infinity();
  if (a.size() == 0) return 0.0;
  return (a.template cast<double>() - b.template cast<double>()).cwiseAbs().maxCoeff();
}

}  // namespace drapelab::testing
