#include "datasets/figures.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace drapelab::datasets {

namespace {

// Viridis (van der Walt & Smith, matplotlib) at t = 0, 1/8, ..., 1, and t = 15/16; RGB 0..255.
constexpr double kViridis[9][3] = {{68, 1, 84},    {72, 40, 120},  {62, 73, 137},
                                   {49, 104, 142}, {38, 130, 142}, {31, 158, 137},
                                   {53, 183, 121}, {110, 206, 88}, {253, 231, 37}};
constexpr double kViridisTail[3] = {181, 222, 43};  // #b5de2b, t = 0.9375

// Moreland's cool–warm diverging map control points, RGB 0..255 (t = 0, 0.25, 0.5, 0.75, 1).
constexpr double kCoolWarm[5][3] = {
    {59, 76, 192}, {141, 176, 254}, {221, 221, 221}, {244, 154, 123}, {180, 4, 38}};

cv::Vec3b ToBgr(double r, double g, double b) {
  auto c = [](double x) { return static_cast<uchar>(std::clamp(std::lround(x), 0L, 255L)); };
  return cv::Vec3b(c(b), c(g), c(r));
}

std::string FormatNumber(double v) {
  char buffer[32];
  if (v == 0.0) return "0";
  const double a = std::abs(v);
  if (a >= 1e4 || a < 1e-2) {
    std::snprintf(buffer, sizeof buffer, "%.2e", v);
  } else {
    std::snprintf(buffer, sizeof buffer, a >= 100 ? "%.0f" : (a >= 10 ? "%.1f" : "%.3g"), v);
  }
  return buffer;
}

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
const cv::Scalar kText(20, 20, 20);

/// Adds a title strip above and a vertical colour bar to the right of `body`.
cv::Mat Decorate(const cv::Mat& body, const ColorScale& scale) {
  const int title_h = 44, bar_w = 130, bar_margin = 18;
  cv::Mat out(body.rows + title_h + 20, body.cols + bar_w, CV_8UC3, cv::Scalar(255, 255, 255));
  body.copyTo(out(cv::Rect(0, title_h, body.cols, body.rows)));
  const std::string title = scale.title + (scale.unit.empty() ? "" : " [" + scale.unit + "]");
  cv::putText(out, title, cv::Point(12, 30), kFont, 0.75, kText, 2, cv::LINE_AA);
  // Colour bar.
  const int x0 = body.cols + bar_margin, bar_top = title_h + 10;
  const int bar_h = std::max(60, body.rows - 20), bar_width = 22;
  for (int y = 0; y < bar_h; ++y) {
    const double t = 1.0 - static_cast<double>(y) / (bar_h - 1);
    const cv::Vec3b c = scale.Color(scale.min + t * (scale.max - scale.min));
    cv::line(out, cv::Point(x0, bar_top + y), cv::Point(x0 + bar_width, bar_top + y),
             cv::Scalar(c[0], c[1], c[2]));
  }
  cv::rectangle(out, cv::Rect(x0, bar_top, bar_width + 1, bar_h), kText, 1);
  for (int k = 0; k <= 4; ++k) {
    const double t = k / 4.0;
    const int y = bar_top + static_cast<int>(std::lround((1 - t) * (bar_h - 1)));
    cv::line(out, cv::Point(x0 + bar_width, y), cv::Point(x0 + bar_width + 5, y), kText, 1);
    cv::putText(out, FormatNumber(scale.min + t * (scale.max - scale.min)),
                cv::Point(x0 + bar_width + 8, y + 5), kFont, 0.45, kText, 1, cv::LINE_AA);
  }
  cv::putText(out, scale.unit, cv::Point(x0, bar_top + bar_h + 16), kFont, 0.45, kText, 1,
              cv::LINE_AA);
  return out;
}

}  // namespace

cv::Vec3b Viridis(double t) {
  t = std::clamp(std::isfinite(t) ? t : 0.0, 0.0, 1.0);
  double rgb[3];
  if (t > 0.875) {
    // Two segments through the tail midpoint.
    const double s = (t - 0.875) / 0.125;
    const double* a = s < 0.5 ? kViridis[7] : kViridisTail;
    const double* b = s < 0.5 ? kViridisTail : kViridis[8];
    const double f = s < 0.5 ? 2 * s : 2 * s - 1;
    for (int c = 0; c < 3; ++c) rgb[c] = a[c] + f * (b[c] - a[c]);
  } else {
    const double pos = t * 8;
    const int k = std::min(7, static_cast<int>(pos));
    const double f = pos - k;
    for (int c = 0; c < 3; ++c) rgb[c] = kViridis[k][c] + f * (kViridis[k + 1][c] - kViridis[k][c]);
  }
  return ToBgr(rgb[0], rgb[1], rgb[2]);
}

