#include "measure/measure_capture.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <future>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <tuple>
#include <utility>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/image_io.h"
#include "core/atomic_file.h"
#include "core/error.h"

namespace drapelab::measure {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The valid depths (finite, > 0) in the (2r+1)² window around px: (x − cx, y − cy, z in metres)
// for the pixels (x, y) inside the image, (cx, cy) = px rounded.
std::vector<Vector3d> DepthSamples(const cv::Mat& depth, const Vector2d& px, int r) {
  const int cx = static_cast<int>(std::lround(px.x())), cy = static_cast<int>(std::lround(px.y()));
  std::vector<Vector3d> samples;
  for (int y = cy - r; y <= cy + r; ++y)
    for (int x = cx - r; x <= cx + r; ++x) {
      if (x < 0 || y < 0 || x >= depth.cols || y >= depth.rows) continue;
      const float z = depth.at<float>(y, x);
      if (std::isfinite(z) && z > 0) samples.emplace_back(x - cx, y - cy, z);
    }
  return samples;
}

// True when more than max_fraction of the valid depths in the (2r+1)² window around px deviate
// from their least-squares plane by more than step_m.
bool OffPlane(const cv::Mat& depth, const Vector2d& px, int r, double step_m, double max_fraction) {
  const std::vector<Vector3d> samples = DepthSamples(depth, px, r);
  if (samples.size() < 10) return false;
  Eigen::MatrixXd A(samples.size(), 3);
  Eigen::VectorXd b(samples.size());
  for (size_t k = 0; k < samples.size(); ++k) {
    A.row(k) << 1.0, samples[k].x(), samples[k].y();
    b(k) = samples[k].z();
  }
  const Eigen::Vector3d plane = A.colPivHouseholderQr().solve(b);
  const Eigen::VectorXd residual = b - A * plane;
  int outliers = 0;
  for (int k = 0; k < residual.size(); ++k) outliers += std::abs(residual(k)) > step_m ? 1 : 0;
  return outliers > max_fraction * residual.size();
}

// True when the depth map has a discontinuity within r pixels of px: two 4-adjacent valid pixels
// whose depths differ by more than step_m and by more than jump_ratio times the differences
// beside them along the same row or column (a steep, continuous surface — a fold seen nearly
// edge-on — changes depth by similar amounts from pixel to pixel; an occluding edge jumps).
bool AtDepthJump(const cv::Mat& depth, const Vector2d& px, int r, double step_m,
                 double jump_ratio) {
  const int cx = static_cast<int>(std::lround(px.x())), cy = static_cast<int>(std::lround(px.y()));
  auto z = [&](int x, int y) {
    if (x < 0 || y < 0 || x >= depth.cols || y >= depth.rows) return kNaN;
    const float v = depth.at<float>(y, x);
    return std::isfinite(v) && v > 0 ? double(v) : kNaN;
  };
  for (int y = cy - r; y <= cy + r; ++y)
    for (int x = cx - r; x <= cx + r; ++x)
      for (const auto& [dx, dy] : {std::pair{1, 0}, std::pair{0, 1}}) {
        const double a = z(x, y), b = z(x + dx, y + dy);
        if (!std::isfinite(a) || !std::isfinite(b) || std::abs(b - a) <= step_m) continue;
        const double before = a - z(x - dx, y - dy);
        const double after = z(x + 2 * dx, y + 2 * dy) - b;
        // Beside the step: the surface's own slope on both sides (a step at a hole or the depth
        // map's edge is not judged: stereo matching leaves holes and speckle at edges).
        if (!std::isfinite(before) || !std::isfinite(after)) continue;
        if (std::abs(b - a) > jump_ratio * std::max(std::abs(before), std::abs(after))) return true;
      }
  return false;
}

cv::Mat ToCvK(const Matrix3d& K) {
  cv::Mat m(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.at<double>(r, c) = K(r, c);
  return m;
}
cv::Mat ToCvD(const Eigen::VectorXd& d) {
  cv::Mat m(1, static_cast<int>(d.size()), CV_64F);
  for (int k = 0; k < d.size(); ++k) m.at<double>(0, k) = d(k);
  return m;
}

}  // namespace

cv::Mat BackProjectDepth(const capture::Capture& capture, const StereoCalibration* calib, int step,
                         const cv::Mat& only) {
  const int H = capture.depth.empty() ? capture.points.rows : capture.depth.rows;
  const int W = capture.depth.empty() ? capture.points.cols : capture.depth.cols;
  const int h = (H + step - 1) / step, w = (W + step - 1) / step;
  cv::Mat xyz(h, w, CV_32FC3, cv::Scalar::all(kNaN));
  if (calib && !capture.depth.empty()) {
    std::vector<cv::Point2d> px;
    std::vector<cv::Point> at;  // (x, y) in xyz of each px
    std::vector<float> depth;   // and its depth
    px.reserve(size_t(h) * w);
    at.reserve(size_t(h) * w);
    depth.reserve(size_t(h) * w);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const float z = capture.depth.at<float>(y * step, x * step);
        if (!std::isfinite(z) || z <= 0) continue;
        if (!only.empty() && !only.at<uint8_t>(y * step, x * step)) continue;
        px.emplace_back(x * step, y * step);
        at.emplace_back(x, y);
        depth.push_back(z);
      }
    if (px.empty()) return xyz;
    const std::vector<cv::Point2d> n = UndistortPixels(calib->left, px);
    for (size_t k = 0; k < px.size(); ++k)
      xyz.at<cv::Vec3f>(at[k]) =
          cv::Vec3f(float(n[k].x * depth[k]), float(n[k].y * depth[k]), depth[k]);
    return xyz;
  }
  DRAPELAB_CHECK_INPUT(!capture.points.empty(),
                       "3D from the depth map needs the calibration (--calib) or /capture/points");
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      xyz.at<cv::Vec3f>(y, x) = capture.points.at<cv::Vec3f>(y * step, x * step);
  return xyz;
}

namespace {

// The cloth mask seen by the right camera: left cloth pixels with depth, projected.
cv::Mat RightMaskFromLeft(const capture::Capture& capture, const StereoCalibration& calib,
                          cv::Size size) {
  if (capture.depth.empty() || capture.mask.empty()) return {};
  const cv::Mat xyz = BackProjectDepth(capture, &calib, 2, capture.mask);
  std::vector<cv::Point3d> points;
  for (int y = 0; y < xyz.rows; ++y)
    for (int x = 0; x < xyz.cols; ++x) {
      const cv::Vec3f p = xyz.at<cv::Vec3f>(y, x);
      if (std::isfinite(p[2]) && capture.mask.at<uint8_t>(y * 2, x * 2))
        points.emplace_back(p[0], p[1], p[2]);
    }
  if (points.empty()) return {};
  cv::Mat R = ToCvK(calib.R), rvec,
          tvec = (cv::Mat_<double>(3, 1) << calib.T.x(), calib.T.y(), calib.T.z());
  cv::Rodrigues(R, rvec);
  std::vector<cv::Point2d> projected;
  cv::projectPoints(points, rvec, tvec, ToCvK(calib.right.K), ToCvD(calib.right.distortion),
                    projected);
  cv::Mat mask = cv::Mat::zeros(size, CV_8U);
  for (const auto& p : projected) {
    const int x = static_cast<int>(std::lround(p.x)), y = static_cast<int>(std::lround(p.y));
    if (x >= 0 && y >= 0 && x < size.width && y < size.height) mask.at<uint8_t>(y, x) = 1;
  }
  cv::morphologyEx(mask, mask, cv::MORPH_CLOSE,
                   cv::getStructuringElement(cv::MORPH_RECT, cv::Size(7, 7)));
  return mask;
}

}  // namespace

