#pragma once
/// Capture: the product of the capture stage (DESIGN.md data flow), in the original left
/// image's pixel grid and the left camera frame.
#include <opencv2/core.hpp>

namespace drapelab::capture {

/// All images H×W on the original (unrectified) left image grid.
struct Capture {
  cv::Mat color;      ///< CV_8UC3, BGR in memory (OpenCV convention); stored RGB in cap.h5
  cv::Mat depth;      ///< CV_32FC1, Z in the left camera frame, metres, NaN where invalid
  cv::Mat mask;       ///< CV_8UC1, 1 = cloth, 0 = not cloth
  cv::Mat points;     ///< CV_32FC3, xyz in the left camera frame, metres, NaN invalid (optional)
  cv::Mat disparity;  ///< CV_32FC1, pixels, NaN invalid (only for --rectified input; optional)
};

}  // namespace drapelab::capture