cv::Vec3b CoolWarm(double t) {
  t = std::clamp(std::isfinite(t) ? t : 0.5, 0.0, 1.0);
  const double pos = t * 4;
  const int k = std::min(3, static_cast<int>(pos));
  const double f = pos - k;
  double rgb[3];
  for (int c = 0; c < 3; ++c)
    rgb[c] = kCoolWarm[k][c] + f * (kCoolWarm[k + 1][c] - kCoolWarm[k][c]);
  return ToBgr(rgb[0], rgb[1], rgb[2]);
}

cv::Vec3b ColorScale::Color(double value) const {
  if (!std::isfinite(value)) return cv::Vec3b(150, 150, 150);
  const double span = max - min;
  const double t = span > 0 ? (value - min) / span : 0.5;
  return kind == ColorMapKind::kDiverging ? CoolWarm(t) : Viridis(t);
}

ColorScale AutoScale(const Eigen::VectorXd& values, ColorMapKind kind, const std::string& title,
                     const std::string& unit) {
  std::vector<double> finite;
  for (const double v : values) {
    if (std::isfinite(v)) finite.push_back(v);
  }
  ColorScale scale;
  scale.kind = kind;
  scale.title = title;
  scale.unit = unit;
  if (finite.empty()) return scale;
  std::sort(finite.begin(), finite.end());
  auto q = [&](double p) { return finite[static_cast<size_t>(p * (finite.size() - 1))]; };
  double lo = q(0.02), hi = q(0.98);
  if (kind == ColorMapKind::kDiverging) {
    const double m = std::max(std::abs(lo), std::abs(hi));
    lo = -m;
    hi = m;
  }
  if (!(hi > lo)) {
    const double c = 0.5 * (hi + lo), half = std::max(0.5, std::abs(c) * 0.5);
    lo = kind == ColorMapKind::kDiverging ? -half : c - half;
    hi = kind == ColorMapKind::kDiverging ? half : c + half;
  }
  scale.min = lo;
  scale.max = hi;
  return scale;
}

cv::Mat RenderUvLayout(const ClothMesh& mesh, const Eigen::VectorXd& values,
                       const ColorScale& scale, int width_px) {
  DRAPELAB_CHECK_INPUT(
      values.size() == mesh.num_triangles(),
      "map has " << values.size() << " values for " << mesh.num_triangles() << " triangles");
  const Eigen::Vector2d lo = mesh.uv.colwise().minCoeff().transpose();
  const Eigen::Vector2d hi = mesh.uv.colwise().maxCoeff().transpose();
  const Eigen::Vector2d size = (hi - lo).cwiseMax(1e-9);
  const int margin_left = 70, margin = 20, margin_bottom = 50;
  const int plot_w = std::max(100, width_px - margin_left - margin);
  const double s = plot_w / size.x();
  const int plot_h = std::max(50, static_cast<int>(std::lround(size.y() * s)));
  cv::Mat body(plot_h + margin + margin_bottom, plot_w + margin_left + margin, CV_8UC3,
               cv::Scalar(255, 255, 255));
  auto to_px = [&](const Eigen::Vector2d& uv) {
    // Sub-pixel precision via the shift argument of fillConvexPoly (8 fractional bits).
    return cv::Point(static_cast<int>(std::lround((margin_left + (uv.x() - lo.x()) * s) * 256)),
                     static_cast<int>(std::lround((margin + (hi.y() - uv.y()) * s) * 256)));
  };
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    cv::Point pts[3];
    for (int k = 0; k < 3; ++k) pts[k] = to_px(mesh.uv.row(mesh.triangles(t, k)).transpose());
    const cv::Vec3b c = scale.Color(values[t]);
    cv::fillConvexPoly(body, pts, 3, cv::Scalar(c[0], c[1], c[2]), cv::LINE_AA, 8);
  }
  // Axes in millimetres.
  const cv::Rect frame(margin_left, margin, plot_w, plot_h);
  cv::rectangle(body, frame, kText, 1);
  for (int k = 0; k <= 4; ++k) {
    const double u = lo.x() + k * size.x() / 4, v = lo.y() + k * size.y() / 4;
    const int x = margin_left + static_cast<int>(std::lround((u - lo.x()) * s));
    const int y = margin + static_cast<int>(std::lround((hi.y() - v) * s));
    cv::putText(body, FormatNumber(u * 1e3), cv::Point(x - 12, margin + plot_h + 18), kFont, 0.42,
                kText, 1, cv::LINE_AA);
    cv::putText(body, FormatNumber(v * 1e3), cv::Point(8, y + 5), kFont, 0.42, kText, 1,
                cv::LINE_AA);
  }
  cv::putText(body, "u [mm] (warp)", cv::Point(margin_left + plot_w / 2 - 50, margin + plot_h + 40),
              kFont, 0.5, kText, 1, cv::LINE_AA);
  cv::putText(body, "v [mm]", cv::Point(4, margin + plot_h + 40), kFont, 0.45, kText, 1,
              cv::LINE_AA);
  return Decorate(body, scale);
}

