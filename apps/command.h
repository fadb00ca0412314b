#pragma once
/// One file per subcommand (apps/cmd_<name>.cpp). Each Register function adds its subcommand
/// with options to `app`; when the subcommand is parsed its callback stores the work in
/// `action`, which main() runs inside the error → exit-code translation:
///   InputError → 2 (bad usage, unreadable/invalid input), FailureError → 1 (work failed).
#include <cstdio>
#include <functional>
#include <glob.h>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

#include "core/atomic_file.h"

namespace drapelab::apps {

using Action = std::function<int()>;

/// A validator for a random seed option (uint64_t): a whole number from 0 to 2⁶⁴ − 1, written in
/// decimal digits. CLI11 alone took "-1" (as 2⁶⁴ − 1) and numbers past 2⁶⁴.
inline CLI::Validator SeedValidator() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        const std::string why =
            "expected a whole number from 0 to 18446744073709551615, got '" + text + "'";
        if (text.empty() || text.size() > 20 ||
            text.find_first_not_of("0123456789") != std::string::npos)
          return why;
        if (text.size() == 20 && text > "18446744073709551615") return why;
        return "";
      },
      "SEED");
}

/// The input files of options that take a file or a glob pattern (calibrate --left
/// 'calib/left*.png', a capture sequence), for RequireSeparateOutputs: each pattern's matches, or
/// the path itself when it has no pattern character. A pattern that matches nothing gives none
/// (the command's own reading of it says so); options not given (empty) are left out.
inline std::vector<PathOption> InputFiles(const std::vector<PathOption>& patterns) {
  std::vector<PathOption> files;
  for (const PathOption& p : patterns) {
    if (p.path.empty()) continue;
    const std::string text = p.path.string();
    if (text.find_first_of("*?[") == std::string::npos) {
      files.push_back(p);
      continue;
    }
    glob_t g{};
    if (::glob(text.c_str(), 0, nullptr, &g) == 0)
      for (size_t k = 0; k < g.gl_pathc; ++k) files.push_back({g.gl_pathv[k], p.option});
    globfree(&g);
  }
  return files;
}

/// A static drape's progress on stderr, one line rewritten per Newton iteration
/// (sim::StaticSolverOptions::progress), starting with `prefix`. While it lives the line is
/// drawn; its destructor ends the line, also when the solve throws. Off: does nothing.
class NewtonProgressLine {
 public:
  NewtonProgressLine(bool on, std::string prefix) : on_(on), prefix_(std::move(prefix)) {}
  ~NewtonProgressLine() {
    if (on_) std::fputc('\n', stderr);
  }
  NewtonProgressLine(const NewtonProgressLine&) = delete;
  NewtonProgressLine& operator=(const NewtonProgressLine&) = delete;
  /// The callback for sim::StaticSolverOptions::progress (empty when off).
  std::function<void(int, double, double)> Callback() const {
    if (!on_) return {};
    return [prefix = prefix_](int iteration, double energy_J, double max_gradient_N) {
      std::fprintf(stderr, "\r%sNewton iteration %d  energy %.9g J  max |gradient| %.3g N   ",
                   prefix.c_str(), iteration, energy_J, max_gradient_N);
    };
  }

 private:
  bool on_;
  std::string prefix_;
};

void RegisterCalibrate(CLI::App& app, Action& action);
void RegisterCapture(CLI::App& app, Action& action);
void RegisterMeasure(CLI::App& app, Action& action);
void RegisterMaps(CLI::App& app, Action& action);
void RegisterCusick(CLI::App& app, Action& action);
void RegisterSimulate(CLI::App& app, Action& action);
void RegisterFit(CLI::App& app, Action& action);
void RegisterSynth(CLI::App& app, Action& action);
void RegisterDemo(CLI::App& app, Action& action);
void RegisterInspect(CLI::App& app, Action& action);
void RegisterDevices(CLI::App& app, Action& action);

}  // namespace drapelab::apps
