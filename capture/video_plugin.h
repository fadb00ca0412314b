#pragma once
/// The video plugin: OpenCV's videoio (cv::VideoCapture) behind a shared module that
/// drapelab_capture opens with dlopen the first time a video file or a camera is asked for.
/// libopencv_videoio brings some 240 shared libraries (GStreamer, FFmpeg, libdc1394, ...) that
/// cost every command a quarter of a second of dynamic loading at start-up when linked
/// (bench/results/io.md); now only `drapelab capture --left-video/--sbs-video/--camera` loads
/// them. Image files in formats other than PNG and JPEG are decoded through it too
/// (capture/image_io.h).
///
/// The plugin (capture/video/drapelab_video.cpp, built as drapelab_video.so next to the
/// drapelab executable and installed in <libdir>/drapelab/) only opens captures and reads
/// frames; the sources in capture/sources.h (pairing, frame limits, size checks, messages) are
/// drapelab_capture's own code on top of VideoStream. Both sides include this header; nothing
/// else crosses the boundary, and no exception does (the plugin catches OpenCV's).
#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace drapelab::capture {

/// One open cv::VideoCapture inside the plugin. Frames are as the backend delivers them
/// (usually CV_8UC3 BGR; grey or BGRA from some cameras).
class VideoStream {
 public:
  virtual ~VideoStream() = default;
  /// cv::VideoCapture::grab: takes the next frame; false at the end or on a device error.
  virtual bool Grab() = 0;
  /// cv::VideoCapture::retrieve: decodes the grabbed frame into `frame`; false if none.
  virtual bool Retrieve(cv::Mat* frame) = 0;
  /// Grab() then Retrieve().
  virtual bool Read(cv::Mat* frame) = 0;
  /// CAP_PROP_FRAME_COUNT as an integer (0 or negative when the container does not say).
  virtual int FrameCount() const = 0;
};

/// The plugin's table of functions, returned by its one exported C symbol kVideoPluginEntry.
struct VideoPluginApi {
  int abi_version;             ///< kVideoPluginAbiVersion of the build that made the plugin
  const char* opencv_version;  ///< CV_VERSION the plugin was built against (cv::Mat crosses)
  /// cv::VideoCapture(path) with any backend (a video file, an image-sequence pattern such as
  /// "img_%03d.png", a GStreamer pipeline, a stream URL). nullptr when it cannot be opened.
  VideoStream* (*open_file)(const char* path);
  /// cv::VideoCapture(index, CAP_V4L2) (/dev/video<index>), then width/height requested when
  /// > 0 (px). nullptr when the device cannot be opened.
  VideoStream* (*open_device)(int index, int width_px, int height_px);
  /// cv::imdecode of `size` bytes at `data` with cv::imread's `imread_flags` (IMREAD_COLOR,
  /// IMREAD_GRAYSCALE or IMREAD_UNCHANGED) into `*out`: the image formats other than PNG and
  /// JPEG (TIFF, PNM, BMP, WebP, ...), which capture/image_io.h reads itself. False when OpenCV
  /// cannot decode them. (libopencv_videoio loads libopencv_imgcodecs anyway.)
  bool (*decode_image)(const unsigned char* data, std::size_t size, int imread_flags, cv::Mat* out);
};

/// Changed whenever VideoStream or VideoPluginApi changes; a plugin of another version is
/// refused with a message naming its file.
inline constexpr int kVideoPluginAbiVersion = 2;
/// The plugin's file name, and its one exported symbol (extern "C", returns
/// const VideoPluginApi*).
inline constexpr const char* kVideoPluginFileName = "drapelab_video.so";
inline constexpr const char* kVideoPluginEntry = "drapelab_video_plugin_api";

/// The files LoadVideoPlugin tries, in order: $DRAPELAB_VIDEO_PLUGIN alone when it is set
/// (relative to the current folder);
/// otherwise drapelab_video.so in the running executable's folder (/proc/self/exe: the build
/// tree's apps/, or an install that keeps it next to the binary), <libdir>/drapelab/ relative to
/// the executable's folder as installed (../lib/drapelab/ for bin/), the build tree's copy (so
/// that the tests and other programs built in the tree find it), and the configured install
/// location (CMAKE_INSTALL_PREFIX: programs linked to an installed drapelab::capture).
std::vector<std::filesystem::path> VideoPluginCandidates();

/// Loads the plugin on first use (thread-safe; it stays loaded for the life of the process,
/// since the streams it makes live in it) and returns its functions. Throws FailureError when
/// no candidate loads, naming every file tried and why it failed (missing; dlopen's message,
/// e.g. a missing libopencv_videoio; another ABI version), what the plugin is for, and
/// DRAPELAB_VIDEO_PLUGIN.
const VideoPluginApi& LoadVideoPlugin();

/// The file LoadVideoPlugin loaded; empty while it has not been loaded.
std::filesystem::path LoadedVideoPluginPath();

}  // namespace drapelab::capture