namespace {

// AtOcclusionEdge with a window of radius r (pixels).
bool AtOcclusionEdgeWithin(const cv::Mat& depth, const Vector2d& px, int r,
                           const MeasureOptions& options) {
  DRAPELAB_CHECK_INPUT(depth.empty() || depth.type() == CV_32FC1,
                       "depth map must be CV_32FC1 (metres)");
  if (options.occlusion_depth_step_m <= 0 || depth.empty()) return false;
  // The step test first: it is cheaper than the plane fit and false on most of the cloth.
  return AtDepthJump(depth, px, r, options.occlusion_depth_step_m, options.occlusion_jump_ratio) &&
         OffPlane(depth, px, r, options.occlusion_depth_step_m, options.max_occluded_fraction);
}

}  // namespace

bool AtOcclusionEdge(const cv::Mat& depth, const Vector2d& px, const MeasureOptions& options) {
  return AtOcclusionEdgeWithin(depth, px, options.occlusion_window_radius_px, options);
}

namespace {
// True where p's depth lies within tolerance_m of every prediction by its neighbours in z_m
// (DepthPredictionsAlongGridLines), and there is at least one.
bool ConfirmedByEveryPrediction(const Corner3d& p, const std::map<std::pair<int, int>, double>& z_m,
                                double tolerance_m) {
  const std::vector<double> predictions = DepthPredictionsAlongGridLines(p.i, p.j, z_m);
  for (double z : predictions)
    if (std::abs(p.xyz_m.z() - z) > tolerance_m) return false;
  return !predictions.empty();
}

// Bilinear depth at px (metres) from the four pixels around it, NaN unless all four are valid.
double DepthBilinear(const cv::Mat& depth, const Vector2d& px) {
  const int x0 = static_cast<int>(std::floor(px.x())), y0 = static_cast<int>(std::floor(px.y()));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= depth.cols || y0 + 1 >= depth.rows) return kNaN;
  const double fx = px.x() - x0, fy = px.y() - y0;
  double z[4];
  for (int k = 0; k < 4; ++k) {
    const float v = depth.at<float>(y0 + k / 2, x0 + k % 2);
    if (!std::isfinite(v) || v <= 0) return kNaN;
    z[k] = v;
  }
  return (1 - fy) * ((1 - fx) * z[0] + fx * z[1]) + fy * ((1 - fx) * z[2] + fx * z[3]);
}
}  // namespace

bool TransferRightCornerToLeft(const cv::Mat& depth, const StereoCalibration& calib,
                               const Vector2d& px_right, const MeasureOptions& options,
                               Vector3d* xyz_m, Vector2d* px_left) {
  DRAPELAB_CHECK_INPUT(depth.empty() || depth.type() == CV_32FC1,
                       "depth map must be CV_32FC1 (metres)");
  if (depth.empty() || !px_right.allFinite()) return false;
  // The right camera's ray in the left frame: X(w) = C + d / w, w = 1 / (depth in the right
  // camera), C = −Rᵀ T its centre, d = Rᵀ (x, y, 1) through the undistorted right corner.
  const Vector2d n = UndistortPixel(calib.right, px_right);
  const Vector3d C = -calib.R.transpose() * calib.T;
  const Vector3d d = calib.R.transpose() * Vector3d(n.x(), n.y(), 1.0);
  auto point = [&](double w) -> Vector3d { return C + d / w; };
  // g(w) = depth map at X's left pixel − X's left depth: > 0 while X is in front of the surface
  // the left camera sees, ≤ 0 behind it.
  auto g = [&](double w, Vector2d* q) {
    const Vector3d X = point(w);
    if (!ProjectPoint(calib.left, X, q)) {
      *q = Vector2d::Constant(kNaN);
      return kNaN;
    }
    return DepthBilinear(depth, *q) - X.z();
  };
  // From 0.1 m in front of the right camera outwards, in steps of about half a left pixel along
  // the epipolar line; the first crossing from in front to behind where the depth map is
  // continuous (a crossing at an occluding edge of the left view is a jump, not the surface).
  constexpr double kNearM = 0.1, kFarM = 100.0, kStepPx = 0.5;
  double w = 1.0 / kNearM;
  Vector2d q_prev;
  double g_prev = g(w, &q_prev);
  while (w > 1.0 / kFarM) {
    // The step in w that moves the left pixel by kStepPx (numerical derivative at w, whose
    // projection q_prev the last g made).
    const double h = 1e-4 * w;
    double dw = 0.01 * w;
    Vector2d qb;
    if (q_prev.allFinite() && ProjectPoint(calib.left, point(w - h), &qb)) {
      const double px_per_w = (qb - q_prev).norm() / h;
      if (px_per_w > 0) dw = std::min(dw * 10, kStepPx / px_per_w);
    }
    const double w_next = std::max(w - dw, 1.0 / kFarM);
    Vector2d q;
    const double g_next = g(w_next, &q);
    if (std::isfinite(g_prev) && std::isfinite(g_next) && g_prev > 0 && g_next <= 0) {
      double a = w, b = w_next;  // g(a) > 0 ≥ g(b)
      bool converged = true;     // a hole in the depth map inside the bracket: no crossing here
      for (int it = 0; it < 40 && converged; ++it) {
        const double m = 0.5 * (a + b);
        Vector2d qm;
        const double gm = g(m, &qm);
        if (!std::isfinite(gm))
          converged = false;
        else
          (gm > 0 ? a : b) = m;
      }
      const double root = 0.5 * (a + b);
      Vector2d q_root;
      if (converged && std::isfinite(g(root, &q_root)) &&
          !(options.occlusion_depth_step_m > 0 &&
            AtDepthJump(depth, q_root, 1, options.occlusion_depth_step_m,
                        options.occlusion_jump_ratio))) {
        *xyz_m = point(root);
        *px_left = q_root;
        return true;
      }
    }
    w = w_next;
    g_prev = g_next;
    q_prev = q;
  }
  return false;
}

