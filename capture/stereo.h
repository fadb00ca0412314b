#pragma once
/// Stereo: rectification from calib.yaml, dense matching with validation, subpixel
/// refinement that suppresses the stripe ridges of the seed report, and registration of the
/// depth to the ORIGINAL (unrectified) left image.
///
/// References:
///  - Hirschmüller, "Stereo Processing by Semiglobal Matching and Mutual Information",
///    IEEE TPAMI 30(2), 2008 (SGM; §3.4 left-right check from the same cost volume).
///  - Konolige, "Small Vision Systems: Hardware and Implementation", ISRR 1997 (block
///    matching with prefiltering, texture and uniqueness validation = cv::StereoBM).
///  - Lucas & Kanade, "An Iterative Image Registration Technique", IJCAI 1981 (the 1-D
///    Gauss–Newton subpixel refinement along the epipolar line used against stripe ridges).
///  - Shimizu & Okutomi, "Sub-pixel estimation error cancellation on area-based matching",
///    IJCV 63(3), 2005 (the pixel-locking bias of parabola fitting that causes the ridges).
#include <string>

#include <opencv2/core.hpp>

#include "capture/capture_types.h"
#include "capture/segmentation.h"
#include "core/stereo_calibration.h"

namespace drapelab::capture {

/// Matcher presets (docs/capture.md maps every setting).
enum class MatcherPreset {
  /// The seed report's Triclops settings (Table 1) on cv::StereoBM: low-pass filter, edge
  /// (x-Sobel) prefilter, 11×11 mask, 64 disparities, texture + uniqueness validation,
  /// parabolic subpixel. No left-right check, no speckle filter, no ridge suppression.
  kTriclops,
  /// drapelab default: SGBM (3×3 colour cost, 5 paths) + left-right consistency + uniqueness
  /// + optional texture validation + speckle removal + 5×5 median + Gauss–Newton subpixel
  /// refinement (ridge suppression).
  kSgbm,
  /// Plain OpenCV SGBM with the settings of OpenCV's samples/cpp/stereo_match.cpp (3×3,
  /// P1 = 8·w², P2 = 32·w², uniqueness 10, speckle 100/32, disp12MaxDiff 1): the reference.
  kOpenCvSgbm,
};
/// "triclops", "sgbm", "opencv-sgbm".
std::string ToString(MatcherPreset preset);
/// Throws InputError naming `what` and the valid names.
MatcherPreset MatcherPresetFromString(const std::string& name, const std::string& what = "preset");

/// How the left-right consistency check is done (kSgbm only).
enum class LeftRightCheck {
  kNone,
  /// SGBM's disp12MaxDiff: the right disparity from the same aggregated cost volume
  /// (Hirschmüller 2008, §3.4). Cheap: no second matching pass.
  kCostVolume,
  /// A second SGBM pass with the images swapped and mirrored (a "right matcher"); the
  /// strictest check, about twice the matching time.
  kRightMatcher,
};

/// Options of the matcher. Disparities are in pixels of the rectified images, d = x_l − x_r.
struct StereoMatcherOptions {
  MatcherPreset preset = MatcherPreset::kSgbm;
  int num_disparities = 64;  ///< search range width, px (rounded up to a multiple of 16)
  int min_disparity = 0;     ///< smallest disparity searched, px
  /// If both > 0, ComputeCapture sets min_disparity/num_disparities from this depth range
  /// (d = f·B/Z in the rectified frame), metres.
  double min_depth_m = 0;
  double max_depth_m = 0;
  int block_size = 3;  ///< matching window side, px (odd; kTriclops uses 11)
  /// SGBM aggregation paths: 5 (cv MODE_SGBM, one pass) or 8 (MODE_HH, Hirschmüller's full).
  int sgbm_paths = 5;
  bool match_color = true;  ///< SGBM cost on the BGR images instead of grey (kSgbm)
  LeftRightCheck left_right_check = LeftRightCheck::kCostVolume;
  double left_right_max_diff_px = 1.0;  ///< tolerance of the LR check, px
  int uniqueness_ratio_percent = 10;    ///< best cost must beat the 2nd best by this %
  /// Texture validation: mean |∂I/∂x| (grey levels / px) over the block below this → invalid
  /// (0: off). kSgbm default off: SGM propagates correctly through untextured areas and the
  /// check only lowered the density on Middlebury (docs/capture.md); kTriclops uses StereoBM's
  /// own texture threshold.
  double texture_threshold = 0.0;
  /// Median filter of the valid disparities (3 → 3×3, 0 → off) after matching: removes
  /// isolated outliers (Hirschmüller 2008, §4.1); invalid pixels stay invalid.
  int median_filter_px = 5;
  int speckle_window_px = 100;     ///< connected regions smaller than this are removed (0: off)
  double speckle_range_px = 32.0;  ///< max disparity step inside a region, px (OpenCV sample value)
  /// Ridge suppression: Gauss–Newton refinement of the subpixel disparity on the
  /// (lightly smoothed) intensities over a window (Lucas–Kanade 1981, 1-D).
  bool refine_subpixel = true;
  int refine_window_px = 7;         ///< refinement window side, px (odd)
  int refine_iterations = 2;        ///< Gauss–Newton steps (3 gave the same ridge amplitude as 2)
  double refine_max_step_px = 0.5;  ///< larger total corrections are undone, px
  double refine_smooth_range_px =
      2.0;  ///< refine only where the window's disparity range ≤ this, px
  /// Ridge suppression, second step: information-weighted local plane fit of the disparity
  /// (weights = squared image gradient, the Gauss–Newton Hessian), so that untextured
  /// stripe interiors take the plane anchored by the well-localised edges around them.
  /// Window side in px (odd; 0: off). Applied only where the window is a smooth surface.
  int plane_fit_window_px = 21;
  double plane_fit_smooth_range_px = 4.0;  ///< max disparity range in the window, px
  /// The plane replaces d only where its information-weighted RMS residual is ≤ this
  /// (a depth edge inside the window leaves a large residual), px.
  double plane_fit_max_residual_px = 0.3;
  double rectify_alpha = 0.0;  ///< cv::stereoRectify alpha (0: only valid pixels)
  /// Pad both rectified images on the left by num_disparities (and on the right by
  /// −min_disparity when it is negative), plus a block, before matching, and crop the result.
  /// OpenCV's SGBM and BM leave the leftmost min_disparity + num_disparities columns of the
  /// left image invalid (every candidate must lie inside the right image); with a converging
  /// rig min_disparity is large (hundreds of px) and that band covers the scene. Padded, every
  /// left pixel x ≥ min_disparity can match; matches landing in the padding are invalid.
  /// Costs matching time ∝ (W − min_disparity) / (W − min_disparity − num_disparities).
  /// kOpenCvSgbm (the plain reference) leaves it off.
  bool pad_borders = true;
  /// Refuse a pair given the wrong way round (left and right swapped, a common mistake that
  /// otherwise yields a sparse, wrong depth map and exit 0): the dominant shift of the rectified
  /// pair (phase correlation, downsampled to at most 320 px wide) is a negative disparity below
  /// the search range whose mirror lies inside it. Skipped where the correlation peak is weak
  /// (< 0.05). Measured on the bundled parallel-rig renders and the four Middlebury pairs, either
  /// way round: apparent disparities ±9.6–154 px, peaks 0.20–0.80. Where the search range spans
  /// zero (a converging rig) ComputeCapture decides instead by rectifying the pair the other way
  /// round: refused when its correlation peak is over 1.5× sharper (docs/capture.md). The plain
  /// reference preset (kOpenCvSgbm) leaves it off.
  bool check_pair_order = true;
  /// The cloth mask ComputeCapture and ComputeCaptureRectified make where no manual mask is
  /// given (SegmentCloth).
  SegmentationOptions segmentation;

