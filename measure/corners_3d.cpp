#include "measure/corners_3d.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <sstream>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>

#include "core/error.h"

namespace drapelab::measure {

std::string_view ToString(CornerSource source) {
  switch (source) {
    case CornerSource::kNone:
      return "none";
    case CornerSource::kStereo:
      return "stereo";
    case CornerSource::kDepth:
      return "depth";
    case CornerSource::kRightDepth:
      return "right_depth";
  }
  return "none";
}

void Corner3dOptions::Check() const {
  DRAPELAB_CHECK_INPUT(max_reprojection_error_px > 0,
                       "corners3d.max_reprojection_error_px must be > 0");
  DRAPELAB_CHECK_INPUT(depth_window_radius_px >= 0, "corners3d.depth_window_radius_px must be ≥ 0");
  DRAPELAB_CHECK_INPUT(min_valid_fraction > 0 && min_valid_fraction <= 1,
                       "corners3d.min_valid_fraction must be in (0, 1]");
  DRAPELAB_CHECK_INPUT(depth_outlier_m > 0, "corners3d.depth_outlier_m must be > 0");
}

std::string Corner3dSummary::BriefReport() const {
  std::ostringstream s;
  s << num_stereo << " triangulated, " << num_depth << " from the depth map, " << num_none
    << " without 3D (" << num_stereo_rejected << " stereo matches rejected)";
  if (num_right_only > 0)
    s << "; " << num_right_only << " seen only in the right image, placed through the depth map";
  return s.str();
}

namespace {

// Residuals (left px, right px) − projections of X.
bool Residual(const StereoCalibration& calib, const Vector2d& pl, const Vector2d& pr,
              const Vector3d& X, Eigen::Vector4d* r) {
  Vector2d ql, qr;
  if (!ProjectPoint(calib.left, X, &ql)) return false;
  if (!ProjectPoint(calib.right, calib.R * X + calib.T, &qr)) return false;
  r->head<2>() = ql - pl;
  r->tail<2>() = qr - pr;
  return true;
}

double Median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

}  // namespace

std::vector<cv::Point2d> UndistortPixels(const CameraIntrinsics& cam,
                                         const std::vector<cv::Point2d>& px) {
  std::vector<cv::Point2d> out;
  if (px.empty()) return out;
  cv::Mat K(3, 3, CV_64F), D(1, static_cast<int>(cam.distortion.size()), CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) K.at<double>(r, c) = cam.K(r, c);
  for (int k = 0; k < cam.distortion.size(); ++k) D.at<double>(0, k) = cam.distortion(k);
  cv::undistortPoints(px, out, K, D);
  return out;
}

Vector2d UndistortPixel(const CameraIntrinsics& cam, const Vector2d& px) {
  const std::vector<cv::Point2d> out = UndistortPixels(cam, {{px.x(), px.y()}});
  return Vector2d(out[0].x, out[0].y);
}

bool TriangulatePoint(const StereoCalibration& calib, const Vector2d& px_left,
                      const Vector2d& px_right, Vector3d* xyz_m, double* rms_px) {
  const Vector2d a = UndistortPixel(calib.left, px_left), b = UndistortPixel(calib.right, px_right);
  Eigen::Matrix<double, 3, 4> P1 = Eigen::Matrix<double, 3, 4>::Zero(), P2;
  P1.leftCols<3>().setIdentity();
  P2.leftCols<3>() = calib.R;
  P2.col(3) = calib.T;
  Eigen::Matrix4d A;
  A.row(0) = a.x() * P1.row(2) - P1.row(0);
  A.row(1) = a.y() * P1.row(2) - P1.row(1);
  A.row(2) = b.x() * P2.row(2) - P2.row(0);
  A.row(3) = b.y() * P2.row(2) - P2.row(1);
  Eigen::JacobiSVD<Eigen::Matrix4d> svd(A, Eigen::ComputeFullV);
  const Eigen::Vector4d h = svd.matrixV().col(3);
  if (std::abs(h(3)) < 1e-12) return false;
  Vector3d X = h.head<3>() / h(3);
  if (X.z() <= 0 || (calib.R * X + calib.T).z() <= 0) return false;
  // Gauss–Newton on the pixel reprojection error (numerical Jacobian; 3 unknowns).
  Eigen::Vector4d r;
  if (!Residual(calib, px_left, px_right, X, &r)) return false;
  for (int it = 0; it < 10; ++it) {
    Eigen::Matrix<double, 4, 3> J;
    for (int k = 0; k < 3; ++k) {
      const double step = 1e-6 * std::max(1.0, X.norm());
      Vector3d Xp = X, Xm = X;
      Xp(k) += step;
      Xm(k) -= step;
      Eigen::Vector4d rp, rm;
      if (!Residual(calib, px_left, px_right, Xp, &rp) ||
          !Residual(calib, px_left, px_right, Xm, &rm))
        return false;
      J.col(k) = (rp - rm) / (2 * step);
    }
    const Vector3d dx = (J.transpose() * J).ldlt().solve(-J.transpose() * r);
    X += dx;
    if (!Residual(calib, px_left, px_right, X, &r)) return false;
    if (dx.norm() < 1e-10) break;
  }
  *xyz_m = X;
  *rms_px = std::sqrt(r.squaredNorm() / 4.0);
  return true;
}

bool LookupDepth(const capture::Capture& capture, const StereoCalibration* calib,
                 const Vector2d& px, const Corner3dOptions& options, Vector3d* xyz_m) {
  const int r = options.depth_window_radius_px;
  const int cx = static_cast<int>(std::lround(px.x())), cy = static_cast<int>(std::lround(px.y()));
  const int window = (2 * r + 1) * (2 * r + 1);
  if (calib && !capture.depth.empty()) {
    std::vector<double> z;
    for (int y = cy - r; y <= cy + r; ++y)
      for (int x = cx - r; x <= cx + r; ++x) {
        if (x < 0 || y < 0 || x >= capture.depth.cols || y >= capture.depth.rows) continue;
        const float d = capture.depth.at<float>(y, x);
        if (std::isfinite(d) && d > 0) z.push_back(d);
      }
    if (z.size() < std::max(1.0, options.min_valid_fraction * window)) return false;
    const double m = Median(z);
    std::vector<double> inliers;
    for (double v : z)
      if (std::abs(v - m) <= options.depth_outlier_m) inliers.push_back(v);
    if (inliers.empty()) return false;
    const double depth = Median(inliers);
    const Vector2d n = UndistortPixel(calib->left, px);
    *xyz_m = depth * Vector3d(n.x(), n.y(), 1.0);
    return true;
  }
  if (!capture.points.empty()) {
    std::vector<double> xs, ys, zs;
    for (int y = cy - r; y <= cy + r; ++y)
      for (int x = cx - r; x <= cx + r; ++x) {
        if (x < 0 || y < 0 || x >= capture.points.cols || y >= capture.points.rows) continue;
        const cv::Vec3f p = capture.points.at<cv::Vec3f>(y, x);
        if (std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]) && p[2] > 0) {
          xs.push_back(p[0]);
          ys.push_back(p[1]);
          zs.push_back(p[2]);
        }
      }
    if (zs.size() < std::max(1.0, options.min_valid_fraction * window)) return false;
    const double m = Median(zs);
    std::vector<double> ix, iy, iz;
    for (size_t k = 0; k < zs.size(); ++k)
      if (std::abs(zs[k] - m) <= options.depth_outlier_m) {
        ix.push_back(xs[k]);
        iy.push_back(ys[k]);
        iz.push_back(zs[k]);
      }
    if (iz.empty()) return false;
    *xyz_m = Vector3d(Median(ix), Median(iy), Median(iz));
    return true;
  }
  return false;
}