namespace {
// Intersections the right image shows and the left does not (MeasureOptions::transfer_right_only),
// added to result->corners (kRightDepth), except the grid's four corners. Candidates are accepted
// in rounds: one whose transfer lands on the cloth at least the occlusion window's radius inside
// the left mask, away from occlusion edges, and between the pitch ratios from every measured
// 4-neighbour in 3D (left corners and those accepted in earlier rounds; at least one) is kept,
// until a round adds none.
// Labels the overrides name are not transferred (the overrides correct the left image's labels);
// neither is anything when they shift the labels.
void AddRightOnlyCorners(const capture::Capture& capture, const GridSpec& grid,
                         const std::vector<Corner>& right_corners, const StereoCalibration& calib,
                         const MeasureOptions& options, MeasureResult* result) {
  std::set<std::pair<int, int>> skip;
  if (options.overrides) {
    if (options.overrides->shift != Eigen::Vector2i::Zero()) return;
    for (const auto& r : options.overrides->reject) skip.insert({r.x(), r.y()});
    for (const auto& [from, to] : options.overrides->relabel) {
      skip.insert({from.x(), from.y()});
      skip.insert({to.x(), to.y()});
    }
  }
  std::map<std::pair<int, int>, Vector3d> measured_xyz;
  for (const auto& c : result->corners) {
    skip.insert({c.i, c.j});
    if (c.source != CornerSource::kNone && c.xyz_m.allFinite()) measured_xyz[{c.i, c.j}] = c.xyz_m;
  }
  // The transfer rests on the depth map alone: it needs the depths all round the point (the
  // occlusion test's window), so it is not made within that radius of the mask's edge, where
  // stereo depth is least reliable and a silhouette's crease cuts the grid lines (bundled
  // corner_fold: (9,0), 3.6 px inside, is 1.3 px off in the right image).
  cv::Mat inside_px;  // distance to the nearest pixel off the cloth, pixels (made when needed)
  auto inside_mask_px = [&](int x, int y) {
    if (capture.mask.empty()) return std::numeric_limits<float>::infinity();
    if (inside_px.empty()) {
      cv::Mat on_cloth = capture.mask != 0;
      cv::copyMakeBorder(on_cloth, on_cloth, 1, 1, 1, 1, cv::BORDER_CONSTANT, 0);
      cv::distanceTransform(on_cloth, inside_px, cv::DIST_L2, cv::DIST_MASK_PRECISE);
      inside_px = inside_px(cv::Rect(1, 1, capture.mask.cols, capture.mask.rows));
    }
    return inside_px.at<float>(y, x);
  };
  struct Candidate {
    const Corner* right;
    Vector3d xyz;
    Vector2d px;
  };
  std::vector<Candidate> candidates;
  for (const auto& rc : right_corners) {
    if (skip.count({rc.i, rc.j})) continue;
    // The four grid corners: both lines end there, and the right image's corner is where two
    // one-armed line fits are extrapolated to meet, with no crossing seen and no second image to
    // check it (bundled two_corner: (0,24) 1.3 px off).
    if ((rc.i == 0 || rc.i == grid.num_u - 1) && (rc.j == 0 || rc.j == grid.num_v - 1)) continue;
    Candidate c{&rc, Vector3d::Zero(), Vector2d::Zero()};
    if (!TransferRightCornerToLeft(capture.depth, calib, rc.px, options, &c.xyz, &c.px)) continue;
    const int x = static_cast<int>(std::lround(c.px.x())),
              y = static_cast<int>(std::lround(c.px.y()));
    if (x < 0 || y < 0 || x >= capture.color.cols || y >= capture.color.rows) continue;
    if (inside_mask_px(x, y) < options.occlusion_window_radius_px) continue;
    if (AtOcclusionEdge(capture.depth, c.px, options)) continue;
    candidates.push_back(c);
  }
  for (bool added = true; added;) {
    added = false;
    std::vector<Candidate> waiting;
    std::vector<std::pair<std::pair<int, int>, Vector3d>> accepted;
    for (const auto& c : candidates) {
      const int i = c.right->i, j = c.right->j;
      int neighbours = 0;
      bool consistent = true;
      for (const auto& [di, dj] :
           {std::pair{1, 0}, std::pair{-1, 0}, std::pair{0, 1}, std::pair{0, -1}}) {
        const auto it = measured_xyz.find({i + di, j + dj});
        if (it == measured_xyz.end()) continue;
        ++neighbours;
        const double ratio =
            (it->second - c.xyz).norm() / (di != 0 ? grid.pitch_u_m : grid.pitch_v_m);
        consistent = consistent && ratio >= options.transfer_min_pitch_ratio &&
                     ratio <= options.transfer_max_pitch_ratio;
      }
      if (neighbours == 0) {
        waiting.push_back(c);
        continue;
      }
      if (!consistent) continue;
      Corner3d p;
      p.i = i;
      p.j = j;
      p.px_left = c.px;
      p.px_right = c.right->px;
      p.xyz_m = c.xyz;
      p.source = CornerSource::kRightDepth;
      result->corners.push_back(p);
      ++result->corners_3d_summary.num_right_only;
      accepted.push_back({{i, j}, c.xyz});
      added = true;
    }
    for (const auto& [ij, xyz] : accepted) measured_xyz[ij] = xyz;
    candidates = std::move(waiting);
  }
  std::sort(
      result->corners.begin(), result->corners.end(),
      [](const Corner3d& a, const Corner3d& b) { return std::tie(a.j, a.i) < std::tie(b.j, b.i); });
}

const char* DirectionName(ImageDirection d) {
  switch (d) {
    case ImageDirection::kRight:
      return "right";
    case ImageDirection::kUp:
      return "up";
    case ImageDirection::kLeft:
      return "left";
    case ImageDirection::kDown:
      return "down";
  }
  return "?";
}
bool IsVertical(ImageDirection d) {
  return d == ImageDirection::kUp || d == ImageDirection::kDown;
}
}  // namespace

ClothAxes ClothAxes::Parse(const std::string& text, const std::string& what) {
  const auto comma = text.find(',');
  DRAPELAB_CHECK_INPUT(
      comma != std::string::npos,
      what << ": expected \"U,V\" (each right, up, left or down), got \"" << text << "\"");
  auto direction = [&](std::string word) {
    for (auto& ch : word) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    for (ImageDirection d : {ImageDirection::kRight, ImageDirection::kUp, ImageDirection::kLeft,
                             ImageDirection::kDown})
      if (word == DirectionName(d)) return d;
    throw InputError(what + ": \"" + word + "\" is not a direction (right, up, left, down) in \"" +
                     text + "\"");
  };
  ClothAxes axes;
  axes.u = direction(text.substr(0, comma));
  axes.v = direction(text.substr(comma + 1));
  DRAPELAB_CHECK_INPUT(
      IsVertical(axes.u) != IsVertical(axes.v),
      what << ": \"" << text << "\": one axis must run horizontally and the other vertically");
  return axes;
}

std::string ClothAxes::ToString() const {
  return std::string(DirectionName(u)) + "," + DirectionName(v);
}

void ClothAxes::Check() const {
  DRAPELAB_CHECK_INPUT(
      IsVertical(u) != IsVertical(v),
      "cloth axes " << ToString() << ": one axis must run horizontally and the other vertically");
}

GridSpec ClothAxes::SeenGrid(const GridSpec& cloth) const {
  GridSpec seen = cloth;
  if (UIsVertical()) {
    std::swap(seen.num_u, seen.num_v);
    std::swap(seen.pitch_u_m, seen.pitch_v_m);
  }
  if (!IsImageFrame()) seen.origin_uv_m = Vector2d::Zero();
  return seen;
}

Eigen::Vector2i ClothAxes::ClothLabel(const GridSpec& cloth, int i_seen, int j_seen) const {
  // i_seen runs image-right, j_seen image-up.
  auto along = [&](ImageDirection d, int n) {
    switch (d) {
      case ImageDirection::kRight:
        return i_seen;
      case ImageDirection::kLeft:
        return n - 1 - i_seen;
      case ImageDirection::kUp:
        return j_seen;
      case ImageDirection::kDown:
        return n - 1 - j_seen;
    }
    return -1;
  };
  return {along(u, cloth.num_u), along(v, cloth.num_v)};
}

namespace {
// Relabels labelled items (Corner, CornerNotPlaced: members i, j) with the cloth's own (i,j)
// and re-sorts them by (j, i).
template <class Labelled>
void RelabelToCloth(const ClothAxes& axes, const GridSpec& cloth, std::vector<Labelled>* items) {
  axes.Check();
  if (axes.IsImageFrame()) return;
  for (Labelled& x : *items) {
    const Eigen::Vector2i ij = axes.ClothLabel(cloth, x.i, x.j);
    x.i = ij.x();
    x.j = ij.y();
  }
  std::sort(items->begin(), items->end(), [](const Labelled& a, const Labelled& b) {
    return a.j != b.j ? a.j < b.j : a.i < b.i;
  });
}
}  // namespace

void ClothAxes::ToCloth(const GridSpec& cloth, std::vector<Corner>* corners) const {
  RelabelToCloth(*this, cloth, corners);
}

void ClothAxes::ToCloth(const GridSpec& cloth, std::vector<CornerNotPlaced>* not_placed) const {
  RelabelToCloth(*this, cloth, not_placed);
}

void MeasureOptions::Check() const {
  DRAPELAB_CHECK_INPUT(std::isfinite(max_link_to_median_ratio) &&
                           (max_link_to_median_ratio <= 0 || max_link_to_median_ratio >= 1),
                       "max_link_to_median_ratio must be finite and ≥ 1 (≤ 0: off)");
  detection.Check();
  cloth_axes.Check();
  corners_3d.Check();
  DRAPELAB_CHECK_INPUT(max_occluded_fraction > 0 && max_occluded_fraction < 1,
                       "max_occluded_fraction must be in (0, 1)");
  DRAPELAB_CHECK_INPUT(occlusion_jump_ratio > 1, "occlusion_jump_ratio must be > 1");
  DRAPELAB_CHECK_INPUT(occlusion_window_radius_px >= 1, "occlusion_window_radius_px must be ≥ 1");
  DRAPELAB_CHECK_INPUT(flap_edge_occlusion_radius_px >= 1,
                       "flap_edge_occlusion_radius_px must be ≥ 1");
  DRAPELAB_CHECK_INPUT(flap_edge_clear_px >= 0 && std::isfinite(flap_edge_clear_px),
                       "flap_edge_clear_px must be finite and ≥ 0");
  DRAPELAB_CHECK_INPUT(one_sided_clear_px >= 0 && std::isfinite(one_sided_clear_px),
                       "one_sided_clear_px must be finite and ≥ 0");
  DRAPELAB_CHECK_INPUT(
      std::isfinite(silhouette_off_cloth_fraction) && silhouette_off_cloth_fraction <= 1,
      "silhouette_off_cloth_fraction must be finite and ≤ 1 (≤ 0: off)");
  DRAPELAB_CHECK_INPUT(
      transfer_min_pitch_ratio >= 0 && transfer_max_pitch_ratio > transfer_min_pitch_ratio,
      "transfer pitch ratios must satisfy 0 ≤ min < max");
}

