#include "datasets/fit_report.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include "capture/export.h"
#include "core/error.h"
#include "datasets/figures.h"

namespace drapelab::datasets {
namespace {

/// Cost (log10) and rms residual against iteration, `width`×`height` px.
cv::Mat RenderConvergence(const fit::FitSummary& s, int width, int height) {
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 80, right = 80, top = 40, bottom = 50;
  const cv::Rect plot(left, top, width - left - right, height - top - bottom);
  cv::rectangle(img, plot, cv::Scalar(0, 0, 0), 1);
  cv::putText(img, "Convergence: cost (blue, log10 m^2) and rms residual (red, mm)", {left, 25},
              cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  std::vector<double> it, lc, rms;
  for (const fit::FitIteration& h : s.history) {
    if (!(h.cost > 0.0)) continue;
    it.push_back(h.iteration);
    lc.push_back(std::log10(h.cost));
    rms.push_back(h.rms_residual_m * 1e3);
  }
  if (it.empty()) return img;
  const double imax = std::max(1.0, it.back());
  auto range = [](const std::vector<double>& v) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (double x : v)
      if (std::isfinite(x)) lo = std::min(lo, x), hi = std::max(hi, x);
    if (!std::isfinite(lo)) lo = 0, hi = 1;
    if (hi - lo < 1e-12) lo -= 0.5, hi += 0.5;
    return std::pair<double, double>(lo, hi);
  };
  auto draw = [&](const std::vector<double>& v, cv::Scalar color, bool axis_left) {
    const auto [lo, hi] = range(v);
    cv::Point prev(-1, -1);
    for (size_t k = 0; k < v.size(); ++k) {
      if (!std::isfinite(v[k])) continue;
      const cv::Point p(
          plot.x + static_cast<int>(it[k] / imax * plot.width),
          plot.y + plot.height - static_cast<int>((v[k] - lo) / (hi - lo) * plot.height));
      cv::circle(img, p, 3, color, cv::FILLED, cv::LINE_AA);
      if (prev.x >= 0) cv::line(img, prev, p, color, 2, cv::LINE_AA);
      prev = p;
    }
    for (int t = 0; t <= 4; ++t) {
      const double val = lo + (hi - lo) * t / 4.0;
      std::ostringstream label;
      label.precision(3);
      label << val;
      const int y = plot.y + plot.height - plot.height * t / 4;
      cv::putText(img, label.str(), {axis_left ? 5 : plot.x + plot.width + 5, y + 4},
                  cv::FONT_HERSHEY_SIMPLEX, 0.4, color, 1, cv::LINE_AA);
    }
  };
  draw(lc, cv::Scalar(200, 80, 0), true);
  draw(rms, cv::Scalar(0, 0, 200), false);
  for (int t = 0; t <= static_cast<int>(imax); t += std::max(1, static_cast<int>(imax) / 10)) {
    const int x = plot.x + static_cast<int>(t / imax * plot.width);
    cv::putText(img, std::to_string(t), {x - 4, plot.y + plot.height + 18},
                cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  cv::putText(img, "iteration", {plot.x + plot.width / 2 - 30, height - 10},
              cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  return img;
}

cv::Mat PadToWidth(const cv::Mat& img, int width) {
  if (img.cols >= width) return img;
  cv::Mat out(img.rows, width, CV_8UC3, cv::Scalar(255, 255, 255));
  img.copyTo(out(cv::Rect(0, 0, img.cols, img.rows)));
  return out;
}

}  // namespace

void WriteFitReportPng(const std::filesystem::path& path, const fit::FitSummary& summary,
                       const std::vector<ClothMesh>& measured) {
  DRAPELAB_CHECK_INPUT(measured.size() == summary.experiments.size(),
                       path.string() << ": " << measured.size() << " measured meshes for "
                                     << summary.experiments.size() << " experiments");
  std::vector<cv::Mat> panels;
  for (size_t e = 0; e < measured.size(); ++e) {
    const ClothMesh& mesh = measured[e];
    const Eigen::VectorXd& r = summary.experiments[e].residual_m;
    DRAPELAB_CHECK_INPUT(r.size() == mesh.num_vertices(),
                         path.string()
                             << ": experiment " << e << " residuals do not match its mesh");
    Eigen::VectorXd per_triangle(mesh.num_triangles());
    for (int t = 0; t < mesh.num_triangles(); ++t)
      per_triangle[t] =
          1e3 * (r[mesh.triangles(t, 0)] + r[mesh.triangles(t, 1)] + r[mesh.triangles(t, 2)]) / 3.0;
    ColorScale scale = AutoScale(per_triangle, ColorMapKind::kSequential,
                                 "Residual |sim - measured|, " + summary.experiments[e].name, "mm");
    scale.min = 0.0;
    panels.push_back(RenderUvLayout(mesh, per_triangle, scale, 900));
  }
  panels.push_back(RenderConvergence(summary, 900, 360));
  int width = 0;
  for (const cv::Mat& p : panels) width = std::max(width, p.cols);
  for (cv::Mat& p : panels) p = PadToWidth(p, width);
  cv::Mat page;
  cv::vconcat(panels, page);

  capture::WritePngAtomic(path, page);
}

}  // namespace drapelab::datasets
