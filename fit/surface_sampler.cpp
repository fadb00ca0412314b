#include "fit/surface_sampler.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"

namespace drapelab::fit {
namespace {

/// Barycentric coordinates of p in triangle (a, b, c) of the plane.
Vector3d Barycentric(const Vector2d& p, const Vector2d& a, const Vector2d& b, const Vector2d& c) {
  const Vector2d e0 = b - a, e1 = c - a, d = p - a;
  const double det = e0.x() * e1.y() - e0.y() * e1.x();
  const double w1 = (d.x() * e1.y() - d.y() * e1.x()) / det;
  const double w2 = (e0.x() * d.y() - e0.y() * d.x()) / det;
  return Vector3d(1.0 - w1 - w2, w1, w2);
}

/// Distance from p to the closest point of the triangle and that point's barycentric weights.
double ClosestOnTriangle(const Vector2d& p, const Vector2d& a, const Vector2d& b, const Vector2d& c,
                         Vector3d* weights) {
  Vector3d w = Barycentric(p, a, b, c);
  if (w.minCoeff() >= 0.0) {
    *weights = w;
    return 0.0;
  }
  // Outside: the closest point lies on one of the three edges.
  const Vector2d pts[3] = {a, b, c};
  double best = std::numeric_limits<double>::infinity();
  for (int e = 0; e < 3; ++e) {
    const Vector2d& s = pts[e];
    const Vector2d& t = pts[(e + 1) % 3];
    const Vector2d st = t - s;
    const double len2 = st.squaredNorm();
    const double lambda = len2 > 0.0 ? std::clamp((p - s).dot(st) / len2, 0.0, 1.0) : 0.0;
    const double dist = (s + lambda * st - p).norm();
    if (dist < best) {
      best = dist;
      Vector3d we = Vector3d::Zero();
      we[e] = 1.0 - lambda;
      we[(e + 1) % 3] = lambda;
      *weights = we;
    }
  }
  return best;
}

}  // namespace

SurfaceSampler::SurfaceSampler(const ClothMesh& mesh, const MatrixX2d& points_uv_m,
                               double tolerance_m) {
  DRAPELAB_CHECK(tolerance_m >= 0.0, "tolerance must be non-negative");
  const int num_points = static_cast<int>(points_uv_m.rows());
  samples_.assign(num_points, SurfaceSample{});
  if (num_points == 0 || mesh.num_triangles() == 0) return;

  // Uniform bucket grid over the rest bounding box: each triangle is registered in the buckets
  // its (tolerance-inflated) bounding box overlaps.
  const Vector2d lo = mesh.uv.colwise().minCoeff().transpose().array() - tolerance_m;
  const Vector2d hi = mesh.uv.colwise().maxCoeff().transpose().array() + tolerance_m;
  const int cells = std::max(1, static_cast<int>(std::sqrt(mesh.num_triangles() / 2.0)));
  const Vector2d size = (hi - lo).cwiseMax(1e-12);
  auto cell_of = [&](double x, int axis) {
    return std::clamp(static_cast<int>((x - lo[axis]) / size[axis] * cells), 0, cells - 1);
  };
  std::vector<std::vector<int>> buckets(static_cast<size_t>(cells) * cells);
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    Vector2d tmin = Vector2d::Constant(std::numeric_limits<double>::infinity());
    Vector2d tmax = -tmin;
    for (int k = 0; k < 3; ++k) {
      const Vector2d uv = mesh.uv.row(mesh.triangles(t, k)).transpose();
      tmin = tmin.cwiseMin(uv);
      tmax = tmax.cwiseMax(uv);
    }
    tmin.array() -= tolerance_m;
    tmax.array() += tolerance_m;
    for (int cy = cell_of(tmin.y(), 1); cy <= cell_of(tmax.y(), 1); ++cy)
      for (int cx = cell_of(tmin.x(), 0); cx <= cell_of(tmax.x(), 0); ++cx)
        buckets[static_cast<size_t>(cy) * cells + cx].push_back(t);
  }

  for (int p = 0; p < num_points; ++p) {
    const Vector2d uv = points_uv_m.row(p).transpose();
    if (!uv.allFinite()) continue;
    if ((uv.array() < lo.array()).any() || (uv.array() > hi.array()).any()) continue;
    const auto& bucket =
        buckets[static_cast<size_t>(cell_of(uv.y(), 1)) * cells + cell_of(uv.x(), 0)];
    double best = std::numeric_limits<double>::infinity();
    for (int t : bucket) {
      const Eigen::Vector3i v = mesh.triangles.row(t).transpose().cast<int>();
      Vector3d w = Vector3d::Zero();
      const double dist =
          ClosestOnTriangle(uv, mesh.uv.row(v[0]).transpose(), mesh.uv.row(v[1]).transpose(),
                            mesh.uv.row(v[2]).transpose(), &w);
      if (dist < best) {
        best = dist;
        samples_[p] = SurfaceSample{t, v, w};
        if (dist == 0.0) break;
      }
    }
    if (best > tolerance_m) samples_[p] = SurfaceSample{};
  }
}

MatrixX3d SurfaceSampler::Evaluate(const MatrixX3d& xyz_m) const {
  MatrixX3d out(num_points(), 3);
  for (int p = 0; p < num_points(); ++p) {
    const SurfaceSample& s = samples_[p];
    if (s.triangle < 0) {
      out.row(p).setConstant(std::numeric_limits<double>::quiet_NaN());
      continue;
    }
    out.row(p) = s.weights[0] * xyz_m.row(s.vertices[0]) + s.weights[1] * xyz_m.row(s.vertices[1]) +
                 s.weights[2] * xyz_m.row(s.vertices[2]);
  }
  return out;
}

}  // namespace drapelab::fit