std::vector<std::pair<int, int>> CornersTooFarFromTheirNeighbours(
    const std::vector<Corner3d>& corners, double pitch_u_m, double pitch_v_m,
    double max_link_to_median_ratio) {
  std::vector<std::pair<int, int>> dropped;
  if (!(max_link_to_median_ratio > 0)) return dropped;
  std::map<std::pair<int, int>, Vector3d> at;
  for (const Corner3d& c : corners)
    if (c.source != CornerSource::kNone && c.xyz_m.allFinite()) at[{c.i, c.j}] = c.xyz_m;
  // Every link once: (corner, its neighbour at +i or +j) and the ratio of its length to the pitch.
  struct Link {
    std::pair<int, int> a, b;
    double ratio;
  };
  std::vector<Link> links;
  for (const auto& [ij, x] : at)
    for (const auto& [di, dj] : {std::pair{1, 0}, std::pair{0, 1}}) {
      const auto it = at.find({ij.first + di, ij.second + dj});
      if (it == at.end()) continue;
      links.push_back({ij, it->first, (it->second - x).norm() / (di ? pitch_u_m : pitch_v_m)});
    }
  if (links.size() < 4) return dropped;
  std::vector<double> ratios;
  for (const Link& l : links) ratios.push_back(l.ratio);
  std::nth_element(ratios.begin(), ratios.begin() + ratios.size() / 2, ratios.end());
  const double median = ratios[ratios.size() / 2];
  if (!(median > 0)) return dropped;
  const double limit = max_link_to_median_ratio * median;
  std::set<std::pair<int, int>> gone;
  while (true) {
    // Per corner: its links, those too long, and the sum of |log(ratio / median)|.
    struct Tally {
      int links = 0, too_long = 0;
      double log_sum = 0;
    };
    std::map<std::pair<int, int>, Tally> tally;
    bool any = false;
    for (const Link& l : links) {
      if (gone.count(l.a) || gone.count(l.b)) continue;
      const bool bad = l.ratio > limit;
      any = any || bad;
      for (const auto& ij : {l.a, l.b}) {
        Tally& t = tally[ij];
        ++t.links;
        t.too_long += bad;
        t.log_sum += std::abs(std::log(std::max(l.ratio, 1e-9) / median));
      }
    }
    if (!any) break;
    std::pair<int, int> worst{};
    double worst_share = -1, worst_log = -1;
    for (const auto& [ij, t] : tally) {
      if (t.too_long == 0) continue;
      const double share = static_cast<double>(t.too_long) / t.links,
                   mean_log = t.log_sum / t.links;
      if (share > worst_share || (share == worst_share && mean_log > worst_log)) {
        worst = ij;
        worst_share = share;
        worst_log = mean_log;
      }
    }
    gone.insert(worst);
    dropped.push_back(worst);
  }
  // Then the corners all of whose links went with those dropped: every neighbour they had was a
  // line off, and they may have been placed from it (extrapolated along the grid).
  if (!dropped.empty()) {
    std::map<std::pair<int, int>, int> links_before, links_after;
    for (const Link& l : links)
      for (const auto& ij : {l.a, l.b}) {
        ++links_before[ij];
        if (!gone.count(l.a) && !gone.count(l.b)) ++links_after[ij];
      }
    for (const auto& [ij, n] : links_before)
      if (!gone.count(ij) && n > 0 && !links_after.count(ij)) dropped.push_back(ij);
  }
  return dropped;
}

double NeighbourToPitchRatio(const ClothMesh& mesh, int* num_pairs) {
  std::map<std::pair<int, int>, int> at;
  for (int k = 0; k < mesh.num_vertices(); ++k)
    if (mesh.valid(k) && mesh.ij(k, 0) >= 0) at[{mesh.ij(k, 0), mesh.ij(k, 1)}] = k;
  std::vector<double> ratios;
  for (const auto& [ij, k] : at)
    for (const auto& [di, dj] : {std::pair{1, 0}, std::pair{0, 1}}) {
      const auto it = at.find({ij.first + di, ij.second + dj});
      if (it == at.end()) continue;
      const double rest = (mesh.uv.row(it->second) - mesh.uv.row(k)).norm();
      const double now = (mesh.xyz.row(it->second) - mesh.xyz.row(k)).norm();
      if (rest > 0 && std::isfinite(now)) ratios.push_back(now / rest);
    }
  if (num_pairs) *num_pairs = static_cast<int>(ratios.size());
  if (ratios.empty()) return kNaN;
  std::nth_element(ratios.begin(), ratios.begin() + ratios.size() / 2, ratios.end());
  return ratios[ratios.size() / 2];
}

std::string MeasureResult::BriefReport() const {
  std::ostringstream s;
  s << "left: " << left.BriefReport();
  if (const std::string n = left.NotPlacedReport(); !n.empty()) s << "\nleft " << n;
  if (right) s << "\nright: " << right->BriefReport();
  if (!right_failure.empty()) s << "\nright: " << right_failure;
  s << "\n3D: " << corners_3d_summary.BriefReport();
  if (num_neighbour_pairs > 0)
    s << "\nscale: neighbours " << neighbour_to_pitch_ratio << " × the pitch apart (median of "
      << num_neighbour_pairs << " pairs)";
  return s.str();
}

ClothMesh BuildClothMesh(const GridSpec& grid, const std::vector<Corner3d>& corners) {
  ClothMesh mesh =
      ClothMesh::FromGrid(grid.num_u, grid.num_v, grid.pitch_u_m, grid.pitch_v_m, grid.origin_uv_m);
  mesh.xyz.setConstant(kNaN);
  mesh.valid.setZero();
  for (const auto& c : corners) {
    if (c.source == CornerSource::kNone || !c.xyz_m.allFinite()) continue;
    if (c.i < 0 || c.j < 0 || c.i >= grid.num_u || c.j >= grid.num_v) continue;
    const int k = c.i + grid.num_u * c.j;
    mesh.xyz.row(k) = c.xyz_m.transpose();
    mesh.valid(k) = 1;
  }
  return mesh;
}

