#pragma once
/// StereoCalibration: intrinsics and extrinsics of a stereo rig (plain Eigen; the calib.yaml
/// reader/writer lives in capture/).
#include <string>

#include <Eigen/Core>

#include "core/types.h"

namespace drapelab {

/// Pinhole camera with OpenCV's distortion model (k1, k2, p1, p2[, k3[, k4, k5, k6]]).
struct CameraIntrinsics {
  Matrix3d K = Matrix3d::Identity();                      ///< [fx 0 cx; 0 fy cy; 0 0 1], pixels
  Eigen::VectorXd distortion = Eigen::VectorXd::Zero(5);  ///< OpenCV order, dimensionless
};

/// A calibrated stereo pair, OpenCV's stereoCalibrate convention:
/// x_right = R · x_left + T, T in metres; pixel coordinates with pixel centres at integers.
struct StereoCalibration {
  int image_width = 0;   ///< pixels
  int image_height = 0;  ///< pixels
  CameraIntrinsics left;
  CameraIntrinsics right;
  Matrix3d R = Matrix3d::Identity();  ///< rotation left → right camera frame
  Vector3d T = Vector3d::Zero();      ///< translation left → right camera frame, metres

  /// Baseline length ‖T‖, metres.
  double baseline_m() const { return T.norm(); }
  /// Throws InputError naming `what` unless sizes are positive, K's are valid upper-triangular
  /// pinhole matrices, R is a rotation (‖RᵀR − I‖ < 1e-6) and T is finite and non-zero.
  void Validate(const std::string& what = "calibration") const;
};

/// Projects a point in a camera's own frame (metres, z forward) to pixels, with distortion.
/// Returns false when z ≤ 0.
bool ProjectPoint(const CameraIntrinsics& camera, const Vector3d& xyz_in_camera, Vector2d* px);

}  // namespace drapelab
