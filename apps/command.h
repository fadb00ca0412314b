#pragma once
/// One file per subcommand (apps/cmd_<name>.cpp). Each Register function adds its subcommand
/// with options to `app`; when the subcommand is parsed its callback stores the work in
/// `action`, which main() runs inside the error → exit-code translation:
///   InputError → 2 (bad usage, unreadable/invalid input), FailureError → 1 (work failed).
#include <functional>

#include <CLI/CLI.hpp>

namespace drapelab::apps {

using Action = std::function<int()>;

void RegisterCalibrate(CLI::App& app, Action& action);
void RegisterCapture(CLI::App& app, Action& action);
void RegisterMeasure(CLI::App& app, Action& action);
void RegisterMaps(CLI::App& app, Action& action);
void RegisterSimulate(CLI::App& app, Action& action);
void RegisterFit(CLI::App& app, Action& action);
void RegisterSynth(CLI::App& app, Action& action);
void RegisterDemo(CLI::App& app, Action& action);
void RegisterInspect(CLI::App& app, Action& action);
void RegisterDevices(CLI::App& app, Action& action);

}  // namespace drapelab::apps