cv::Mat DenseUv(const GridSpec& grid, const std::vector<Corner>& corners, cv::Size size,
                const cv::Mat& mask) {
  cv::Mat uv(size, CV_32FC2, cv::Scalar::all(kNaN));
  std::map<std::pair<int, int>, Vector2d> at;
  for (const auto& c : corners) at[{c.i, c.j}] = c.px;
  for (int b = 0; b + 1 < grid.num_v; ++b) {
    for (int a = 0; a + 1 < grid.num_u; ++a) {
      auto f00 = at.find({a, b}), f10 = at.find({a + 1, b}), f01 = at.find({a, b + 1}),
           f11 = at.find({a + 1, b + 1});
      if (f00 == at.end() || f10 == at.end() || f01 == at.end() || f11 == at.end()) continue;
      const Vector2d p00 = f00->second, p10 = f10->second, p01 = f01->second, p11 = f11->second;
      const double x0 = std::min({p00.x(), p10.x(), p01.x(), p11.x()}),
                   x1 = std::max({p00.x(), p10.x(), p01.x(), p11.x()});
      const double y0 = std::min({p00.y(), p10.y(), p01.y(), p11.y()}),
                   y1 = std::max({p00.y(), p10.y(), p01.y(), p11.y()});
      for (int y = std::max(0, int(std::ceil(y0)));
           y <= std::min(size.height - 1, int(std::floor(y1))); ++y) {
        // Newton starts from the cell's centre, or from the pixel to the left where that one was
        // inside the cell, a pixel away (BM_DenseUv: 21–22 → 15–17 ms, the same pixels).
        double s_prev = 0.5, t_prev = 0.5;
        for (int x = std::max(0, int(std::ceil(x0)));
             x <= std::min(size.width - 1, int(std::floor(x1))); ++x) {
          if (!mask.empty() && !mask.at<uint8_t>(y, x)) {
            s_prev = t_prev = 0.5;
            continue;
          }
          // Invert P(s,t) = (1−s)(1−t)p00 + s(1−t)p10 + (1−s)t p01 + st p11 by Newton.
          const Vector2d p(x, y);
          double s = s_prev, t = t_prev;
          s_prev = t_prev = 0.5;
          bool ok = false;
          for (int it = 0; it < 8; ++it) {
            const Vector2d P =
                (1 - s) * (1 - t) * p00 + s * (1 - t) * p10 + (1 - s) * t * p01 + s * t * p11;
            const Vector2d Ps = (1 - t) * (p10 - p00) + t * (p11 - p01);
            const Vector2d Pt = (1 - s) * (p01 - p00) + s * (p11 - p10);
            Matrix2d J;
            J.col(0) = Ps;
            J.col(1) = Pt;
            const double det = J.determinant();
            if (std::abs(det) < 1e-12) break;
            const Vector2d d = J.inverse() * (p - P);
            s += d.x();
            t += d.y();
            if (d.norm() < 1e-6) {
              ok = true;
              break;
            }
          }
          if (!ok || s < -1e-9 || t < -1e-9 || s > 1 + 1e-9 || t > 1 + 1e-9) continue;
          s_prev = s;
          t_prev = t;
          const Vector2d r =
              grid.origin_uv_m + Vector2d((a + s) * grid.pitch_u_m, (b + t) * grid.pitch_v_m);
          uv.at<cv::Vec2f>(y, x) = cv::Vec2f(float(r.x()), float(r.y()));
        }
      }
    }
  }
  return uv;
}

namespace {

// Median of the valid depths (finite, > 0) within a pixel of px (3×3), metres; NaN without one.
double DepthNear(const cv::Mat& depth, const Vector2d& px) {
  std::vector<double> z;
  for (const Vector3d& s : DepthSamples(depth, px, 1)) z.push_back(s.z());
  if (z.empty()) return kNaN;
  std::nth_element(z.begin(), z.begin() + z.size() / 2, z.end());
  return z[z.size() / 2];
}

// True where at least `min_fraction` of the disc around corner c, of radius its mean distance to
// its 4-neighbours in `at`, has no depth (off the cloth, or outside the image).
bool AtOwnSilhouette(const Corner& c, const std::map<std::pair<int, int>, const Corner*>& at,
                     const cv::Mat& depth, double min_fraction) {
  double spacing = 0;
  int n = 0;
  for (const auto& [di, dj] :
       {std::pair{1, 0}, std::pair{-1, 0}, std::pair{0, 1}, std::pair{0, -1}}) {
    const auto it = at.find({c.i + di, c.j + dj});
    if (it == at.end()) continue;
    spacing += (it->second->px - c.px).norm();
    ++n;
  }
  if (n == 0 || !c.px.allFinite()) return false;
  const double r = spacing / n;
  if (!(r >= 1) || r > 0.25 * std::max(depth.cols, depth.rows)) return false;
  int num = 0, off = 0;
  for (int y = static_cast<int>(std::floor(c.px.y() - r)); y <= c.px.y() + r; ++y)
    for (int x = static_cast<int>(std::floor(c.px.x() - r)); x <= c.px.x() + r; ++x) {
      if ((Vector2d(x, y) - c.px).squaredNorm() > r * r) continue;
      ++num;
      off += x < 0 || y < 0 || x >= depth.cols || y >= depth.rows || !(depth.at<float>(y, x) > 0);
    }
  return num > 0 && off >= min_fraction * num;
}

// True where, from each 4-neighbour of c in `at` (at least one), the depth along the straight
// line to c's crossing, sampled every pixel (DepthNear), is known and steps by at most step_m
// between samples.
bool ContinuousFromEveryNeighbour(const Corner& c,
                                  const std::map<std::pair<int, int>, const Corner*>& at,
                                  const cv::Mat& depth, double step_m) {
  int sides = 0;
  for (const auto& [di, dj] :
       {std::pair{1, 0}, std::pair{-1, 0}, std::pair{0, 1}, std::pair{0, -1}}) {
    const auto it = at.find({c.i + di, c.j + dj});
    if (it == at.end()) continue;
    const Vector2d from = it->second->px;
    const double length = (c.px - from).norm();
    if (!(length >= 1)) return false;
    const int n = static_cast<int>(std::ceil(length));
    double z_prev = DepthNear(depth, from);
    for (int k = 1; k <= n; ++k) {
      const double z = DepthNear(depth, from + (c.px - from) * (static_cast<double>(k) / n));
      if (!std::isfinite(z_prev) || !std::isfinite(z) || std::abs(z - z_prev) > step_m)
        return false;
      z_prev = z;
    }
    ++sides;
  }
  return sides > 0;
}
}  // namespace

// Corners beside a flap's free edge (Corner::beside_flap_edge) lie on their own part's surface, and
// so does the cloth just beyond them towards the edge (their arms there); one-sided template
// corners (Corner::one_sided) the same, with one_sided_clear_px for the distance beyond. On each
// side where the two corners next to it are found and not beside the edge themselves (z₁ one step
// in, z₂ two), the depth extrapolated along the grid, 2 z₁ − z₂ at the crossing and on along the
// same slope outwards, must hold within step_m at the crossing and flap_edge_clear_px beyond it
// (pixels, in the direction away from z₁). Found otherwise: where the flap's border line runs over
// a hidden line of the sheet (a fold along the grid's diagonal lays the flap's lines onto the
// sheet's, and a half-pitch margin puts its border line on one), the sheet's intersection hidden
// under the flap, on the flap two roll radii in front; and the sheet's intersection the flap's edge
// just covers, placed 1–1.3 px off (measured on the exact folds, tests/measure/fold_over). Neither
// kind is a reference for the other corners' extrapolation.

std::vector<Corner> KeepMarkedCornersOnTheirSurface(const std::vector<Corner>& corners,
                                                    const cv::Mat& depth,
                                                    const MeasureOptions& options) {
  const double step_m = options.occlusion_depth_step_m;
  std::map<std::pair<int, int>, const Corner*> at;
  for (const auto& c : corners) at[{c.i, c.j}] = &c;
  auto plain = [&](int i, int j) -> const Corner* {
    const auto it = at.find({i, j});
    return it == at.end() || it->second->beside_flap_edge || it->second->one_sided ? nullptr
                                                                                   : it->second;
  };
  std::vector<Corner> kept;
  for (const auto& c : corners) {
    if (!c.beside_flap_edge && !c.one_sided) {
      kept.push_back(c);
      continue;
    }
    const double clear = c.one_sided ? options.one_sided_clear_px : options.flap_edge_clear_px;
    if (depth.empty()) continue;
    int sides = 0;
    bool on_surface = true;
    for (const auto& [di, dj] :
         {std::pair{1, 0}, std::pair{-1, 0}, std::pair{0, 1}, std::pair{0, -1}}) {
      const Corner* c1 = plain(c.i + di, c.j + dj);
      const Corner* c2 = plain(c.i + 2 * di, c.j + 2 * dj);
      if (!c1 || !c2) continue;
      const double z1 = DepthNear(depth, c1->px), z2 = DepthNear(depth, c2->px);
      const double step_px = (c.px - c1->px).norm();
      if (!std::isfinite(z1) || !std::isfinite(z2) || !(step_px > 1)) continue;
      ++sides;
      const Vector2d out = (c.px - c1->px) / step_px;
      const double z_pred = 2 * z1 - z2, slope = (z_pred - z1) / step_px;  // metres per pixel
      for (double t = 0; t <= clear + 1e-9 && on_surface; t += 1.0) {
        const double z = DepthNear(depth, c.px + t * out);
        on_surface = std::isfinite(z) && std::abs(z - (z_pred + slope * t)) <= step_m;
      }
    }
    if (sides > 0 && on_surface) {
      kept.push_back(c);
      continue;
    }
    if (options.silhouette_off_cloth_fraction > 0 &&
        AtOwnSilhouette(c, at, depth, options.silhouette_off_cloth_fraction) &&
        ContinuousFromEveryNeighbour(c, at, depth, step_m))
      kept.push_back(c);
  }
  return kept;
}

