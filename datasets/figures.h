#pragma once
/// Pictures of per-triangle quantities on a cloth: colour maps, colour bars, the flat (u,v)
/// layout of the cloth and overlays on a camera image. Shared by `drapelab maps` and the fit
/// report. Text is ASCII (OpenCV Hershey fonts).
#include <string>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/cloth_mesh.h"
#include "core/stereo_calibration.h"

namespace drapelab::datasets {

enum class ColorMapKind {
  kSequential,  ///< viridis (perceptually uniform), for magnitudes
  kDiverging,   ///< cool–warm (Moreland 2009), symmetric about 0, for signed quantities
};

/// A value → colour mapping with its labels.
struct ColorScale {
  double min = 0.0;  ///< value at the low end of the bar, in `unit`
  double max = 1.0;  ///< value at the high end
  ColorMapKind kind = ColorMapKind::kSequential;
  std::string title;  ///< e.g. "Strain along u (warp)"
  std::string unit;   ///< e.g. "%"

  /// BGR colour of a value (clamped to [min, max]); grey for NaN.
  cv::Vec3b Color(double value) const;
};

/// A scale covering the 2nd–98th percentile of the finite values (robust to a few outliers);
/// diverging scales are symmetric about zero. All-NaN or constant values get a unit-wide range.
ColorScale AutoScale(const Eigen::VectorXd& values, ColorMapKind kind, const std::string& title,
                     const std::string& unit);

/// Viridis / cool–warm colour of t ∈ [0,1] (BGR).
cv::Vec3b Viridis(double t);
cv::Vec3b CoolWarm(double t);

/// The flat cloth in its rest (u,v) layout (u to the right, v up), each triangle filled with the
/// colour of its value (NaN = grey, a hole), with a title, axes in mm and a colour bar.
/// `values`: M per-triangle values. Returns a CV_8UC3 BGR image about `width_px` wide.
cv::Mat RenderUvLayout(const ClothMesh& mesh, const Eigen::VectorXd& values,
                       const ColorScale& scale, int width_px = 900);

/// The map drawn over a camera image: triangles of `mesh` (xyz in that camera's frame, m)
/// projected with `camera` and blended (opacity `alpha`) over `image` (CV_8UC3 BGR), far
/// triangles first; NaN triangles are left undrawn. Title and colour bar are added beside it.
cv::Mat RenderImageOverlay(const cv::Mat& image, const ClothMesh& mesh,
                           const CameraIntrinsics& camera, const Eigen::VectorXd& values,
                           const ColorScale& scale, double alpha = 0.65);

/// Estimates a distortion-free pinhole camera from an organised point cloud (CV_32FC3, the
/// camera-frame xyz of each pixel, NaN invalid) by least squares on px = fx X/Z + cx,
/// py = fy Y/Z + cy. Returns false when fewer than 100 valid pixels or the fit's RMS exceeds
/// 0.5 px (the cloud is not an organised pinhole cloud). `rms_px` receives the fit's RMS.
bool EstimateIntrinsicsFromPoints(const cv::Mat& points_xyz_m, CameraIntrinsics* camera,
                                  double* rms_px);

}  // namespace drapelab::datasets