std::vector<double> DepthPredictionsAlongGridLines(
    int i, int j, const std::map<std::pair<int, int>, double>& z_m) {
  auto at = [&](int a, int b, double* v) {
    const auto it = z_m.find({a, b});
    if (it == z_m.end()) return false;
    *v = it->second;
    return true;
  };
  std::vector<double> out;
  for (const auto& [di, dj] : {std::pair{1, 0}, std::pair{0, 1}}) {
    double zm, zp, z1, z2;
    if (at(i - di, j - dj, &zm) && at(i + di, j + dj, &zp)) out.push_back(0.5 * (zm + zp));
    for (int sgn : {1, -1})
      if (at(i + sgn * di, j + sgn * dj, &z1) && at(i + 2 * sgn * di, j + 2 * sgn * dj, &z2))
        out.push_back(2 * z1 - z2);
  }
  return out;
}

std::vector<Corner3d> ComputeCorners3d(const std::vector<Corner>& left_corners,
                                       const std::vector<Corner>* right_corners,
                                       const capture::Capture& capture,
                                       const StereoCalibration* calib,
                                       const Corner3dOptions& options, Corner3dSummary* summary) {
  options.Check();
  Corner3dSummary local;
  Corner3dSummary& sum = summary ? *summary : local;
  sum = Corner3dSummary();
  std::map<std::pair<int, int>, const Corner*> right;
  if (right_corners)
    for (const auto& c : *right_corners) right[{c.i, c.j}] = &c;
  std::vector<Corner3d> out;
  out.reserve(left_corners.size());
  std::vector<std::optional<Vector3d>> depth_of;  // per output corner: the depth lookup
  for (const auto& c : left_corners) {
    Corner3d p;
    p.i = c.i;
    p.j = c.j;
    p.px_left = c.px;
    auto it = right.find({c.i, c.j});
    Vector3d depth_xyz;
    const bool have_depth = LookupDepth(capture, calib, c.px, options, &depth_xyz);
    depth_of.push_back(have_depth ? std::optional<Vector3d>(depth_xyz) : std::nullopt);
    if (calib && it != right.end()) {
      const Corner& r = *it->second;
      // The pair to triangulate: the same estimator in both images (see Corner3dOptions).
      Vector2d tl = c.px, tr = r.px;
      if (options.same_estimator_in_both && c.line_fit != r.line_fit && c.px_gradient.allFinite() &&
          r.px_gradient.allFinite()) {
        tl = c.px_gradient;
        tr = r.px_gradient;
      }
      Vector3d X;
      double rms;
      bool ok =
          TriangulatePoint(*calib, tl, tr, &X, &rms) && rms <= options.max_reprojection_error_px;
      if (ok && have_depth && options.max_depth_disagreement_m > 0 &&
          std::abs(X.z() - depth_xyz.z()) > options.max_depth_disagreement_m)
        ok = false;
      if (ok) {
        p.xyz_m = X;
        p.px_right = tr;
        p.reprojection_error_px = rms;
        p.source = CornerSource::kStereo;
        ++sum.num_stereo;
        out.push_back(p);
        continue;
      }
      ++sum.num_stereo_rejected;
    }
    if (have_depth) {
      p.xyz_m = depth_xyz;
      p.source = CornerSource::kDepth;
      ++sum.num_depth;
    } else {
      ++sum.num_none;
    }
    out.push_back(p);
  }
  // Depth along the grid lines is smooth: a stereo depth far from every prediction by its stereo
  // neighbours (the midpoint of the two neighbours along a line, or 2 z₁ − z₂ from the two
  // inwards) is a corner misplaced in one image along the epipolar line (the reprojection error
  // cannot see that; seed_top_edge: 18 mm at (0,23), 2.6 px off in the right image only). It
  // falls back to the depth lookup.
  if (options.max_depth_roughness_m > 0) {
    std::map<std::pair<int, int>, double> z;
    for (const auto& p : out)
      if (p.source == CornerSource::kStereo) z[{p.i, p.j}] = p.xyz_m.z();
    for (size_t k = 0; k < out.size(); ++k) {
      Corner3d& p = out[k];
      if (p.source != CornerSource::kStereo) continue;
      double best = std::numeric_limits<double>::infinity();
      for (double prediction : DepthPredictionsAlongGridLines(p.i, p.j, z))
        best = std::min(best, std::abs(p.xyz_m.z() - prediction));
      if (!std::isfinite(best) || best <= options.max_depth_roughness_m) continue;
      --sum.num_stereo;
      ++sum.num_stereo_rejected;
      p.px_right = Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
      p.reprojection_error_px = std::numeric_limits<double>::quiet_NaN();
      if (depth_of[k]) {
        p.xyz_m = *depth_of[k];
        p.source = CornerSource::kDepth;
        ++sum.num_depth;
      } else {
        p.xyz_m = Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
        p.source = CornerSource::kNone;
        ++sum.num_none;
      }
    }
  }
  return out;
}

}  // namespace drapelab::measure
