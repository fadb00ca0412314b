// drapelab inspect — not implemented yet: registered so that --help lists it, and it fails honestly.
#include "apps/command.h"
#include "core/error.h"

namespace drapelab::apps {

void RegisterInspect(CLI::App& app, Action& action) {
  CLI::App* sub = app.add_subcommand("inspect", "(not implemented yet)");
  sub->allow_extras();
  sub->callback([&action] {
    action = [] () -> int { throw FailureError("'drapelab inspect' is not implemented yet"); };
  });
}

}  // namespace drapelab::apps
