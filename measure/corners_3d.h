#pragma once
/// 3D positions of the detected grid intersections, in the original left camera frame (metres):
/// stereo triangulation of corners matched by (i,j) in the right image, falling back to a robust
/// local lookup in the capture's depth map (or point cloud). Each corner says which it used.
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "capture/capture_types.h"
#include "core/stereo_calibration.h"
#include "core/types.h"
#include "measure/grid_detection.h"

namespace drapelab::measure {

/// Where a corner's xyz came from: triangulated from both images (kStereo), the depth map at the
/// left corner (kDepth), or — an intersection only the right image shows — where the right
/// camera's ray through the right corner meets the depth map's surface, which also gives its left
/// pixel (kRightDepth, TransferRightCornerToLeft in measure_capture.h).
enum class CornerSource { kNone, kStereo, kDepth, kRightDepth };
/// "none", "stereo", "depth", "right_depth".
std::string_view ToString(CornerSource source);

struct Corner3dOptions {
  /// Stereo matches whose refined triangulation reprojects worse than this (either image) fall
  /// back to the depth lookup, pixels.
  double max_reprojection_error_px = 1.0;
  /// Half-size of the depth-map window for the fallback lookup, pixels.
  int depth_window_radius_px = 3;
  /// Minimum fraction of valid depth samples in the window.
  double min_valid_fraction = 0.3;
  /// Depth samples farther than this from the window median are outliers, metres.
  double depth_outlier_m = 0.01;
  /// If the stereo depth disagrees with the depth map by more than this, the stereo match is
  /// discarded (a wrong match), metres. ≤ 0 disables the check.
  double max_depth_disagreement_m = 0.03;
  /// Triangulate inside the grid with the same estimator in both images: the gradient estimates
  /// (`Corner::px_gradient`) unless both images took the line-profile fit. The gradient
  /// estimate's bias (a fold's shading) is nearly the same in both images and cancels in the
  /// disparity; a line fit in one image and the gradient estimate in the other does not
  /// (seed_top_edge: 3D RMS 1.28 → see docs/measure.md). `Corner3d::px_left` stays `Corner::px`.
  bool same_estimator_in_both = true;
  /// A stereo depth further than this from every prediction by its stereo neighbours along the
  /// grid lines (midpoint of the two neighbours, or linear from the two inwards) falls back to
  /// the depth lookup, metres. ≤ 0 disables the check.
  double max_depth_roughness_m = 0.006;
  void Check() const;
};

struct Corner3d {
  int i = 0, j = 0;                     ///< grid index
  Vector2d px_left = Vector2d::Zero();  ///< pixels, original left image
  Vector2d px_right =
      Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());  ///< pixels (stereo only)
  Vector3d xyz_m =
      Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());  ///< left camera frame
  CornerSource source = CornerSource::kNone;
  double reprojection_error_px =
      std::numeric_limits<double>::quiet_NaN();  ///< RMS of both views (stereo)
};

struct Corner3dSummary {
  int num_stereo = 0, num_depth = 0, num_none = 0;
  int num_stereo_rejected = 0;  ///< matched by (i,j) but failed the reprojection/depth checks
  /// Seen only in the right image and placed in the left through the depth map (kRightDepth).
  int num_right_only = 0;
  std::string BriefReport() const;
};

/// The undistorted normalised image coordinates (x/z, y/z) of pixel px (original image) of
/// `camera`: the direction (x, y, 1) of its ray in the camera frame.
Vector2d UndistortPixel(const CameraIntrinsics& camera, const Vector2d& px);
/// The same for many pixels at once (one cv::undistortPoints call), in their order.
std::vector<cv::Point2d> UndistortPixels(const CameraIntrinsics& camera,
                                         const std::vector<cv::Point2d>& px);

/// Linear (DLT, Hartley & Zisserman 12.2) triangulation on undistorted normalised coordinates,
/// then Gauss–Newton on the pixel reprojection error in both images (with distortion). px in
/// the original images; returns xyz in the left camera frame (metres) and the RMS reprojection
/// error (pixels). Returns false when the point is behind either camera.
bool TriangulatePoint(const StereoCalibration& calib, const Vector2d& px_left,
                      const Vector2d& px_right, Vector3d* xyz_m, double* rms_px);

/// Robust local depth lookup at px (left image): median of the valid depths in the window after
/// rejecting outliers, back-projected through the left camera (needs `calib`) — or the median
/// of `capture.points` when there is no calibration. Returns false when too few samples.
bool LookupDepth(const capture::Capture& capture, const StereoCalibration* calib,
                 const Vector2d& px, const Corner3dOptions& options, Vector3d* xyz_m);

/// Depth of intersection (i,j) predicted by its neighbours along the grid lines, metres: the
/// midpoint of the two beside it along a line, and 2 z₁ − z₂ from the two inwards on either side
/// (up to 6 predictions; none where the neighbours are missing). z_m: depth per (i,j), metres.
std::vector<double> DepthPredictionsAlongGridLines(
    int i, int j, const std::map<std::pair<int, int>, double>& z_m);

/// xyz for every left corner: triangulated with the right corner of the same (i,j) when
/// `right_corners` and `calib` are given and the checks pass, else the depth lookup.
std::vector<Corner3d> ComputeCorners3d(const std::vector<Corner>& left_corners,
                                       const std::vector<Corner>* right_corners,
                                       const capture::Capture& capture,
                                       const StereoCalibration* calib,
                                       const Corner3dOptions& options = {},
                                       Corner3dSummary* summary = nullptr);

}  // namespace drapelab::measure