namespace {
// Removes the corners of `labels` from result->corners and result->left.corners after the 3D
// stage, and gives each label its reason in result->left.not_placed (replacing the one a
// right-only corner's label had there), kept sorted by (j, i).
void DropCornersAfter3d(const std::vector<std::pair<int, int>>& labels, CornerDrop why,
                        MeasureResult* result) {
  if (labels.empty()) return;
  const std::set<std::pair<int, int>> drop(labels.begin(), labels.end());
  auto dropped = [&](int i, int j) { return drop.count({i, j}) > 0; };
  auto& np = result->left.not_placed;
  np.erase(std::remove_if(np.begin(), np.end(),
                          [&](const CornerNotPlaced& n) { return dropped(n.i, n.j); }),
           np.end());
  for (const Corner3d& c : result->corners)
    if (dropped(c.i, c.j)) np.push_back({c.i, c.j, why, c.px_left});
  std::sort(np.begin(), np.end(), [](const CornerNotPlaced& a, const CornerNotPlaced& b) {
    return std::tie(a.j, a.i) < std::tie(b.j, b.i);
  });
  auto& c3 = result->corners;
  c3.erase(
      std::remove_if(c3.begin(), c3.end(), [&](const Corner3d& c) { return dropped(c.i, c.j); }),
      c3.end());
  auto& left = result->left.corners;
  left.erase(
      std::remove_if(left.begin(), left.end(), [&](const Corner& c) { return dropped(c.i, c.j); }),
      left.end());
}
}  // namespace

