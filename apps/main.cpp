// drapelab: one CLI binary with subcommands (DESIGN.md "Contracts").
#include <iostream>

#include "apps/command.h"
#include "core/error.h"
#include "core/memory_policy.h"

#ifndef DRAPELAB_VERSION
#define DRAPELAB_VERSION "unknown"
#endif

int main(int argc, char** argv) {
  using namespace drapelab;
  KeepFreedMemoryForReuse();  // image-sized buffers are freed and re-allocated in every stage
  CLI::App app{"drapelab " DRAPELAB_VERSION
               " — measure a real cloth from stereo images and estimate its material parameters"};
  app.set_version_flag("--version", std::string("drapelab ") + DRAPELAB_VERSION);
  app.require_subcommand(1);
  app.fallthrough(false);

  apps::Action action;
  apps::RegisterCalibrate(app, action);
  apps::RegisterCapture(app, action);
  apps::RegisterMeasure(app, action);
  apps::RegisterMaps(app, action);
  apps::RegisterCusick(app, action);
  apps::RegisterSimulate(app, action);
  apps::RegisterFit(app, action);
  apps::RegisterSynth(app, action);
  apps::RegisterDemo(app, action);
  apps::RegisterInspect(app, action);
  apps::RegisterDevices(app, action);

  try {
    app.parse(argc, argv);
  } catch (const CLI::Success& e) {  // --help, --version
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  } catch (const InputError& e) {  // raised by option validators/callbacks
    std::cerr << "drapelab: error: " << e.what() << "\n";
    return 2;
  }
  if (!action) {
    std::cerr << "drapelab: error: no subcommand given (see drapelab --help)\n";
    return 2;
  }
  try {
    return action();
  } catch (const InputError& e) {
    std::cerr << "drapelab: error: " << e.what() << "\n";
    return 2;
  } catch (const FailureError& e) {
    std::cerr << "drapelab: failed: " << e.what() << "\n";
    return 1;
  } catch (const std::bad_alloc&) {
    std::cerr << "drapelab: failed: out of memory\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "drapelab: internal error: " << e.what() << "\n";
    return 1;
  }
}
