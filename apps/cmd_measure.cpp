// drapelab measure — not implemented yet: registered so that --help lists it, and it fails honestly.
#include "apps/command.h"
#include "core/error.h"

namespace drapelab::apps {

void RegisterMeasure(CLI::App& app, Action& action) {
  CLI::App* sub = app.add_subcommand("measure", "(not implemented yet)");
  sub->allow_extras();
  sub->callback([&action] {
    action = [] () -> int { throw FailureError("'drapelab measure' is not implemented yet"); };
  });
}

}  // namespace drapelab::apps
