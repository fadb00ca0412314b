#pragma once
/// Discovery of stereo/video cameras: USB devices through libusb (vendor/product ids, the
/// USB video class, known stereo cameras by name) and the V4L2 device nodes /dev/video*.
#include <cstdint>
#include <string>
#include <vector>

namespace drapelab::capture {

/// One USB device that is a camera: it has a USB video class (0x0E) interface or its
/// vendor/product is a known stereo/depth camera.
struct UsbCamera {
  uint16_t vendor_id = 0;
  uint16_t product_id = 0;
  int bus = 0;
  int address = 0;
  bool video_class = false;   ///< has a USB video class interface (UVC)
  std::string known_name;     ///< e.g. "Stereolabs ZED 2" (empty if unknown)
  bool known_stereo = false;  ///< a stereo or depth camera by vendor/product
  std::string manufacturer;   ///< USB string descriptor (empty if it could not be read)
  std::string product;        ///< USB string descriptor (empty if it could not be read)
  std::string access_note;    ///< e.g. "permission denied reading strings (udev rules?)"
};

/// One V4L2 node.
struct V4l2Node {
  std::string path;  ///< "/dev/video0"
  bool accessible = false;
  std::string card;  ///< VIDIOC_QUERYCAP card name
  std::string driver;
  std::string bus_info;
  bool capture_capable = false;  ///< V4L2_CAP_VIDEO_CAPTURE
  std::string error;             ///< why it could not be opened/queried
};

struct DeviceReport {
  std::vector<UsbCamera> usb;
  std::vector<V4l2Node> v4l2;
  int usb_devices_scanned = 0;  ///< all USB devices seen by libusb
  std::string usb_error;        ///< libusb could not enumerate (e.g. no /dev/bus/usb)
  bool any_camera() const { return !usb.empty() || !v4l2.empty(); }
};

/// The name of a known stereo/depth camera for a vendor/product id pair, or "" (e.g.
/// 0x2b03 Stereolabs ZED family, 0x8086 Intel RealSense D4xx/SR300, 0x1e10 Point Grey / FLIR
/// incl. Bumblebee and Digiclops, 0x2560 e-con Systems Tara).
std::string KnownStereoCameraName(uint16_t vendor_id, uint16_t product_id);

/// Scans USB and /dev/video*. Never throws for missing devices or permissions; the report
/// says what was found and what could not be read.
DeviceReport ListVideoDevices();

/// Multi-line text for `drapelab devices` ("no cameras found" when there are none).
std::string FormatDeviceReport(const DeviceReport& report);

}  // namespace drapelab::capture
