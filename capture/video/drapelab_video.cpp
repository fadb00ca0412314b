// drapelab_video.so: cv::VideoCapture (and cv::imdecode for the image formats drapelab does not
// read itself) behind the interface of capture/video_plugin.h, loaded by drapelab_capture with
// dlopen only when a video file, a camera or such an image is opened. The one
// exported symbol is drapelab_video_plugin_api; everything else is hidden. No exception leaves
// the plugin: OpenCV's are caught here and reported as a failed open or read.
#include <exception>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "capture/video_plugin.h"

namespace drapelab::capture {
namespace {

class OpenCvStream : public VideoStream {
 public:
  explicit OpenCvStream(cv::VideoCapture capture) : capture_(std::move(capture)) {}
  bool Grab() override {
    try {
      return capture_.grab();
    } catch (const std::exception&) {
      return false;
    }
  }
  bool Retrieve(cv::Mat* frame) override {
    try {
      return capture_.retrieve(*frame) && !frame->empty();
    } catch (const std::exception&) {
      return false;
    }
  }
  bool Read(cv::Mat* frame) override {
    try {
      return capture_.read(*frame) && !frame->empty();
    } catch (const std::exception&) {
      return false;
    }
  }
  int FrameCount() const override {
    try {
      return static_cast<int>(capture_.get(cv::CAP_PROP_FRAME_COUNT));
    } catch (const std::exception&) {
      return -1;
    }
  }

 private:
  cv::VideoCapture capture_;
};

VideoStream* OpenFile(const char* path) {
  try {
    cv::VideoCapture capture(path);
    if (!capture.isOpened()) return nullptr;
    return new OpenCvStream(std::move(capture));
  } catch (const std::exception&) {
    return nullptr;
  }
}

VideoStream* OpenDevice(int index, int width_px, int height_px) {
  try {
    cv::VideoCapture capture;
    capture.open(index, cv::CAP_V4L2);
    if (!capture.isOpened()) return nullptr;
    if (width_px > 0) capture.set(cv::CAP_PROP_FRAME_WIDTH, width_px);
    if (height_px > 0) capture.set(cv::CAP_PROP_FRAME_HEIGHT, height_px);
    return new OpenCvStream(std::move(capture));
  } catch (const std::exception&) {
    return nullptr;
  }
}

bool DecodeImage(const unsigned char* data, std::size_t size, int imread_flags, cv::Mat* out) {
  try {
    const cv::Mat bytes(1, static_cast<int>(size), CV_8U, const_cast<unsigned char*>(data));
    *out = cv::imdecode(bytes, imread_flags);
    return !out->empty();
  } catch (const std::exception&) {
    return false;
  }
}

const VideoPluginApi kApi = {kVideoPluginAbiVersion, CV_VERSION, OpenFile, OpenDevice, DecodeImage};

}  // namespace
}  // namespace drapelab::capture

extern "C" __attribute__((visibility("default"))) const drapelab::capture::VideoPluginApi*
drapelab_video_plugin_api() {
  return &drapelab::capture::kApi;
}
