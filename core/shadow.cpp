#include "core/shadow.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>

#include "core/error.h"

namespace drapelab {

ShadowRaster RasterizeShadow(const MatrixX3d& xyz_m, const MatrixX3i& triangles,
                             const Vector3d& plane_point_m, const Vector3d& normal,
                             double resolution_m, bool fill_holes, const Vector3d& e1_hint) {
  DRAPELAB_CHECK_INPUT(resolution_m > 0 && std::isfinite(resolution_m),
                       "shadow: the resolution must be positive, got " << resolution_m << " m");
  DRAPELAB_CHECK_INPUT(triangles.rows() > 0, "shadow: no triangles");
  DRAPELAB_CHECK_INPUT(normal.allFinite() && normal.norm() > 0,
                       "shadow: the plane's normal must be a non-zero vector");
  DRAPELAB_CHECK_INPUT(plane_point_m.allFinite(), "shadow: the plane's point is not finite");
  const int nv = static_cast<int>(xyz_m.rows());
  for (int t = 0; t < triangles.rows(); ++t)
    for (int k = 0; k < 3; ++k) {
      const int v = triangles(t, k);
      DRAPELAB_CHECK_INPUT(v >= 0 && v < nv, "shadow: triangle " << t << " names vertex " << v
                                                                 << ", outside 0.." << nv - 1);
      DRAPELAB_CHECK_INPUT(xyz_m.row(v).allFinite(),
                           "shadow: vertex " << v << " of triangle " << t << " is not finite");
    }
  ShadowRaster r;
  r.plane_point_m = plane_point_m;
  const Vector3d n = normal.normalized();
  const Vector3d helper = std::abs(n.x()) < 0.9 ? Vector3d::UnitX() : Vector3d::UnitY();
  const Vector3d hint_in_plane = e1_hint - e1_hint.dot(n) * n;
  r.e1 = e1_hint.allFinite() && hint_in_plane.norm() > 0.1 * e1_hint.norm() && e1_hint.norm() > 0
             ? hint_in_plane.normalized()
             : Vector3d(n.cross(helper).normalized());
  r.e2 = n.cross(r.e1);
  std::vector<double> a(nv, 0.0), b(nv, 0.0);
  std::vector<uint8_t> used(nv, 0);
  for (int t = 0; t < triangles.rows(); ++t)
    for (int k = 0; k < 3; ++k) used[triangles(t, k)] = 1;
  double a_min = std::numeric_limits<double>::infinity(), a_max = -a_min, b_min = a_min,
         b_max = -a_min;
  for (int v = 0; v < nv; ++v) {
    if (!used[v]) continue;
    const Vector2d p = r.InPlane(xyz_m.row(v).transpose());
    a[v] = p.x();
    b[v] = p.y();
    a_min = std::min(a_min, a[v]);
    a_max = std::max(a_max, a[v]);
    b_min = std::min(b_min, b[v]);
    b_max = std::max(b_max, b[v]);
  }
  constexpr double kMaxCells = 4096;
  r.cell_m = std::max({resolution_m, (a_max - a_min) / kMaxCells, (b_max - b_min) / kMaxCells});
  const double cell = r.cell_m;
  // One empty cell all round, so that the outside is connected for fill_holes.
  r.a_min_m = a_min - cell;
  r.b_min_m = b_min - cell;
  r.width = static_cast<int>(std::ceil((a_max - a_min) / cell)) + 3;
  r.height = static_cast<int>(std::ceil((b_max - b_min) / cell)) + 3;
  r.covered.assign(static_cast<size_t>(r.width) * r.height, 0);
  const double a0 = r.a_min_m, b0 = r.b_min_m;
  for (int t = 0; t < triangles.rows(); ++t) {
    const int i0 = triangles(t, 0), i1 = triangles(t, 1), i2 = triangles(t, 2);
    const double ax = a[i0], ay = b[i0], bx = a[i1], by = b[i1], cx = a[i2], cy = b[i2];
    const double area2 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax);
    if (std::abs(area2) < 1e-18) continue;  // seen edge-on: no shadow of its own
    const int x0 = std::max(0, static_cast<int>((std::min({ax, bx, cx}) - a0) / cell - 1));
    const int x1 = std::min(r.width - 1, static_cast<int>((std::max({ax, bx, cx}) - a0) / cell));
    const int y0 = std::max(0, static_cast<int>((std::min({ay, by, cy}) - b0) / cell - 1));
    const int y1 = std::min(r.height - 1, static_cast<int>((std::max({ay, by, cy}) - b0) / cell));
    const double s = area2 > 0 ? 1 : -1;
    for (int y = y0; y <= y1; ++y) {
      const double py = b0 + (y + 0.5) * cell;
      for (int x = x0; x <= x1; ++x) {
        const double px = a0 + (x + 0.5) * cell;
        const double w0 = s * ((bx - px) * (cy - py) - (by - py) * (cx - px));
        const double w1 = s * ((cx - px) * (ay - py) - (cy - py) * (ax - px));
        const double w2 = s * ((ax - px) * (by - py) - (ay - py) * (bx - px));
        if (w0 >= 0 && w1 >= 0 && w2 >= 0) r.covered[static_cast<size_t>(y) * r.width + x] = 1;
      }
    }
  }
  for (uint8_t c : r.covered) r.num_covered += c;
  if (fill_holes) {
    // Flood the outside from the border cell (0, 0), which is empty by construction; what stays
    // neither covered nor outside is a hole.
    std::vector<uint8_t> outside(r.covered.size(), 0);
    std::vector<int> stack = {0};
    outside[0] = 1;
    while (!stack.empty()) {
      const int k = stack.back();
      stack.pop_back();
      const int x = k % r.width, y = k / r.width;
      const int next[4][2] = {{x + 1, y}, {x - 1, y}, {x, y + 1}, {x, y - 1}};
      for (const auto& q : next) {
        if (q[0] < 0 || q[1] < 0 || q[0] >= r.width || q[1] >= r.height) continue;
        const int kq = q[1] * r.width + q[0];
        if (outside[kq] || r.covered[kq]) continue;
        outside[kq] = 1;
        stack.push_back(kq);
      }
    }
    for (size_t k = 0; k < r.covered.size(); ++k)
      if (!r.covered[k] && !outside[k]) {
        r.covered[k] = 1;
        ++r.num_filled;
        ++r.num_covered;
      }
  }
  return r;
}

