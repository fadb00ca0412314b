// drapelab devices — USB (libusb) and V4L2 cameras found on this machine.
#include <cstdio>

#include "apps/command.h"
#include "capture/devices.h"

namespace drapelab::apps {

void RegisterDevices(CLI::App& app, Action& action) {
  CLI::App* sub =
      app.add_subcommand("devices", "list USB / V4L2 cameras (known stereo cameras named)");
  sub->callback([&action] {
    action = []() -> int {
      const capture::DeviceReport report = capture::ListVideoDevices();
      std::printf("%s", capture::FormatDeviceReport(report).c_str());
      return 0;
    };
  });
}

}  // namespace drapelab::apps
