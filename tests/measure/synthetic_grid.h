#pragma once
// A small stand-alone renderer for measure/ tests: a tea-towel-like grid (blue lines on white,
// 1 cm margin) on a gently curved sheet ~1 m in front of a pinhole stereo pair, rendered with
// 4×4 supersampling, blur and noise. Truth: every intersection's pixel position in both images
// and its xyz in the left camera frame. (The datasets:: renderer is the reference for the
// accuracy tests; this one keeps the unit tests independent of it.)
#include <cmath>
#include <random>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/grid_spec.h"
#include "core/stereo_calibration.h"
#include "core/types.h"

namespace drapelab::testing {

struct SyntheticGridOptions {
  int width = 1024, height = 768;
  double focal_px = 1250;
  double baseline_m = 0.12;
  int num_u = 21, num_v = 25;
  double pitch_m = 0.02, line_width_m = 0.002, margin_m = 0.01;
  double distance_m = 1.0;
  double bump_m = 0.03;      // amplitude of the sheet's curvature
  double tilt_rad = 0.15;    // rotation of the sheet about the vertical axis
  double roll_rad = 0.05;    // in-plane rotation
  double noise_sigma = 2.0;  // grey levels
  double blur_sigma_px = 0.6;
  bool draw_grid = true;
  uint32_t seed = 1;
};

struct SyntheticGrid {
  cv::Mat left, right;  // CV_8UC3 BGR
  cv::Mat depth;        // CV_32F, Z in the left frame, NaN off the cloth
  cv::Mat mask;         // CV_8U 1 = cloth
  cv::Mat uv;           // CV_64FC2 true rest (u,v) at every left pixel centre, metres
  StereoCalibration calib;
  GridSpec grid;
  std::vector<Vector2d> px_left, px_right;  // per (i + num_u j)
  std::vector<Vector3d> xyz;                // left frame
};

inline SyntheticGrid RenderSyntheticGrid(const SyntheticGridOptions& o = {}) {
  SyntheticGrid s;
  s.grid.num_u = o.num_u;
  s.grid.num_v = o.num_v;
  s.grid.pitch_u_m = s.grid.pitch_v_m = o.pitch_m;
  s.grid.origin_uv_m = Vector2d(o.margin_m, o.margin_m);
  const double W = 2 * o.margin_m + (o.num_u - 1) * o.pitch_m;
  const double H = 2 * o.margin_m + (o.num_v - 1) * o.pitch_m;
  const double cx = (o.width - 1) / 2.0, cy = (o.height - 1) / 2.0;
  s.calib.image_width = o.width;
  s.calib.image_height = o.height;
  s.calib.left.K << o.focal_px, 0, cx, 0, o.focal_px, cy, 0, 0, 1;
  s.calib.right.K = s.calib.left.K;
  s.calib.T = Vector3d(-o.baseline_m, 0, 0);
  // Cloth point (left frame) for rest (u,v): a curved sheet, tilted and rolled.
  const double ct = std::cos(o.tilt_rad), st = std::sin(o.tilt_rad);
  const double cr = std::cos(o.roll_rad), sr = std::sin(o.roll_rad);
  auto surface = [&](double u, double v) {
    const double x0 = u - W / 2, y0 = -(v - H / 2);
    const double z0 = o.bump_m * std::cos(M_PI * x0 / W) * std::cos(0.8 * M_PI * y0 / H);
    const double xr = cr * x0 - sr * y0, yr = sr * x0 + cr * y0;
    return Vector3d(ct * xr + st * z0, yr, o.distance_m - st * xr + ct * z0);
  };
  // Inverse: per pixel ray, find (u,v) by fixed-point iteration on the surface.
  auto ray_uv = [&](double px, double py, const Vector3d& cam_offset, Vector2d* uv, double* z) {
    const double xn = (px - cx) / o.focal_px, yn = (py - cy) / o.focal_px;
    Vector2d est = *uv;  // warm start
    for (int it = 0; it < 40; ++it) {
      const Vector3d p = surface(est.x(), est.y());
      const Vector3d pc = p + cam_offset;  // in that camera's frame
      // Move (u,v) so that the projection approaches the pixel (Jacobian ≈ f/Z · rotation).
      const double ex = pc.x() / pc.z() - xn, ey = pc.y() / pc.z() - yn;
      const double xr_err = ex * pc.z() / ct, yr_err = ey * pc.z();
      // undo roll on the error
      const double ux = cr * xr_err + sr * yr_err, uy = -sr * xr_err + cr * yr_err;
      est.x() -= ux;
      est.y() += uy;
      if (std::abs(ex) + std::abs(ey) < 1e-10) break;
    }
    *uv = est;
    *z = (surface(est.x(), est.y()) + cam_offset).z();
  };
  auto albedo = [&](double u, double v) -> cv::Vec3f {
    if (u < 0 || v < 0 || u > W || v > H) return {0.25f, 0.28f, 0.30f};  // background
    if (o.draw_grid) {
      const double gu = (u - o.margin_m) / o.pitch_m, gv = (v - o.margin_m) / o.pitch_m;
      const double du = std::abs(gu - std::round(gu)) * o.pitch_m;
      const double dv = std::abs(gv - std::round(gv)) * o.pitch_m;
      const bool in_u = gu > -0.5 && gu<o.num_u - 0.5, in_v = gv> - 0.5 && gv < o.num_v - 0.5;
      const bool in_grid_u = gu >= -0.05 && gu <= o.num_u - 1 + 0.05;
      const bool in_grid_v = gv >= -0.05 && gv <= o.num_v - 1 + 0.05;
      if ((du < o.line_width_m / 2 && in_u && in_grid_v) ||
          (dv < o.line_width_m / 2 && in_v && in_grid_u))
        return {0.55f, 0.22f, 0.08f};
    }
    return {0.90f, 0.92f, 0.93f};
  };
  const int ss = 4;
  auto render = [&](const Vector3d& cam_offset, cv::Mat* image, cv::Mat* depth, cv::Mat* mask,
                    cv::Mat* uv_out) {
    // (u,v) and Z at every pixel centre (one warm-started solve per pixel); sub-pixel samples
    // use the local Jacobian of (u,v) from central differences.
    cv::Mat uvmap(o.height, o.width, CV_64FC2), zmap(o.height, o.width, CV_64F);
    Vector2d uv(W / 2, H / 2);
    for (int y = 0; y < o.height; ++y) {
      Vector2d row_start = uv;
      for (int x = 0; x < o.width; ++x) {
        double z;
        ray_uv(x, y, cam_offset, &uv, &z);
        if (x == 0) row_start = uv;
        uvmap.at<cv::Vec2d>(y, x) = cv::Vec2d(uv.x(), uv.y());
        zmap.at<double>(y, x) = z;
      }
      uv = row_start;
    }
    if (uv_out) *uv_out = uvmap;
    cv::Mat f(o.height, o.width, CV_32FC3);
    if (depth) *depth = cv::Mat(o.height, o.width, CV_32F, cv::Scalar(NAN));
    if (mask) *mask = cv::Mat::zeros(o.height, o.width, CV_8U);
    for (int y = 0; y < o.height; ++y) {
      for (int x = 0; x < o.width; ++x) {
        const cv::Vec2d c = uvmap.at<cv::Vec2d>(y, x);
        const cv::Vec2d dx = 0.5 *
                             (uvmap.at<cv::Vec2d>(y, std::min(x + 1, o.width - 1)) -
                              uvmap.at<cv::Vec2d>(y, std::max(x - 1, 0))) *
                             (x == 0 || x == o.width - 1 ? 2.0 : 1.0);
        const cv::Vec2d dy = 0.5 *
                             (uvmap.at<cv::Vec2d>(std::min(y + 1, o.height - 1), x) -
                              uvmap.at<cv::Vec2d>(std::max(y - 1, 0), x)) *
                             (y == 0 || y == o.height - 1 ? 2.0 : 1.0);
        cv::Vec3f acc(0, 0, 0);
        for (int sy = 0; sy < ss; ++sy)
          for (int sx = 0; sx < ss; ++sx) {
            const double ox = (sx + 0.5) / ss - 0.5, oy = (sy + 0.5) / ss - 0.5;
            const cv::Vec2d p = c + ox * dx + oy * dy;
            acc += albedo(p[0], p[1]);
          }
        f.at<cv::Vec3f>(y, x) = acc / float(ss * ss);
        const bool on = c[0] >= 0 && c[1] >= 0 && c[0] <= W && c[1] <= H;
        if (on && depth) depth->at<float>(y, x) = static_cast<float>(zmap.at<double>(y, x));
        if (on && mask) mask->at<uint8_t>(y, x) = 1;
      }
    }
    if (o.blur_sigma_px > 0) cv::GaussianBlur(f, f, cv::Size(0, 0), o.blur_sigma_px);
    cv::Mat noise(f.size(), CV_32FC3);
    cv::RNG rng(o.seed + (cam_offset.x() != 0 ? 7 : 0));
    rng.fill(noise, cv::RNG::NORMAL, 0, o.noise_sigma / 255.0);
    f += noise;
    f.convertTo(*image, CV_8UC3, 255.0);
  };
  // Only a coarse "rendering" grid for speed: rendering is done per pixel with a warm start
  // would be faster, but 1024×768×16 fixed-point solves take well under a second.
  render(Vector3d::Zero(), &s.left, &s.depth, &s.mask, &s.uv);
  render(s.calib.T, &s.right, nullptr, nullptr, nullptr);
  for (int j = 0; j < o.num_v; ++j)
    for (int i = 0; i < o.num_u; ++i) {
      const Vector3d p = surface(o.margin_m + i * o.pitch_m, o.margin_m + j * o.pitch_m);
      s.xyz.push_back(p);
      s.px_left.emplace_back(o.focal_px * p.x() / p.z() + cx, o.focal_px * p.y() / p.z() + cy);
      const Vector3d q = p + s.calib.T;
      s.px_right.emplace_back(o.focal_px * q.x() / q.z() + cx, o.focal_px * q.y() / q.z() + cy);
    }
  return s;
}

}  // namespace drapelab::testing