MeasureResult MeasureCapture(const capture::Capture& capture, const GridSpec& grid,
                             const cv::Mat& right_bgr, const StereoCalibration* calib,
                             const MeasureOptions& options) {
  options.Check();
  grid.Validate("grid");
  if (options.overrides) options.overrides->Validate(grid);
  DRAPELAB_CHECK_INPUT(!capture.color.empty(), "capture: no colour image (/capture/color)");
  DRAPELAB_CHECK_INPUT(capture.color.type() == CV_8UC3, "capture: colour image must be 8-bit RGB");
  cv::Mat mask = capture.mask;
  if (!mask.empty()) {
    DRAPELAB_CHECK_INPUT(mask.size() == capture.color.size(),
                         "capture: mask and colour image differ in size");
  }
  if (!capture.depth.empty()) {
    DRAPELAB_CHECK_INPUT(
        capture.depth.size() == capture.color.size() && capture.depth.type() == CV_32FC1,
        "capture: depth must be float32 and the size of the colour image");
  }
  if (calib) calib->Validate("calibration");
  MeasureResult result;
  // 3D per square for the labelling (folds): the robust depth lookup of the 3D stage.
  PointLookup xyz_at;
  if ((calib && !capture.depth.empty()) || !capture.points.empty()) {
    xyz_at = [&](const Vector2d& px, Vector3d* xyz) {
      return LookupDepth(capture, calib, px, options.corners_3d, xyz);
    };
  }
  // Detection labels what the image shows; the cloth's own labels follow from its axes.
  const GridSpec seen_grid = options.cloth_axes.SeenGrid(grid);
  // The right image's detection needs only the left's squares (their pitch and channel): it runs
  // on its own thread while the left's lattice and corners are found (one image each on two
  // cores; each detection is the same as alone).
  options.detection.Check();
  // An anchor of the override file (the cloth's label of the intersection nearest a pixel) for
  // the left lattice, in the labels the image shows; for the right one, its pixel carried there
  // through the depth map (none where the pixel has no depth).
  GridDetectionOptions left_options = options.detection;
  std::optional<LatticeOptions::Anchor> right_anchor;
  if (options.overrides && options.overrides->anchor) {
    const LabelOverrides::Anchor& a = *options.overrides->anchor;
    LatticeOptions::Anchor seen;
    seen.px = a.px;
    bool found = false;
    for (int i = 0; i < seen_grid.num_u && !found; ++i)
      for (int j = 0; j < seen_grid.num_v && !found; ++j)
        if (options.cloth_axes.ClothLabel(grid, i, j) == a.ij) {
          seen.ij = Eigen::Vector2i(i, j);
          found = true;
        }
    DRAPELAB_CHECK(found, "the anchor's label has no seen label");
    left_options.lattice.anchor = seen;
    Vector3d xyz;
    Vector2d px_right;
    if (calib && xyz_at && xyz_at(a.px, &xyz) &&
        ProjectPoint(calib->right, calib->R * xyz + calib->T, &px_right)) {
      right_anchor = seen;
      right_anchor->px = px_right;
    }
  }
  SquareSet left_squares = DetectSquares(capture.color, mask, seen_grid, left_options.squares);
  struct RightDetection {
    std::optional<GridDetection> detection;
    std::string failure;
  };
  std::future<RightDetection> right_job;
  if (!right_bgr.empty()) {
    DRAPELAB_CHECK_INPUT(calib != nullptr,
                         "a right image needs the calibration (--calib) for triangulation");
    DRAPELAB_CHECK_INPUT(right_bgr.type() == CV_8UC3, "right image must be an 8-bit colour image");
    GridDetectionOptions right_options = options.detection;
    right_options.squares.pitch_px = left_squares.pitch_px;
    right_options.squares.channel = left_squares.channel_used;
    // The template fit places the left image's intersections only: in the right image it also
    // fits intersections that camera cannot see, beside a flap's edge, to the lines nearby
    // (bundled corner_fold (9,0), (9,1): 2.6 and 1.3 px off), and a right corner is used without
    // the left image's occlusion and surface checks. Its refinement of the border corners
    // (refine_border) runs in both.
    right_options.corners.template_fit.enabled = false;
    right_options.lattice.anchor = right_anchor;
    right_job =
        std::async(std::launch::async, [&capture, calib, &right_bgr, &seen_grid, right_options]() {
          RightDetection r;
          const cv::Mat right_mask = RightMaskFromLeft(capture, *calib, right_bgr.size());
          try {
            r.detection = DetectGrid(right_bgr, right_mask, seen_grid, right_options);
          } catch (const FailureError& e) {
            r.failure = std::string("no grid: ") + e.what();
          }
          return r;
        });
  }
  result.left =
      DetectGridFromSquares(std::move(left_squares), mask, seen_grid, left_options, xyz_at);
  // Why each intersection without a left corner has none, by cloth label: the detection's
  // reasons, then those of this stage's drops below (a later entry replaces an earlier one; only
  // the labels left without a corner are reported). The overrides' shift applies to every label.
  const Eigen::Vector2i shift =
      options.overrides ? options.overrides->shift : Eigen::Vector2i::Zero();
  NotPlacedReasons why;
  auto record = [&](int i, int j, CornerDrop reason, const Vector2d& px) {
    why[{i, j}] = {reason, px};
  };
  options.cloth_axes.ToCloth(grid, &result.left.not_placed);
  for (const CornerNotPlaced& n : result.left.not_placed)
    record(n.i + shift.x(), n.j + shift.y(), n.why, n.px);
  options.cloth_axes.ToCloth(grid, &result.left.corners);
  if (options.overrides) {
    // A corner the overrides reject or relabel leaves its (shifted) label without one.
    for (const auto& c : result.left.corners)
      record(c.i + shift.x(), c.j + shift.y(), CornerDrop::kOverridden, c.px);
    ApplyLabelOverrides(*options.overrides, grid, &result.left.corners);
  }
  // Corners at an occlusion edge of the depth map: the intersection may be hidden by the cloth
  // in front (measured on the bundled corner_fold scene: the two mislabelled corners beside the
  // folded tip have 8 % and 68 % of their depths off the plane, no corner of the other bundled
  // scenes > 2 %). A fold seen edge-on is off the plane too (rotated: 2 corners) but continuous:
  // a corner is dropped only where the depths also step. The step test alone drops corners beside
  // the stripes stereo matching leaves along grid lines (demo: 2 of 522).
  std::vector<Corner> at_occlusion_edge;  // dropped here; kept below where triangulated
  {
    std::vector<Corner> kept;
    for (const auto& c : result.left.corners) {
      const int r = c.beside_flap_edge ? std::min(options.occlusion_window_radius_px,
                                                  options.flap_edge_occlusion_radius_px)
                                       : options.occlusion_window_radius_px;
      if (c.one_sided || !AtOcclusionEdgeWithin(capture.depth, c.px, r, options)) {
        kept.push_back(c);
      } else {
        record(c.i, c.j, CornerDrop::kAtOcclusionEdge, c.px);
        at_occlusion_edge.push_back(c);
      }
    }
    // Recorded for every corner kept so far; only those the surface check drops stay without one.
    for (const auto& c : kept) record(c.i, c.j, CornerDrop::kOffSheetSurface, c.px);
    result.left.corners = KeepMarkedCornersOnTheirSurface(kept, capture.depth, options);
  }

  const std::vector<Corner>* right_corners = nullptr;
  if (right_job.valid()) {
    RightDetection r = right_job.get();
    if (r.detection) {
      result.right = std::move(r.detection);
      options.cloth_axes.ToCloth(grid, &result.right->corners);
      options.cloth_axes.ToCloth(grid, &result.right->not_placed);
      right_corners = &result.right->corners;
    } else {
      result.right_failure = r.failure;
    }
  }
  // Corners the stereo checks can still confirm: those at an occlusion edge, and the rim junctions
  // the detection dropped for their lines' rough samples only, where their lines crossed.
  std::vector<Corner> to_confirm;
  std::set<std::pair<int, int>> rough_rims;  // the latter's labels
  if (options.occlusion_edge_kept_if_triangulated)
    to_confirm.insert(to_confirm.end(), at_occlusion_edge.begin(), at_occlusion_edge.end());
  if (right_corners && options.rough_rim_kept_if_triangulated) {
    std::vector<Corner> rough;
    for (const CornerNotPlaced& n : result.left.not_placed)
      if (n.why == CornerDrop::kTracedFitRough && n.px.allFinite()) {
        Corner c;
        c.i = n.i;
        c.j = n.j;
        c.px = c.seed_px = n.px;
        c.line_fit = true;
        c.rim_traced = true;
        rough.push_back(c);
      }
    if (options.overrides) ApplyLabelOverrides(*options.overrides, grid, &rough);
    for (const Corner& c : rough) rough_rims.insert({c.i, c.j});
    to_confirm.insert(to_confirm.end(), rough.begin(), rough.end());
  }
  if (right_corners && !to_confirm.empty()) {
    // The candidates that pass the stereo checks together with the corners kept.
    std::vector<Corner> all = result.left.corners;
    all.insert(all.end(), to_confirm.begin(), to_confirm.end());
    std::set<std::pair<int, int>> candidates;
    for (const Corner& c : to_confirm) candidates.insert({c.i, c.j});
    const std::vector<Corner3d> trial =
        ComputeCorners3d(all, right_corners, capture, calib, options.corners_3d);
    // The depths of the triangulated corners that passed the occlusion test.
    std::map<std::pair<int, int>, double> z_m;
    for (const Corner3d& c : trial)
      if (c.source == CornerSource::kStereo && !candidates.count({c.i, c.j}))
        z_m[{c.i, c.j}] = c.xyz_m.z();
    // A rough rim junction's left position is the uncertain one: off along the epipolar line it
    // triangulates with the right corner fine, at the wrong depth. The depth map at its left pixel
    // must agree too, within the occlusion step.
    std::set<std::pair<int, int>> confirmed;
    for (const Corner3d& c : trial) {
      if (c.source != CornerSource::kStereo || !candidates.count({c.i, c.j}) ||
          !ConfirmedByEveryPrediction(c, z_m, options.corners_3d.max_depth_roughness_m))
        continue;
      if (rough_rims.count({c.i, c.j}) &&
          !(std::abs(DepthNear(capture.depth, c.px_left) - c.xyz_m.z()) <=
            options.occlusion_depth_step_m))
        continue;
      confirmed.insert({c.i, c.j});
    }
    const size_t before = result.left.corners.size();
    for (const Corner& c : to_confirm)
      if (confirmed.count({c.i, c.j})) result.left.corners.push_back(c);
    if (result.left.corners.size() > before) {
      std::sort(
          result.left.corners.begin(), result.left.corners.end(),
          [](const Corner& a, const Corner& b) { return std::tie(a.j, a.i) < std::tie(b.j, b.i); });
    }
  }
  // Every intersection of the cloth's grid without a left corner, and why (without an entry: a
  // label the overrides' shift brought in from outside the detected grid).
  result.left.not_placed = IntersectionsWithoutCorner(
      grid, result.left.corners, why,
      options.overrides ? CornerDrop::kOverridden : CornerDrop::kNoSquare);
  result.corners = ComputeCorners3d(result.left.corners, right_corners, capture, calib,
                                    options.corners_3d, &result.corners_3d_summary);
  if (right_corners && options.transfer_right_only && !capture.depth.empty())
    AddRightOnlyCorners(capture, grid, *right_corners, *calib, options, &result);
  // Corners further from a neighbour than the line between them can stretch: one line off.
  DropCornersAfter3d(
      CornersTooFarFromTheirNeighbours(result.corners, grid.pitch_u_m, grid.pitch_v_m,
                                       options.max_link_to_median_ratio),
      CornerDrop::kNeighbourTooFar, &result);
  result.mesh = BuildClothMesh(grid, result.corners);
  for (const std::string& w : result.left.lattice.warnings) result.warnings.push_back(w);
  result.neighbour_to_pitch_ratio = NeighbourToPitchRatio(result.mesh, &result.num_neighbour_pairs);
  if (result.num_neighbour_pairs >= 10 &&
      !(result.neighbour_to_pitch_ratio >= 0.8 && result.neighbour_to_pitch_ratio <= 1.25)) {
    std::ostringstream w;
    w << "the measured corners lie " << result.neighbour_to_pitch_ratio
      << " times the grid pitch apart (median of " << result.num_neighbour_pairs
      << " neighbour pairs; pitch " << grid.pitch_u_m * 1e3 << " × " << grid.pitch_v_m * 1e3
      << " mm): check the pitch (--pitch-mm, --pitch-v-mm) and the calibration";
    result.warnings.push_back(w.str());
  }
  std::vector<Corner> placed;  // every corner with a left pixel, for the dense (u,v)
  for (const auto& c : result.corners) {
    Corner p;
    p.i = c.i;
    p.j = c.j;
    p.px = c.px_left;
    placed.push_back(p);
  }
  result.uv = DenseUv(grid, placed, capture.color.size(), mask);
  return result;
}