  /// Settings of `preset` with everything else default.
  static StereoMatcherOptions FromPreset(MatcherPreset preset);
  /// Empty when valid, otherwise what is wrong (the field and the value).
  std::string Check() const;
};

/// What the matcher did.
struct StereoSummary {
  MatcherPreset preset = MatcherPreset::kSgbm;
  int min_disparity = 0;            ///< px, as used
  int num_disparities = 0;          ///< px, as used
  int num_pixels = 0;               ///< rectified left pixels
  int num_matched = 0;              ///< valid after the matcher's own checks
  int num_rejected_left_right = 0;  ///< removed by the right-matcher LR check
  int num_rejected_texture = 0;     ///< removed by texture validation
  int num_rejected_refinement = 0;  ///< refinement diverged there; matcher value kept
  int num_valid = 0;                ///< valid in the final rectified disparity
  double valid_fraction = 0;        ///< num_valid / num_pixels (rectified)
  /// Share of the original left image pixels with finite depth (ComputeCapture only).
  double depth_valid_fraction = 0;
  double match_time_s = 0;  ///< wall time of matching + validation + refinement, s
  std::string BriefReport() const;
};

/// Rectification of a calibrated pair (cv::stereoRectify, without CALIB_ZERO_DISPARITY, +
/// cv::initUndistortRectifyMap).
struct Rectification {
  cv::Mat R1, R2;  ///< 3×3 CV_64F, rectified_from_original rotations (left, right)
  cv::Mat P1, P2;  ///< 3×4 CV_64F projection matrices of the rectified cameras, px
  cv::Mat Q;       ///< 4×4 CV_64F, [X Y Z W]ᵀ = Q [x y d 1]ᵀ in the rectified left frame
  cv::Mat left_map_x, left_map_y;    ///< CV_32F H×W: rectified pixel → original left pixel
  cv::Mat right_map_x, right_map_y;  ///< CV_32F H×W: rectified pixel → original right pixel
  cv::Size size;                     ///< image size, px (same for original and rectified)
  double focal_px = 0;               ///< rectified focal length, px
  double baseline_m = 0;             ///< rectified baseline, metres
  /// cx1 − cx2 of P1, P2, px: the disparity of a point at depth Z is f·B/Z + this (0 for a
  /// parallel rig; a converging rig's rectified cameras keep their own principal points).
  double disparity_offset_px = 0;
  /// CV_32F H×W: original left pixel → rectified left pixel (inverse of left_map_*),
  /// used to register depth to the original left image.
  cv::Mat left_inverse_x, left_inverse_y;
};

/// Builds the rectification. Throws InputError if `calibration` is invalid, or if its right camera
/// lies above or below the left one (|T_y| > |T_x| after rectification: the matcher searches rows).
Rectification ComputeRectification(const StereoCalibration& calibration, double alpha = 0.0);
/// Remaps an original image onto the rectified grid (bilinear). `right` selects the camera.
cv::Mat RectifyImage(const Rectification& rectification, const cv::Mat& image, bool right);

/// Dense disparity of a rectified pair (CV_8UC1 or CV_8UC3, same size).
/// Returns H×W CV_32FC1 disparity in px (d = x_l − x_r), NaN where invalid, on the left grid.
/// Throws InputError for empty, mismatched or unsupported images or invalid options.
cv::Mat ComputeDisparityRectified(const cv::Mat& left, const cv::Mat& right,
                                  const StereoMatcherOptions& options,
                                  StereoSummary* summary = nullptr);

/// The subpixel ridge suppression alone: Gauss–Newton refinement of `disparity` (CV_32F px,
/// NaN invalid, modified in place) minimising Σ_window (L(x) − R(x − d))² on grey images.
/// A refined value is kept only where it lowers the windowed SSD, moved by ≤ max_step_px and
/// the window is a smooth surface (all valid, disparity range ≤ smooth_range_px); elsewhere
/// the input value stays. Returns the number of valid pixels that kept their input value.
int RefineDisparitySubpixel(const cv::Mat& left_gray, const cv::Mat& right_gray, cv::Mat* disparity,
                            int window_px, int iterations, double max_step_px,
                            double smooth_range_px = 2.0);

/// Information-weighted local plane fit: d(x) ← a of the weighted least-squares plane
/// d = a + b·(X − x) + c·(Y − y) over a window_px² window, weights |∂L/∂x|² of the band-passed
/// left image; only where the window is all valid with disparity range ≤ smooth_range_px
/// and the plane's weighted RMS residual ≤ max_residual_px.
/// Returns the number of pixels changed. `disparity` CV_32F px, NaN invalid, in place.
int SmoothDisparityLocalPlanes(const cv::Mat& left_gray, cv::Mat* disparity, int window_px,
                               double smooth_range_px, double max_residual_px);

/// Maps a rectified left disparity (CV_32F px, NaN invalid) to the ORIGINAL left image:
/// each original pixel is mapped into the rectified image (undistortPoints with R1, P1),
/// the disparity is sampled there (bilinear where the 4 neighbours agree within 1 px,
/// else nearest), reprojected with Q and rotated back with R1ᵀ.
/// `depth_m` ← H×W CV_32F Z in the original left camera frame, metres (NaN invalid);
/// `points_m` (optional) ← H×W CV_32FC3 xyz in the original left camera frame, metres.
void RegisterDisparityToLeft(const Rectification& rectification, const cv::Mat& disparity_rect,
                             cv::Mat* depth_m, cv::Mat* points_m);

/// Full capture from an ORIGINAL (unrectified) pair: rectify, match, validate, refine,
/// register depth and points to the original left image, segment the cloth
/// (SegmentCloth, see segmentation.h). `manual_mask` (CV_8UC1, nonzero = cloth, optional)
/// overrides the segmentation. Colour is the original left image (BGR). Throws InputError for
/// images of another size than the calibration's, identical left and right images, a rig whose
/// right camera lies above or below the left one (ComputeRectification), and a depth range that
/// needs more than the matcher's 1024 disparities or beyond ±8192 px (a baseline in mm).
Capture ComputeCapture(const cv::Mat& left, const cv::Mat& right,
                       const StereoCalibration& calibration, const StereoMatcherOptions& options,
                       StereoSummary* summary = nullptr, const cv::Mat& manual_mask = cv::Mat());

/// Capture of a pre-rectified pair (Middlebury): disparity only (color, disparity; depth
/// and points are left empty, the mask is the segmentation ∧ valid disparity).
Capture ComputeCaptureRectified(const cv::Mat& left, const cv::Mat& right,
                                const StereoMatcherOptions& options,
                                StereoSummary* summary = nullptr,
                                const cv::Mat& manual_mask = cv::Mat());

}  // namespace drapelab::capture
