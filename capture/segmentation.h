#pragma once
/// Cloth segmentation against the dark background of the capture set-up (the seed report's
/// cloth hangs in front of black velvet): Otsu threshold on the brightness (Otsu 1979,
/// IEEE SMC 9(1)), morphological opening/closing, the largest connected component with its
/// holes filled, grown into depth-continuous pixels at its edge (dark print on the cloth's
/// border), optionally intersected with the pixels that have valid depth.
#include <string>

#include <opencv2/core.hpp>

namespace drapelab::capture {

struct SegmentationOptions {
  /// Brightness threshold (grey levels 0..255); < 0 → Otsu's threshold.
  double threshold = -1;
  int morphology_radius_px = 2;  ///< opening/closing structuring element radius, px
  /// Hysteresis (Canny 1986, whose lower threshold is 1/2–1/3 of the upper): pixels brighter than
  /// the background's level (the median of the pixels below the threshold) plus this fraction of
  /// the way up to the threshold also count where they connect to the pixels above it, so that
  /// the cloth in its own shade (a fold turning away from the light) stays cloth. Measured from
  /// the background's level, a grey backdrop stays background. The weak pixels are opened and
  /// closed as the strong ones are (morphology_radius_px), so that the printed lines crossing the
  /// shade do not fence it off. 0: off.
  double hysteresis_ratio = 1.0 / 3;
  bool largest_component_only = true;
  bool fill_holes = true;           ///< grid lines printed dark on the cloth stay cloth
  bool require_valid_depth = true;  ///< mask ∧ finite depth (when a depth map is given)
  /// Dark coloured print at the cloth's edge (a margin stripe, a border line) falls below the
  /// brightness threshold like the background. With a colour image and a depth map, the mask
  /// grows by up to this many pixels into neighbouring pixels that are coloured (chroma below)
  /// or bright (above the threshold: thin white gaps the opening removed) and whose depth continues
  /// the cloth's surface (0: off). The grey background is never taken, even where the matcher's
  /// foreground fattening gave it a depth.
  int grow_into_depth_px = 24;
  double grow_depth_step_m = 0.004;  ///< max depth change from a cloth neighbour per pixel grown, m
  int grow_min_chroma = 30;          ///< max(B,G,R) − min(B,G,R) a grown pixel needs, grey levels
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
