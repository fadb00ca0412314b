#include "sim/obstacles.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace drapelab::sim {

SignedDistance ComputeSignedDistance(const Obstacle& o, const Vector3d& x) {
  SignedDistance d;
  switch (o.type) {
    case ObstacleType::kPlane: {
      d.phi_m = (x - o.point_m).dot(o.normal);
      d.gradient = o.normal;
      break;
    }
    case ObstacleType::kSphere: {
      const Vector3d r = x - o.center_m;
      const double len = r.norm();
      d.gradient = len > 1e-12 ? Vector3d(r / len) : Vector3d::UnitZ();
      d.phi_m = len - o.radius_m;
      if (len > 1e-12)
        d.hessian_1_m = (Matrix3d::Identity() - d.gradient * d.gradient.transpose()) / len;
      break;
    }
    case ObstacleType::kBox: {
      const Vector3d lo = x - o.min_m, hi = o.max_m - x;
      const bool inside = (lo.array() > 0).all() && (hi.array() > 0).all();
      if (inside) {
        double best = lo.x();
        d.gradient = -Vector3d::UnitX();
        for (int k = 0; k < 3; ++k) {
          if (lo[k] < best) {
            best = lo[k];
            d.gradient = -Vector3d::Unit(k);
          }
          if (hi[k] < best) {
            best = hi[k];
            d.gradient = Vector3d::Unit(k);
          }
        }
        d.phi_m = -best;
      } else {
        const Vector3d clamped = x.cwiseMax(o.min_m).cwiseMin(o.max_m);
        const Vector3d r = x - clamped;
        d.phi_m = r.norm();
        d.gradient = d.phi_m > 0 ? Vector3d(r / d.phi_m) : Vector3d::UnitZ();
        // Distance to the nearest face, edge or corner: (P − ∇φ∇φᵀ)/φ, P the projector on the
        // axes the point lies beyond the box along.
        if (d.phi_m > 0) {
          Matrix3d P = Matrix3d::Zero();
          for (int k = 0; k < 3; ++k) P(k, k) = r[k] != 0 ? 1.0 : 0.0;
          d.hessian_1_m = (P - d.gradient * d.gradient.transpose()) / d.phi_m;
        }
      }
      break;
    }
    case ObstacleType::kDisk: {
      // Solid cylinder: axis n through the top-face centre c, radius r, from h = −t to h = 0.
      const Vector3d rel = x - o.center_m;
      const double h = rel.dot(o.normal);
      const Vector3d radial = rel - h * o.normal;
      const double rho = radial.norm();
      const Vector3d er = rho > 1e-12 ? Vector3d(radial / rho) : Vector3d::UnitX();
      // The projector on the direction about the axis (∇²ρ = this / ρ).
      const Matrix3d tangential =
          Matrix3d::Identity() - o.normal * o.normal.transpose() - er * er.transpose();
      const double depth_top = -h, depth_bottom = h + o.thickness_m, depth_side = o.radius_m - rho;
      if (depth_top > 0 && depth_bottom > 0 && depth_side > 0) {
        if (depth_top <= depth_bottom && depth_top <= depth_side) {
          d.phi_m = -depth_top;
          d.gradient = o.normal;
        } else if (depth_bottom <= depth_side) {
          d.phi_m = -depth_bottom;
          d.gradient = -o.normal;
        } else {
          d.phi_m = -depth_side;
          d.gradient = er;
          if (rho > 1e-12) d.hessian_1_m = tangential / rho;  // ∇²ρ
        }
      } else {
        // Outside: distance to the nearest point of the solid in the (radial, axial) plane.
        const double dr = std::max(rho - o.radius_m, 0.0);
        const double dh = h > 0 ? h : (h < -o.thickness_m ? h + o.thickness_m : 0.0);
        d.phi_m = std::hypot(dr, dh);
        d.gradient =
            d.phi_m > 0 ? Vector3d((dr * er + dh * o.normal) / d.phi_m) : Vector3d(o.normal);
        // φ² = dr² + dh²: ∇²φ = (dr ∇²ρ + [dr > 0] e_r e_rᵀ + [dh ≠ 0] n nᵀ − ∇φ∇φᵀ) / φ, with
        // ∇²ρ = (I − n nᵀ − e_r e_rᵀ) / ρ.
        if (d.phi_m > 0 && rho > 1e-12) {
          Matrix3d H = -d.gradient * d.gradient.transpose();
          if (dr > 0) H += dr * tangential / rho + er * er.transpose();
          if (dh != 0) H += o.normal * o.normal.transpose();
          d.hessian_1_m = H / d.phi_m;
        }
      }
      break;
    }
  }
  return d;
}

ContactEnergy VertexContactEnergy(const std::vector<Obstacle>& obstacles, double k, double area,
                                  const Vector3d& x, bool projected) {
  ContactEnergy out;
  for (const Obstacle& o : obstacles) {
    const SignedDistance d = ComputeSignedDistance(o, x);
    out.clearance_m = std::min(out.clearance_m, d.phi_m);
    if (d.phi_m >= 0) continue;
    const double ka = k * area;
    out.energy_J += 0.5 * ka * d.phi_m * d.phi_m;
    out.gradient_N += ka * d.phi_m * d.gradient;
    out.hessian_N_m += ka * d.gradient * d.gradient.transpose();
    if (!projected) out.hessian_N_m += ka * d.phi_m * d.hessian_1_m;
    out.max_penetration_m = std::max(out.max_penetration_m, -d.phi_m);
  }
  return out;
}

void ValidateObstacle(const Obstacle& o, const std::string& what) {
  auto finite = [](const Vector3d& v) { return v.allFinite(); };
  switch (o.type) {
    case ObstacleType::kPlane:
      DRAPELAB_CHECK_INPUT(finite(o.point_m), what << ".point_m: must be finite");
      DRAPELAB_CHECK_INPUT(finite(o.normal) && std::abs(o.normal.norm() - 1.0) < 1e-9,
                           what << ".normal: must be a non-zero finite vector");
      break;
    case ObstacleType::kSphere:
      DRAPELAB_CHECK_INPUT(finite(o.center_m), what << ".center_m: must be finite");
      DRAPELAB_CHECK_INPUT(std::isfinite(o.radius_m) && o.radius_m > 0,
                           what << ".radius_m: must be > 0");
      break;
    case ObstacleType::kBox:
      DRAPELAB_CHECK_INPUT(
          finite(o.min_m) && finite(o.max_m) && (o.min_m.array() < o.max_m.array()).all(),
          what << ": min_m must be below max_m in every coordinate");
      break;
    case ObstacleType::kDisk:
      DRAPELAB_CHECK_INPUT(finite(o.center_m), what << ".center_m: must be finite");
      DRAPELAB_CHECK_INPUT(finite(o.normal) && std::abs(o.normal.norm() - 1.0) < 1e-9,
                           what << ".normal: must be a non-zero finite vector");
      DRAPELAB_CHECK_INPUT(std::isfinite(o.radius_m) && o.radius_m > 0,
                           what << ".radius_m: must be > 0");
      DRAPELAB_CHECK_INPUT(std::isfinite(o.thickness_m) && o.thickness_m > 0,
                           what << ".thickness_m: must be > 0");
      break;
  }
}

}  // namespace drapelab::sim
