#pragma once
/// StereoRig: the calibrated cameras that photograph a synthetic drape (left, right and an
/// optional third camera, as in the trinocular Digiclops), with the world ↔ left-camera pose.
///
/// Frames (DESIGN.md): camera frames follow OpenCV (x right, y down, z forward); the world frame
/// is the scene's frame (sim:: positions, gravity along −y in the default scene). Poses are
/// written `b_from_a` (x_b = R_b_from_a · x_a + t_b_from_a).
#include <limits>
#include <optional>
#include <string>

#include "core/stereo_calibration.h"
#include "core/types.h"

namespace drapelab::datasets {

/// A rigid transform x_b = R · x_a + t (metres).
struct RigidTransform {
  Matrix3d R = Matrix3d::Identity();
  Vector3d t = Vector3d::Zero();  ///< metres

  Vector3d operator*(const Vector3d& x) const { return R * x + t; }
  RigidTransform Inverse() const { return {R.transpose(), -(R.transpose() * t)}; }
  /// Composition: (this ∘ other)(x) = this(other(x)).
  RigidTransform operator*(const RigidTransform& other) const {
    return {R * other.R, R * other.t + t};
  }
};

/// A camera of the rig: intrinsics and its pose relative to the left camera.
struct RigCamera {
  CameraIntrinsics intrinsics;
  RigidTransform camera_from_left;  ///< identity for the left camera
};

/// The rig: image size, the cameras and where the left camera sits in the world.
struct StereoRig {
  int image_width = 1024;          ///< pixels
  int image_height = 768;          ///< pixels
  RigCamera left;                  ///< camera_from_left = identity
  RigCamera right;                 ///< camera_from_left = (R, T) of calib.yaml
  std::optional<RigCamera> third;  ///< optional third camera (trinocular rig)
  RigidTransform left_from_world;  ///< world (scene) frame → left camera frame

  /// The left/right pair as a StereoCalibration (calib.yaml contents): K1/D1, K2/D2 and
  /// R = right.camera_from_left.R, T = right.camera_from_left.t (metres).
  StereoCalibration Calibration() const;
  /// world → camera frame of camera `index` (0 left, 1 right, 2 third).
  RigidTransform CameraFromWorld(int index) const;
  const RigCamera& Camera(int index) const;
  int num_cameras() const { return third ? 3 : 2; }
  /// Throws InputError naming `what` unless the sizes are positive, the intrinsics valid
  /// (StereoCalibration::Validate) and the poses rotations.
  void Validate(const std::string& what = "rig") const;
};

/// How to place a rig in the world (the `cameras` block of scene.json, docs/synth.md).
struct RigOptions {
  int image_width = 1024;    ///< pixels
  int image_height = 768;    ///< pixels
  double focal_px = 1250.0;  ///< fx = fy, pixels (≈ 35° vertical field of view)
  /// Principal point, pixels; NaN → the image centre ((W−1)/2, (H−1)/2).
  Vector2d principal_point_px = Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  /// OpenCV distortion (k1, k2, p1, p2, k3), the same for every camera, dimensionless.
  Eigen::VectorXd distortion = Eigen::VectorXd::Zero(5);
  double baseline_m = 0.12;  ///< distance between the left and right camera centres, m
  Vector3d target_m = Vector3d(0.21, 0.25, 0.0);  ///< world point the rig looks at, m
  /// Midpoint between the left and right camera centres, world, m.
  Vector3d eye_m = Vector3d(0.21, 0.25, 1.0);
  Vector3d up = Vector3d(0.0, 1.0, 0.0);  ///< world direction that appears image-up
  /// true: each camera is turned to look at target_m (converging axes, toe-in);
  /// false: parallel optical axes along target − eye.
  bool converge = false;
  /// Optional third camera: its centre relative to the left camera, in the left camera frame,
  /// m (e.g. (0, −0.10, 0): 10 cm above the left camera); parallel to the left camera.
  std::optional<Vector3d> third_offset_m;

  /// Throws InputError naming `what` and the field unless all values are finite and sensible.
  void Validate(const std::string& what = "cameras") const;
};

/// Builds a rig from placement options (the default: 1024×768, f = 1250 px, 12 cm baseline,
/// cameras 1 m in front of the default 0.42 × 0.50 m cloth, which then fills most of the
/// frame). Throws InputError for invalid options. Write its Calibration() as calib.yaml with
/// capture::WriteCalibrationYaml.
StereoRig MakeStereoRig(const RigOptions& options = RigOptions());

}  // namespace drapelab::datasets
