#include "core/stereo_calibration.h"

#include <cmath>

#include <Eigen/Dense>

#include "core/error.h"

namespace drapelab {

namespace {
void ValidateCamera(const CameraIntrinsics& cam, const std::string& what) {
  const Matrix3d& K = cam.K;
  DRAPELAB_CHECK_INPUT(K.allFinite() && K(0, 0) > 0 && K(1, 1) > 0 && K(1, 0) == 0 &&
                           K(2, 0) == 0 && K(2, 1) == 0 && K(2, 2) == 1,
                       what << ": camera matrix must be [fx s cx; 0 fy cy; 0 0 1] with fx, fy > 0");
  const auto n = cam.distortion.size();
  DRAPELAB_CHECK_INPUT(n == 4 || n == 5 || n == 8 || n == 12 || n == 14,
                       what << ": distortion must have 4, 5, 8, 12 or 14 coefficients, got " << n);
  DRAPELAB_CHECK_INPUT(cam.distortion.allFinite(), what << ": distortion is not finite");
}
}  // namespace

void StereoCalibration::Validate(const std::string& what) const {
  DRAPELAB_CHECK_INPUT(
      image_width > 0 && image_height > 0 && image_width <= 65536 && image_height <= 65536,
      what << ": image size must be 1–65536 pixels each way, got " << image_width << "×"
           << image_height);
  ValidateCamera(left, what + " (left camera, K1/D1)");
  ValidateCamera(right, what + " (right camera, K2/D2)");
  DRAPELAB_CHECK_INPUT(R.allFinite() && (R.transpose() * R - Matrix3d::Identity()).norm() < 1e-6 &&
                           R.determinant() > 0,
                       what << ": R is not a rotation matrix");
  DRAPELAB_CHECK_INPUT(T.allFinite() && T.norm() > 0, what << ": T must be finite and non-zero");
}

bool ProjectPoint(const CameraIntrinsics& camera, const Vector3d& p, Vector2d* px) {
  if (!(p.z() > 0)) return false;
  const double x = p.x() / p.z(), y = p.y() / p.z();
  const auto& d = camera.distortion;
  auto coef = [&](int k) { return k < d.size() ? d[k] : 0.0; };
  const double k1 = coef(0), k2 = coef(1), p1 = coef(2), p2 = coef(3), k3 = coef(4);
  const double k4 = coef(5), k5 = coef(6), k6 = coef(7);
  const double s1 = coef(8), s2 = coef(9), s3 = coef(10), s4 = coef(11);
  const double r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
  const double radial = (1 + k1 * r2 + k2 * r4 + k3 * r6) / (1 + k4 * r2 + k5 * r4 + k6 * r6);
  const double xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) + s1 * r2 + s2 * r4;
  const double yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y + s3 * r2 + s4 * r4;
  const Matrix3d& K = camera.K;
  *px = Vector2d(K(0, 0) * xd + K(0, 1) * yd + K(0, 2), K(1, 1) * yd + K(1, 2));
  return true;
}

}  // namespace drapelab
