#include "capture/devices.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <libusb.h>
#include <memory>
#include <sstream>
#include <unistd.h>

#include <linux/videodev2.h>
#include <sys/ioctl.h>

namespace drapelab::capture {

namespace {

struct Known {
  uint16_t vendor;
  int product;  ///< −1: every product of the vendor
  const char* name;
};

// Vendor/product ids from the vendors' udev rules (librealsense config/99-realsense-libusb.rules,
// the ZED SDK's 99-slabs.rules) and the USB ID repository (usb.ids).
constexpr Known kKnown[] = {
    {0x2b03, 0xf580, "Stereolabs ZED"},
    {0x2b03, 0xf582, "Stereolabs ZED (video)"},
    {0x2b03, 0xf680, "Stereolabs ZED Mini"},
    {0x2b03, 0xf682, "Stereolabs ZED Mini (video)"},
    {0x2b03, 0xf780, "Stereolabs ZED 2"},
    {0x2b03, 0xf880, "Stereolabs ZED 2i"},
    {0x2b03, -1, "Stereolabs (ZED family)"},
    {0x8086, 0x0ad1, "Intel RealSense D400"},
    {0x8086, 0x0ad2, "Intel RealSense D410"},
    {0x8086, 0x0ad3, "Intel RealSense D415"},
    {0x8086, 0x0ad4, "Intel RealSense D430"},
    {0x8086, 0x0ad5, "Intel RealSense D450"},
    {0x8086, 0x0aa5, "Intel RealSense F200"},
    {0x8086, 0x0a80, "Intel RealSense R200"},
    {0x8086, 0x0aa3, "Intel RealSense SR300 (legacy)"},
    {0x8086, 0x0aa6, "Intel RealSense SR300"},
    {0x8086, 0x0b07, "Intel RealSense D435"},
    {0x8086, 0x0b3a, "Intel RealSense D435i"},
    {0x8086, 0x0b5c, "Intel RealSense D455"},
    {0x8086, 0x0b5b, "Intel RealSense D405"},
    {0x8086, 0x0b64, "Intel RealSense L515"},
    {0x1e10, -1, "Point Grey / FLIR camera (Bumblebee, Digiclops, ...)"},
    {0x2560, -1, "e-con Systems camera (Tara stereo, ...)"},
};

std::string UsbString(libusb_device_handle* h, uint8_t index) {
  if (!h || index == 0) return "";
  unsigned char buf[256];
  const int n = libusb_get_string_descriptor_ascii(h, index, buf, sizeof(buf));
  return n > 0 ? std::string(reinterpret_cast<char*>(buf), n) : "";
}

bool HasVideoInterface(libusb_device* dev) {
  libusb_config_descriptor* config = nullptr;
  if (libusb_get_active_config_descriptor(dev, &config) != 0 || !config) {
    if (libusb_get_config_descriptor(dev, 0, &config) != 0 || !config) return false;
  }
  bool video = false;
  for (int i = 0; i < config->bNumInterfaces && !video; ++i) {
    const libusb_interface& itf = config->interface[i];
    for (int a = 0; a < itf.num_altsetting; ++a)
      if (itf.altsetting[a].bInterfaceClass == LIBUSB_CLASS_VIDEO) video = true;
  }
  libusb_free_config_descriptor(config);
  return video;
}

void ScanUsb(DeviceReport* report) {
  libusb_context* ctx = nullptr;
  const int rc = libusb_init(&ctx);
  if (rc != 0) {
    report->usb_error = std::string("libusb_init failed: ") +
                        libusb_strerror(static_cast<libusb_error>(rc)) +
                        " (no USB bus visible — container or missing /dev/bus/usb?)";
    return;
  }
  std::unique_ptr<libusb_context, void (*)(libusb_context*)> ctx_guard(ctx, libusb_exit);
  libusb_device** list = nullptr;
  const ssize_t n = libusb_get_device_list(ctx, &list);
  if (n < 0) {
    report->usb_error = std::string("libusb_get_device_list failed: ") +
                        libusb_strerror(static_cast<libusb_error>(n));
    return;
  }
  report->usb_devices_scanned = static_cast<int>(n);
  for (ssize_t i = 0; i < n; ++i) {
    libusb_device* dev = list[i];
    libusb_device_descriptor desc{};
    if (libusb_get_device_descriptor(dev, &desc) != 0) continue;
    UsbCamera cam;
    cam.vendor_id = desc.idVendor;
    cam.product_id = desc.idProduct;
    cam.bus = libusb_get_bus_number(dev);
    cam.address = libusb_get_device_address(dev);
    cam.known_name = KnownStereoCameraName(desc.idVendor, desc.idProduct);
    cam.known_stereo = !cam.known_name.empty();
    cam.video_class = desc.bDeviceClass == LIBUSB_CLASS_VIDEO || HasVideoInterface(dev);
    if (!cam.video_class && !cam.known_stereo) continue;
    libusb_device_handle* h = nullptr;
    const int orc = libusb_open(dev, &h);
    if (orc == 0) {
      cam.manufacturer = UsbString(h, desc.iManufacturer);
      cam.product = UsbString(h, desc.iProduct);
      libusb_close(h);
    } else if (orc == LIBUSB_ERROR_ACCESS) {
      cam.access_note =
          "permission denied opening the device (names unavailable; install the vendor's udev "
          "rules "
          "or add yourself to the 'plugdev'/'video' group)";
    } else {
      cam.access_note =
          std::string("cannot open: ") + libusb_strerror(static_cast<libusb_error>(orc));
    }
    report->usb.push_back(cam);
  }
  libusb_free_device_list(list, 1);
}

void ScanV4l2(DeviceReport* report) {
  std::error_code ec;
  std::vector<std::filesystem::path> nodes;
  for (const auto& e : std::filesystem::directory_iterator("/dev", ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("video", 0) == 0) nodes.push_back(e.path());
  }
  std::sort(nodes.begin(), nodes.end());
  for (const auto& p : nodes) {
    V4l2Node node;
    node.path = p.string();
    const int fd = ::open(node.path.c_str(), O_RDONLY | O_NONBLOCK);
    if (fd < 0) {
      node.error = errno == EACCES ? "permission denied (add yourself to the 'video' group)"
                                   : std::strerror(errno);
    } else {
      v4l2_capability cap{};
      if (::ioctl(fd, VIDIOC_QUERYCAP, &cap) == 0) {
        node.accessible = true;
        node.card = reinterpret_cast<const char*>(cap.card);
        node.driver = reinterpret_cast<const char*>(cap.driver);
        node.bus_info = reinterpret_cast<const char*>(cap.bus_info);
        const uint32_t caps =
            (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
        node.capture_capable = caps & V4L2_CAP_VIDEO_CAPTURE;
      } else {
        node.error = std::string("VIDIOC_QUERYCAP failed: ") + std::strerror(errno);
      }
      ::close(fd);
    }
    report->v4l2.push_back(node);
  }
}

std::string Hex4(uint16_t v) {
  char buf[8];
  std::snprintf(buf, sizeof(buf), "%04x", v);
  return buf;
}

}  // namespace

std::string KnownStereoCameraName(uint16_t vendor_id, uint16_t product_id) {
  for (const Known& k : kKnown)
    if (k.vendor == vendor_id && k.product == product_id) return k.name;
  for (const Known& k : kKnown)
    if (k.vendor == vendor_id && k.product < 0) return k.name;
  return "";
}

DeviceReport ListVideoDevices() {
  DeviceReport report;
  ScanUsb(&report);
  ScanV4l2(&report);
  return report;
}

std::string FormatDeviceReport(const DeviceReport& r) {
  std::ostringstream s;
  s << "USB cameras (libusb):\n";
  if (!r.usb_error.empty()) {
    s << "  USB enumeration unavailable: " << r.usb_error << "\n";
  } else if (r.usb.empty()) {
    s << "  none (" << r.usb_devices_scanned
      << " USB device(s) scanned, none is a video-class or known stereo camera)\n";
  }
  for (const auto& c : r.usb) {
    s << "  bus " << c.bus << " addr " << c.address << "  " << Hex4(c.vendor_id) << ":"
      << Hex4(c.product_id);
    if (!c.known_name.empty()) s << "  [stereo/depth: " << c.known_name << "]";
    if (c.video_class) s << "  UVC";
    if (!c.manufacturer.empty() || !c.product.empty())
      s << "  \"" << c.manufacturer << " " << c.product << "\"";
    if (!c.access_note.empty()) s << "\n      " << c.access_note;
    s << "\n";
  }
  s << "V4L2 nodes:\n";
  if (r.v4l2.empty()) s << "  none (no /dev/video* nodes)\n";
  for (const auto& n : r.v4l2) {
    s << "  " << n.path;
    if (n.accessible) {
      s << "  \"" << n.card << "\" driver " << n.driver << " (" << n.bus_info << ")"
        << (n.capture_capable ? "  capture" : "  no capture (metadata node?)");
    } else {
      s << "  not accessible: " << n.error;
    }
    s << "\n";
  }
  if (!r.any_camera()) s << "no cameras found\n";
  return s.str();
}

}  // namespace drapelab::capture
