#pragma once
/// Frame sources for the capture stage: still image pairs (plus an optional third view, as
/// from the trinocular Digiclops), two synchronised video files, one side-by-side video, and
/// live UVC stereo cameras through cv::VideoCapture (V4L2 on Linux). Sequences are read
/// frame by frame; nothing is buffered beyond the current frame. Videos and cameras are opened
/// through the video plugin (capture/video_plugin.h), loaded at the first such call; when it
/// cannot be loaded they throw FailureError naming the files tried. PNG and JPEG image pairs need
/// no plugin (images in other formats are decoded through it, capture/image_io.h).
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace drapelab::capture {

/// One synchronised set of views, BGR CV_8UC3 (grey inputs are converted).
struct StereoFrame {
  cv::Mat left;
  cv::Mat right;
  cv::Mat third;     ///< optional third view (empty if the source has none)
  int index = 0;     ///< 0-based frame number in the source
  std::string name;  ///< e.g. the left file name or "frame 12"
};

/// A sequence of stereo frames.
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  /// Reads the next frame into `frame`; false at the end of the sequence. Throws InputError
  /// when a frame cannot be decoded or left/right sizes disagree.
  virtual bool Next(StereoFrame* frame) = 0;
  /// Number of frames if known in advance, else −1 (live cameras, some containers).
  virtual int FrameCount() const = 0;
  /// Human-readable description of the source.
  virtual std::string Describe() const = 0;
};

/// Image pairs from glob patterns or single paths (left/right paired by number or sorted
/// order, calibrate.h PairFiles); `third_pattern` optional (empty: none), paired the same way.
std::unique_ptr<FrameSource> OpenImagePairs(const std::string& left_pattern,
                                            const std::string& right_pattern,
                                            const std::string& third_pattern = "");
/// Two video files of the same length, frame i of each = one pair. Throws InputError naming the
/// file when one is missing or cannot be opened ("unsupported container/codec?").
std::unique_ptr<FrameSource> OpenVideoPair(const std::string& left_video,
                                           const std::string& right_video);
/// One video whose frames hold the left view in the left half and the right in the right half
/// (ZED and many UVC stereo cameras deliver this). Width must be even.
std::unique_ptr<FrameSource> OpenSideBySideVideo(const std::string& video);

/// Live UVC cameras (cv::VideoCapture with CAP_V4L2). With right_index < 0 a single device
/// delivering side-by-side frames is opened. `max_frames` ≤ 0: until the camera stops.
/// Width/height request a mode (0: the camera's default). Throws InputError when a device
/// cannot be opened: "no camera at /dev/video<N>" when the node does not exist (found before
/// the plugin is loaded), otherwise "/dev/video<N>: cannot open camera (busy, ... no
/// permission)".
struct CameraSourceOptions {
  int left_index = 0;
  int right_index = 1;  ///< < 0: side-by-side single device
  int width_px = 0;     ///< requested frame width per device (0: default), px
  int height_px = 0;    ///< requested frame height (0: default), px
  int max_frames = 1;   ///< frames to grab (≤ 0: unlimited)
};
std::unique_ptr<FrameSource> OpenCameras(const CameraSourceOptions& options);

/// The live-camera sources on other captures — what OpenCameras returns after opening the
/// /dev/video nodes, on anything cv::VideoCapture opens by name: `left_source`/`right_source`
/// are a video file, an image-sequence pattern ("img_%03d.png"), a GStreamer pipeline or a
/// stream URL (video files are how the camera path is tested without hardware). A pair grabs
/// both frames first, then retrieves them; frames of different sizes throw InputError naming
/// both. `max_frames` ≤ 0: until a capture stops; FrameCount() is max_frames or −1. Throws
/// InputError "<name>: cannot open '<source>' as a capture" (or "no capture source given" for
/// an empty one).
std::unique_ptr<FrameSource> OpenCapturePair(const std::string& left_source,
                                             const std::string& right_source,
                                             const std::string& left_name,
                                             const std::string& right_name, int max_frames);
/// One capture delivering side-by-side frames (ZED-style), the same way.
std::unique_ptr<FrameSource> OpenCaptureSideBySide(const std::string& source,
                                                   const std::string& name, int max_frames);

/// Splits a side-by-side frame into its halves (copies). Throws InputError for odd widths.
void SplitSideBySide(const cv::Mat& frame, cv::Mat* left, cv::Mat* right);

}  // namespace drapelab::capture