cv::Mat RenderImageOverlay(const cv::Mat& image, const ClothMesh& mesh,
                           const CameraIntrinsics& camera, const Eigen::VectorXd& values,
                           const ColorScale& scale, double alpha) {
  DRAPELAB_CHECK_INPUT(image.type() == CV_8UC3 && !image.empty(), "overlay needs a colour image");
  DRAPELAB_CHECK_INPUT(
      values.size() == mesh.num_triangles(),
      "map has " << values.size() << " values for " << mesh.num_triangles() << " triangles");
  std::vector<Eigen::Vector2d> px(mesh.num_vertices());
  std::vector<char> ok(mesh.num_vertices(), 0);
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    if (mesh.valid(v)) ok[v] = ProjectPoint(camera, mesh.xyz.row(v).transpose(), &px[v]);
  }
  std::vector<std::pair<double, int>> order;
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    const int a = mesh.triangles(t, 0), b = mesh.triangles(t, 1), c = mesh.triangles(t, 2);
    if (!std::isfinite(values[t]) || !ok[a] || !ok[b] || !ok[c]) continue;
    order.emplace_back(-(mesh.xyz(a, 2) + mesh.xyz(b, 2) + mesh.xyz(c, 2)), t);
  }
  std::sort(order.begin(), order.end());  // far (large z) first
  cv::Mat layer = image.clone();
  cv::Mat coverage(image.size(), CV_8UC1, cv::Scalar(0));
  for (const auto& [neg_depth, t] : order) {
    cv::Point pts[3];
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector2d& p = px[mesh.triangles(t, k)];
      pts[k] = cv::Point(static_cast<int>(std::lround(p.x() * 16)),
                         static_cast<int>(std::lround(p.y() * 16)));
    }
    const cv::Vec3b c = scale.Color(values[t]);
    cv::fillConvexPoly(layer, pts, 3, cv::Scalar(c[0], c[1], c[2]), cv::LINE_8, 4);
    cv::fillConvexPoly(coverage, pts, 3, cv::Scalar(255), cv::LINE_8, 4);
  }
  cv::Mat blended;
  cv::addWeighted(layer, alpha, image, 1 - alpha, 0.0, blended);
  cv::Mat out = image.clone();
  blended.copyTo(out, coverage);
  return Decorate(out, scale);
}

bool EstimateIntrinsicsFromPoints(const cv::Mat& points, CameraIntrinsics* camera, double* rms_px) {
  if (points.empty() || points.type() != CV_32FC3) return false;
  // Two independent 2-parameter linear least-squares fits: px = fx·(X/Z) + cx, py = fy·(Y/Z) + cy.
  Eigen::Matrix2d ax = Eigen::Matrix2d::Zero(), ay = Eigen::Matrix2d::Zero();
  Eigen::Vector2d bx = Eigen::Vector2d::Zero(), by = Eigen::Vector2d::Zero();
  int n = 0;
  for (int r = 0; r < points.rows; r += 2) {
    for (int c = 0; c < points.cols; c += 2) {
      const cv::Vec3f p = points.at<cv::Vec3f>(r, c);
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !(p[2] > 0)) continue;
      const Eigen::Vector2d gx(p[0] / p[2], 1.0), gy(p[1] / p[2], 1.0);
      ax += gx * gx.transpose();
      ay += gy * gy.transpose();
      bx += gx * c;
      by += gy * r;
      ++n;
    }
  }
  if (n < 100) return false;
  const Eigen::Vector2d fx_cx = ax.ldlt().solve(bx), fy_cy = ay.ldlt().solve(by);
  double ss = 0.0;
  for (int r = 0; r < points.rows; r += 2) {
    for (int c = 0; c < points.cols; c += 2) {
      const cv::Vec3f p = points.at<cv::Vec3f>(r, c);
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !(p[2] > 0)) continue;
      const double ex = fx_cx[0] * p[0] / p[2] + fx_cx[1] - c;
      const double ey = fy_cy[0] * p[1] / p[2] + fy_cy[1] - r;
      ss += ex * ex + ey * ey;
    }
  }
  const double rms = std::sqrt(ss / n);
  if (rms_px) *rms_px = rms;
  if (!(rms <= 0.5) || !(fx_cx[0] > 0) || !(fy_cy[0] > 0)) return false;
  camera->K << fx_cx[0], 0, fx_cx[1], 0, fy_cy[0], fy_cy[1], 0, 0, 1;
  camera->distortion = Eigen::VectorXd::Zero(5);
  return true;
}

}  // namespace drapelab::datasets
