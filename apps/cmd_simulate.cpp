// drapelab simulate — not implemented yet: registered so that --help lists it, and it fails honestly.
#include "apps/command.h"
#include "core/error.h"

namespace drapelab::apps {

void RegisterSimulate(CLI::App& app, Action& action) {
  CLI::App* sub = app.add_subcommand("simulate", "(not implemented yet)");
  sub->allow_extras();
  sub->callback([&action] {
    action = [] () -> int { throw FailureError("'drapelab simulate' is not implemented yet"); };
  });
}

}  // namespace drapelab::apps