std::vector<double> ShadowRadiusProfile(const ShadowRaster& shadow, const Vector2d& centre_m,
                                        int num_bins) {
  DRAPELAB_CHECK_INPUT(num_bins > 0, "shadow radius profile: num_bins must be positive");
  std::vector<double> r(num_bins, 0.0);
  for (int y = 0; y < shadow.height; ++y)
    for (int x = 0; x < shadow.width; ++x) {
      if (!shadow.at(x, y)) continue;
      const double da = shadow.a_min_m + (x + 0.5) * shadow.cell_m - centre_m.x();
      const double db = shadow.b_min_m + (y + 0.5) * shadow.cell_m - centre_m.y();
      const double theta = std::atan2(db, da) + M_PI;  // [0, 2π]
      const int bin = std::min(num_bins - 1, static_cast<int>(theta / (2 * M_PI) * num_bins));
      r[bin] = std::max(r[bin], std::hypot(da, db));
    }
  return r;
}

int CountShadowNodes(const ShadowRaster& shadow, const Vector2d& centre_m, double smoothing_deg) {
  DRAPELAB_CHECK_INPUT(
      smoothing_deg >= 0 && smoothing_deg < 90,
      "shadow nodes: the smoothing must be in [0, 90) degrees, got " << smoothing_deg);
  constexpr int kBins = 360;
  const std::vector<double> r = ShadowRadiusProfile(shadow, centre_m, kBins);
  const int half = static_cast<int>(std::lround(smoothing_deg));
  std::vector<double> s(kBins, 0.0);
  for (int k = 0; k < kBins; ++k) {
    for (int d = -half; d <= half; ++d) s[k] += r[(k + d + kBins) % kBins];
    s[k] /= 2 * half + 1;
  }
  double mean = 0;
  for (double v : s) mean += v;
  mean /= kBins;
  // Hysteresis of one cell either side of the mean: the raster's own steps are no node.
  const double h = shadow.cell_m;
  int start = -1;
  for (int k = 0; k < kBins && start < 0; ++k)
    if (s[k] < mean - h) start = k;
  if (start < 0) return 0;
  int nodes = 0;
  bool above = false;
  for (int d = 0; d < kBins; ++d) {
    const double v = s[(start + d) % kBins];
    if (!above && v > mean + h) {
      above = true;
      ++nodes;
    } else if (above && v < mean - h) {
      above = false;
    }
  }
  return nodes;
}

}  // namespace drapelab
