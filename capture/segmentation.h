#pragma once
/// Cloth segmentation against the dark background of the capture set-up (the seed report's
/// cloth hangs in front of black velvet): Otsu threshold on the brightness (Otsu 1979,
/// IEEE SMC 9(1)), morphological opening/closing, the largest connected component with its
/// holes filled, optionally intersected with the pixels that have valid depth.
#include <string>

#include <opencv2/core.hpp>

namespace drapelab::capture {

struct SegmentationOptions {
  /// Brightness threshold (grey levels 0..255); < 0 → Otsu's threshold.
  double threshold = -1;
  int morphology_radius_px = 2;   ///< opening/closing structuring element radius, px
  bool largest_component_only = true;
  bool fill_holes = true;         ///< grid lines printed dark on the cloth stay cloth
  bool require_valid_depth = true;///< mask ∧ finite depth (when a depth map is given)
  std::string Check() const;
};

/// Cloth mask of a BGR or grey image (H×W). `depth` (CV_32F, NaN invalid, optional) is
/// combined when options.require_valid_depth. Returns CV_8UC1 with 1 = cloth, 0 = not.
cv::Mat SegmentCloth(const cv::Mat& image, const cv::Mat& depth = cv::Mat(),
                     const SegmentationOptions& options = SegmentationOptions());

/// Reads a manual mask image (any 8-bit image; nonzero = cloth) and checks its size.
/// Throws InputError naming the file when unreadable or not width×height.
cv::Mat ReadManualMask(const std::string& path, int width, int height);

}  // namespace drapelab::capture
