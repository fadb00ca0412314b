#include "datasets/rig.h"

#include <cmath>
#include <sstream>

#include <Eigen/Geometry>

#include "core/error.h"

namespace drapelab::datasets {

namespace {

/// Rows are the camera axes in world coordinates: x right, y down, z forward (OpenCV).
Matrix3d CameraFromWorldRotation(const Vector3d& forward_world, const Vector3d& up_world,
                                 const std::string& what) {
  const Vector3d z = forward_world.normalized();
  const Vector3d x_raw = z.cross(up_world);
  DRAPELAB_CHECK_INPUT(x_raw.norm() > 1e-6 * up_world.norm(),
                       what << ": 'up' must not be parallel to the viewing direction");
  const Vector3d x = x_raw.normalized();
  const Vector3d y = z.cross(x);
  Matrix3d R;
  R.row(0) = x.transpose();
  R.row(1) = y.transpose();
  R.row(2) = z.transpose();
  return R;
}

RigidTransform FromRotationAndCentre(const Matrix3d& R, const Vector3d& centre) {
  return {R, -(R * centre)};
}

bool IsRotation(const Matrix3d& R) {
  return R.allFinite() && (R.transpose() * R - Matrix3d::Identity()).norm() < 1e-6 &&
         R.determinant() > 0;
}

}  // namespace

StereoCalibration StereoRig::Calibration() const {
  StereoCalibration c;
  c.image_width = image_width;
  c.image_height = image_height;
  c.left = left.intrinsics;
  c.right = right.intrinsics;
  c.R = right.camera_from_left.R;
  c.T = right.camera_from_left.t;
  return c;
}

const RigCamera& StereoRig::Camera(int index) const {
  DRAPELAB_CHECK(index >= 0 && index < num_cameras(), "camera index " << index);
  if (index == 0) return left;
  if (index == 1) return right;
  return *third;
}

RigidTransform StereoRig::CameraFromWorld(int index) const {
  return Camera(index).camera_from_left * left_from_world;
}

void StereoRig::Validate(const std::string& what) const {
  Calibration().Validate(what);
  DRAPELAB_CHECK_INPUT(IsRotation(left_from_world.R) && left_from_world.t.allFinite(),
                       what << ": left_from_world is not a rigid transform");
  if (third) {
    StereoCalibration c = Calibration();
    c.right = third->intrinsics;
    c.R = third->camera_from_left.R;
    c.T = third->camera_from_left.t;
    c.Validate(what + " (third camera)");
  }
}

void RigOptions::Validate(const std::string& what) const {
  DRAPELAB_CHECK_INPUT(
      image_width >= 16 && image_height >= 16 && image_width <= 16384 && image_height <= 16384,
      what << ": image_size_px must be within [16, 16384], got " << image_width << "×"
           << image_height);
  DRAPELAB_CHECK_INPUT(std::isfinite(focal_px) && focal_px > 0,
                       what << ": focal_px must be positive, got " << focal_px);
  DRAPELAB_CHECK_INPUT(principal_point_px.hasNaN() || principal_point_px.allFinite(),
                       what << ": principal_point_px must be finite");
  const auto n = distortion.size();
  DRAPELAB_CHECK_INPUT(n == 4 || n == 5 || n == 8,
                       what << ": distortion must have 4, 5 or 8 coefficients, got " << n);
  DRAPELAB_CHECK_INPUT(distortion.allFinite(), what << ": distortion must be finite");
  DRAPELAB_CHECK_INPUT(std::isfinite(baseline_m) && baseline_m > 0,
                       what << ": baseline_m must be positive, got " << baseline_m);
  DRAPELAB_CHECK_INPUT(target_m.allFinite() && eye_m.allFinite() && up.allFinite(),
                       what << ": target_m, eye_m and up must be finite");
  DRAPELAB_CHECK_INPUT((target_m - eye_m).norm() > 1e-3,
                       what << ": eye_m and target_m must differ");
  DRAPELAB_CHECK_INPUT(up.norm() > 0, what << ": up must be non-zero");
  if (third_offset_m) {
    DRAPELAB_CHECK_INPUT(third_offset_m->allFinite() && third_offset_m->norm() > 1e-4,
                         what << ": third_offset_m must be finite and non-zero");
  }
}

StereoRig MakeStereoRig(const RigOptions& o) {
  o.Validate("cameras");
  StereoRig rig;
  rig.image_width = o.image_width;
  rig.image_height = o.image_height;
  CameraIntrinsics intr;
  intr.K = Matrix3d::Identity();
  intr.K(0, 0) = intr.K(1, 1) = o.focal_px;
  const Vector2d pp = o.principal_point_px.hasNaN()
                          ? Vector2d(0.5 * (o.image_width - 1), 0.5 * (o.image_height - 1))
                          : o.principal_point_px;
  intr.K(0, 2) = pp.x();
  intr.K(1, 2) = pp.y();
  intr.distortion = o.distortion;

  const Matrix3d R_rig = CameraFromWorldRotation(o.target_m - o.eye_m, o.up, "cameras");
  const Vector3d x_rig = R_rig.row(0).transpose();
  const Vector3d c_left = o.eye_m - 0.5 * o.baseline_m * x_rig;
  const Vector3d c_right = o.eye_m + 0.5 * o.baseline_m * x_rig;
  Matrix3d R_left = R_rig, R_right = R_rig;
  if (o.converge) {
    R_left = CameraFromWorldRotation(o.target_m - c_left, o.up, "cameras");
    R_right = CameraFromWorldRotation(o.target_m - c_right, o.up, "cameras");
  }
  rig.left_from_world = FromRotationAndCentre(R_left, c_left);
  const RigidTransform right_from_world = FromRotationAndCentre(R_right, c_right);
  rig.left.intrinsics = intr;
  rig.right.intrinsics = intr;
  rig.right.camera_from_left = right_from_world * rig.left_from_world.Inverse();
  if (o.third_offset_m) {
    RigCamera third;
    third.intrinsics = intr;
    third.camera_from_left = {Matrix3d::Identity(), -*o.third_offset_m};
    rig.third = third;
  }
  rig.Validate("cameras");
  return rig;
}

}  // namespace drapelab::datasets