void WriteCornersCsv(const std::filesystem::path& path, const GridSpec& grid,
                     const std::vector<Corner3d>& corners) {
  AtomicOutput out(path);
  {
    std::ofstream f(out.temp_path());
    DRAPELAB_CHECK_INPUT(f.good(), path.string() << ": cannot write");
    f << "i,j,u_m,v_m,px,py,x_m,y_m,z_m\n";
    char line[512];
    for (const auto& c : corners) {
      const Vector2d uv = grid.RestUv(c.i, c.j);
      const bool has = c.source != CornerSource::kNone && c.xyz_m.allFinite();
      if (has) {
        std::snprintf(line, sizeof line, "%d,%d,%.6f,%.6f,%.4f,%.4f,%.7f,%.7f,%.7f\n", c.i, c.j,
                      uv.x(), uv.y(), c.px_left.x(), c.px_left.y(), c.xyz_m.x(), c.xyz_m.y(),
                      c.xyz_m.z());
      } else {
        std::snprintf(line, sizeof line, "%d,%d,%.6f,%.6f,%.4f,%.4f,nan,nan,nan\n", c.i, c.j,
                      uv.x(), uv.y(), c.px_left.x(), c.px_left.y());
      }
      f << line;
    }
    DRAPELAB_CHECK_INPUT(f.good(), path.string() << ": write failed");
  }
  out.Commit();
}

cv::Mat DrawOverlay(const cv::Mat& color_bgr, const MeasureResult& result) {
  cv::Mat out = DrawDetection(color_bgr, result.left);
  // Intersections found and then rejected (GridDetection::not_placed with a position, and no
  // corner placed from the right image instead): a magenta ring and their label.
  std::set<std::pair<int, int>> measured;
  for (const auto& c : result.corners) measured.insert({c.i, c.j});
  for (const auto& n : result.left.not_placed) {
    if (!n.px.allFinite() || measured.count({n.i, n.j})) continue;
    const cv::Point p(static_cast<int>(std::lround(n.px.x())),
                      static_cast<int>(std::lround(n.px.y())));
    cv::circle(out, p, 6, cv::Scalar(255, 0, 255), 1, cv::LINE_AA);
    cv::putText(out, std::to_string(n.i) + "," + std::to_string(n.j), p + cv::Point(4, 10),
                cv::FONT_HERSHEY_PLAIN, 0.6, cv::Scalar(255, 0, 255), 1, cv::LINE_AA);
  }
  for (const auto& c : result.corners) {
    const cv::Point p(static_cast<int>(std::lround(c.px_left.x())),
                      static_cast<int>(std::lround(c.px_left.y())));
    if (c.source == CornerSource::kStereo)
      cv::circle(out, p, 5, cv::Scalar(0, 200, 0), 1, cv::LINE_AA);
    if (c.source == CornerSource::kDepth)
      cv::circle(out, p, 5, cv::Scalar(255, 80, 0), 1, cv::LINE_AA);
    if (c.source == CornerSource::kRightDepth) {  // seen only in the right image: yellow
      cv::circle(out, p, 5, cv::Scalar(0, 220, 255), 1, cv::LINE_AA);
      cv::drawMarker(out, p, cv::Scalar(0, 220, 255), cv::MARKER_CROSS, 6, 1, cv::LINE_AA);
    }
  }
  return out;
}

int WriteHeightfieldMesh(const std::filesystem::path& path, const capture::Capture& capture,
                         const StereoCalibration* calib, int step, double max_jump_m) {
  DRAPELAB_CHECK_INPUT(step >= 1, "heightfield step must be ≥ 1 pixel");
  DRAPELAB_CHECK_INPUT(!capture.color.empty(), "heightfield: the capture has no colour image");
  const cv::Mat xyz = BackProjectDepth(capture, calib, step);
  const int h = xyz.rows, w = xyz.cols;
  std::vector<int> index(size_t(h) * w, -1);
  std::vector<cv::Vec3f> vertices;
  std::vector<cv::Vec3b> colours;
  std::vector<cv::Vec2f> tex;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const cv::Vec3f p = xyz.at<cv::Vec3f>(y, x);
      if (!std::isfinite(p[2])) continue;
      if (!capture.mask.empty() && !capture.mask.at<uint8_t>(y * step, x * step)) continue;
      index[size_t(y) * w + x] = static_cast<int>(vertices.size());
      vertices.push_back(p);
      colours.push_back(capture.color.at<cv::Vec3b>(y * step, x * step));
      tex.emplace_back(float((x * step + 0.5) / capture.color.cols),
                       float(1.0 - (y * step + 0.5) / capture.color.rows));
    }
  std::vector<cv::Vec3i> faces;
  auto close = [&](int a, int b) { return std::abs(vertices[a][2] - vertices[b][2]) < max_jump_m; };
  for (int y = 0; y + 1 < h; ++y)
    for (int x = 0; x + 1 < w; ++x) {
      const int a = index[size_t(y) * w + x], b = index[size_t(y) * w + x + 1];
      const int c = index[size_t(y + 1) * w + x], d = index[size_t(y + 1) * w + x + 1];
      // Image y down, so (a, c, b) is counter-clockwise as seen from the camera.
      if (a >= 0 && b >= 0 && c >= 0 && close(a, b) && close(a, c) && close(b, c))
        faces.emplace_back(a, c, b);
      if (b >= 0 && c >= 0 && d >= 0 && close(b, d) && close(c, d) && close(b, c))
        faces.emplace_back(b, c, d);
    }
  const std::string ext = path.extension().string();
  if (ext == ".ply") {
    AtomicOutput out(path);
    {
      std::ofstream f(out.temp_path(), std::ios::binary);
      DRAPELAB_CHECK_INPUT(f.good(), path.string() << ": cannot write");
      f << "ply\nformat binary_little_endian 1.0\ncomment drapelab heightfield of the depth map, "
           "left camera "
           "frame, metres\nelement vertex "
        << vertices.size()
        << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty "
           "uchar "
           "green\nproperty uchar blue\nelement face "
        << faces.size() << "\nproperty list uchar int vertex_indices\nend_header\n";
      for (size_t k = 0; k < vertices.size(); ++k) {
        f.write(reinterpret_cast<const char*>(&vertices[k][0]), 3 * sizeof(float));
        const uint8_t rgb[3] = {colours[k][2], colours[k][1], colours[k][0]};
        f.write(reinterpret_cast<const char*>(rgb), 3);
      }
      for (const auto& t : faces) {
        const uint8_t three = 3;
        f.write(reinterpret_cast<const char*>(&three), 1);
        f.write(reinterpret_cast<const char*>(&t[0]), 3 * sizeof(int));
      }
      DRAPELAB_CHECK_INPUT(f.good(), path.string() << ": write failed");
    }
    out.Commit();
  } else if (ext == ".obj") {
    std::filesystem::path mtl = path, png = path;
    mtl.replace_extension(".mtl");
    png.replace_extension(".png");
    AtomicOutput out_png(png), out_mtl(mtl), out_obj(path);
    capture::WriteFileBytes(out_png.temp_path(),
                            capture::EncodePng(capture.color, png.string() + " (texture)"));
    {
      std::ofstream f(out_mtl.temp_path());
      f << "newmtl cloth\nKa 1 1 1\nKd 1 1 1\nmap_Kd " << png.filename().string() << "\n";
    }
    {
      std::ofstream f(out_obj.temp_path());
      DRAPELAB_CHECK_INPUT(f.good(), path.string() << ": cannot write");
      f << "# drapelab heightfield of the depth map, left camera frame, metres\nmtllib "
        << mtl.filename().string() << "\nusemtl cloth\n";
      char line[160];
      for (const auto& v : vertices) {
        std::snprintf(line, sizeof line, "v %.6f %.6f %.6f\n", v[0], v[1], v[2]);
        f << line;
      }
      for (const auto& t : tex) {
        std::snprintf(line, sizeof line, "vt %.6f %.6f\n", t[0], t[1]);
        f << line;
      }
      for (const auto& t : faces)
        f << "f " << t[0] + 1 << "/" << t[0] + 1 << " " << t[1] + 1 << "/" << t[1] + 1 << " "
          << t[2] + 1 << "/" << t[2] + 1 << "\n";
      DRAPELAB_CHECK_INPUT(f.good(), path.string() << ": write failed");
    }
    out_png.Commit();
    out_mtl.Commit();
    out_obj.Commit();
  } else {
    throw InputError(path.string() + ": heightfield mesh must end in .ply or .obj");
  }
  return static_cast<int>(vertices.size());
}

}  // namespace drapelab::measure
