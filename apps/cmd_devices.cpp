// drapelab devices — not implemented yet: registered so that --help lists it, and it fails honestly.
#include "apps/command.h"
#include "core/error.h"

namespace drapelab::apps {

void RegisterDevices(CLI::App& app, Action& action) {
  CLI::App* sub = app.add_subcommand("devices", "(not implemented yet)");
  sub->allow_extras();
  sub->callback([&action] {
    action = [] () -> int { throw FailureError("'drapelab devices' is not implemented yet"); };
  });
}

}  // namespace drapelab::apps
