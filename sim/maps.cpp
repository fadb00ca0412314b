#include "sim/maps.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>

#include "core/error.h"

namespace drapelab::sim {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

Vector3d X(const ClothMesh& m, int v) {
  return m.xyz.row(v).transpose();
}
Vector2d Uv(const ClothMesh& m, int v) {
  return m.uv.row(v).transpose();
}

/// Unit normal (in uv) of the rest edge v0→v1.
Vector2d RestEdgeNormal(const ClothMesh& m, int v0, int v1) {
  const Vector2d e = Uv(m, v1) - Uv(m, v0);
  return Vector2d(-e.y(), e.x()).normalized();
}

double Quantile(std::vector<double> sorted, double q) {
  // Linear interpolation between order statistics (numpy's default).
  if (sorted.empty()) return kNaN;
  const double pos = q * (sorted.size() - 1);
  const auto lo = static_cast<size_t>(std::floor(pos));
  const auto hi = std::min(lo + 1, sorted.size() - 1);
  return sorted[lo] + (pos - lo) * (sorted[hi] - sorted[lo]);
}
}  // namespace

ClothMaps ComputeClothMaps(const ClothMesh& mesh, const std::optional<Material>& material,
                           const std::string& what) {
  mesh.Validate(what);
  if (material) material->Validate(what + " material");
  const int n = mesh.num_vertices(), m = mesh.num_triangles();
  DRAPELAB_CHECK_INPUT(m > 0, what << ": mesh has no triangles, so no maps can be computed");
  ClothMaps maps;
  maps.strain_u_pct.setConstant(m, kNaN);
  maps.strain_v_pct.setConstant(m, kNaN);
  maps.shear_deg.setConstant(m, kNaN);
  maps.curvature_u_1_m.setConstant(m, kNaN);
  maps.curvature_v_1_m.setConstant(m, kNaN);
  maps.curvature_u_raw_1_m.setConstant(m, kNaN);
  maps.curvature_v_raw_1_m.setConstant(m, kNaN);
  if (material) {
    maps.stretch_energy_J_m2.setConstant(m, kNaN);
    maps.shear_energy_J_m2.setConstant(m, kNaN);
    maps.bend_energy_J_m2.setConstant(m, kNaN);
  }
  auto triangle_valid = [&](int t) {
    return mesh.valid(mesh.triangles(t, 0)) && mesh.valid(mesh.triangles(t, 1)) &&
           mesh.valid(mesh.triangles(t, 2));
  };

  std::vector<double> rest_area(m);
  std::vector<char> collapsed(m, 0);
  for (int t = 0; t < m; ++t) {
    const int a = mesh.triangles(t, 0), b = mesh.triangles(t, 1), c = mesh.triangles(t, 2);
    const TriangleRest rest = ComputeTriangleRest(Uv(mesh, a), Uv(mesh, b), Uv(mesh, c));
    rest_area[t] = rest.area_m2;
    if (!triangle_valid(t)) continue;
    const double area_m2 = 0.5 * (X(mesh, b) - X(mesh, a)).cross(X(mesh, c) - X(mesh, a)).norm();
    if (!(area_m2 > 1e-6 * rest.area_m2)) {
      collapsed[t] = 1;
      ++maps.num_collapsed_triangles;
      continue;
    }
    const TriangleDeformation d =
        ComputeTriangleDeformation(rest, X(mesh, a), X(mesh, b), X(mesh, c));
    maps.strain_u_pct[t] = 100.0 * d.stretch_u;
    maps.strain_v_pct[t] = 100.0 * d.stretch_v;
    maps.shear_deg[t] = d.shear_angle_rad * kRadToDeg;
    ++maps.num_valid_triangles;
    if (material) {
      maps.stretch_energy_J_m2[t] = StretchEnergyDensity(d, *material);
      maps.shear_energy_J_m2[t] = ShearEnergyDensity(d, *material);
    }
  }

  // Hinges: curvature per interior edge, and its share of each triangle's curvature tensor.
  maps.hinges = BuildHinges(mesh);
  const int h = static_cast<int>(maps.hinges.size());
  maps.hinge_angle_rad.setConstant(h, kNaN);
  maps.hinge_curvature_u_1_m.setConstant(h, kNaN);
  maps.hinge_curvature_v_1_m.setConstant(h, kNaN);
  // Tensor accumulators (uu, vv) and whether every interior edge of the triangle was known.
  std::vector<double> k_uu(m, 0.0), k_vv(m, 0.0), bend_energy(m, 0.0);
  std::vector<char> tensor_known(m, 1);
  std::vector<int> num_hinges(m, 0);
  for (int t = 0; t < m; ++t) tensor_known[t] = triangle_valid(t) && !collapsed[t];
  for (int e = 0; e < h; ++e) {
    const Hinge& hinge = maps.hinges[e];
    const bool known = mesh.valid(hinge.v0) && mesh.valid(hinge.v1) && mesh.valid(hinge.v2) &&
                       mesh.valid(hinge.v3) && !collapsed[hinge.triangle_a] &&
                       !collapsed[hinge.triangle_b];
    ++num_hinges[hinge.triangle_a];
    ++num_hinges[hinge.triangle_b];
    if (!known) {
      tensor_known[hinge.triangle_a] = 0;
      tensor_known[hinge.triangle_b] = 0;
      continue;
    }
    const HingeRest rest = ComputeHingeRest(Uv(mesh, hinge.v0), Uv(mesh, hinge.v1),
                                            Uv(mesh, hinge.v2), Uv(mesh, hinge.v3));
    const HingeCurvature c = ComputeHingeCurvature(rest, X(mesh, hinge.v0), X(mesh, hinge.v1),
                                                   X(mesh, hinge.v2), X(mesh, hinge.v3));
    maps.hinge_angle_rad[e] = c.angle_rad;
    maps.hinge_curvature_u_1_m[e] = c.curvature_u_1_m;
    maps.hinge_curvature_v_1_m[e] = c.curvature_v_1_m;
    const Vector2d normal = RestEdgeNormal(mesh, hinge.v0, hinge.v1);
    const double integrated = c.angle_rad * rest.edge_length_m;  // θ‖ē‖, m
    const double energy = material ? 0.5 * HingeBendingRigidity(rest, *material) * c.curvature_1_m *
                                         c.curvature_1_m * rest.area_sum_m2
                                   : 0.0;
    for (const int t : {hinge.triangle_a, hinge.triangle_b}) {
      k_uu[t] += 0.5 * integrated * normal.x() * normal.x();
      k_vv[t] += 0.5 * integrated * normal.y() * normal.y();
      bend_energy[t] += 0.5 * energy;
    }
  }
  for (int t = 0; t < m; ++t) {
    // A triangle on the cloth's border lacks the hinge of its border edge, so its tensor would
    // miss that direction's bending: unknown, not a biased value.
    if (num_hinges[t] < 3) tensor_known[t] = 0;
    if (!tensor_known[t]) continue;
    maps.curvature_u_raw_1_m[t] = k_uu[t] / rest_area[t];
    maps.curvature_v_raw_1_m[t] = k_vv[t] / rest_area[t];
    if (material) maps.bend_energy_J_m2[t] = bend_energy[t] / rest_area[t];
  }

  // Per vertex: rest-area-weighted mean over incident triangles whose curvature is known.
  Eigen::VectorXd sum_u = Eigen::VectorXd::Zero(n), sum_v = Eigen::VectorXd::Zero(n);
  Eigen::VectorXd weight = Eigen::VectorXd::Zero(n);
  for (int t = 0; t < m; ++t) {
    if (!tensor_known[t]) continue;
    for (int k = 0; k < 3; ++k) {
      const int v = mesh.triangles(t, k);
      sum_u[v] += rest_area[t] * maps.curvature_u_raw_1_m[t];
      sum_v[v] += rest_area[t] * maps.curvature_v_raw_1_m[t];
      weight[v] += rest_area[t];
    }
  }
  maps.vertex_curvature_u_1_m.setConstant(n, kNaN);
  maps.vertex_curvature_v_1_m.setConstant(n, kNaN);
  for (int v = 0; v < n; ++v) {
    if (weight[v] > 0) {
      maps.vertex_curvature_u_1_m[v] = sum_u[v] / weight[v];
      maps.vertex_curvature_v_1_m[v] = sum_v[v] / weight[v];
    }
  }
  for (int t = 0; t < m; ++t) {
    if (!triangle_valid(t)) continue;
    double cu = 0.0, cv = 0.0;
    for (int k = 0; k < 3; ++k) {
      cu += maps.vertex_curvature_u_1_m[mesh.triangles(t, k)] / 3.0;
      cv += maps.vertex_curvature_v_1_m[mesh.triangles(t, k)] / 3.0;
    }
    maps.curvature_u_1_m[t] = cu;  // NaN when a vertex has no known curvature
    maps.curvature_v_1_m[t] = cv;
  }
  return maps;
}

MapStatistics ComputeStatistics(const std::string& quantity, const std::string& unit,
                                const Eigen::VectorXd& values) {
  MapStatistics s;
  s.quantity = quantity;
  s.unit = unit;
  std::vector<double> finite;
  finite.reserve(values.size());
  for (const double v : values) {
    if (std::isfinite(v)) finite.push_back(v);
  }
  s.count = static_cast<int>(finite.size());
  if (finite.empty()) {
    s.mean = s.std = s.min = s.p05 = s.p50 = s.p95 = s.max = kNaN;
    return s;
  }
  std::sort(finite.begin(), finite.end());
  double sum = 0.0;
  for (const double v : finite) sum += v;
  s.mean = sum / finite.size();
  double ss = 0.0;
  for (const double v : finite) ss += (v - s.mean) * (v - s.mean);
  s.std = finite.size() > 1 ? std::sqrt(ss / (finite.size() - 1)) : 0.0;
  s.min = finite.front();
  s.max = finite.back();
  s.p05 = Quantile(finite, 0.05);
  s.p50 = Quantile(finite, 0.50);
  s.p95 = Quantile(finite, 0.95);
  return s;
}

std::vector<MapStatistics> ComputeAllStatistics(const ClothMaps& maps) {
  std::vector<MapStatistics> rows = {
      ComputeStatistics("strain_u_pct", "%", maps.strain_u_pct),
      ComputeStatistics("strain_v_pct", "%", maps.strain_v_pct),
      ComputeStatistics("shear_deg", "deg", maps.shear_deg),
      ComputeStatistics("curvature_u_1_m", "1/m", maps.curvature_u_1_m),
      ComputeStatistics("curvature_v_1_m", "1/m", maps.curvature_v_1_m),
  };
  if (maps.stretch_energy_J_m2.size() > 0) {
    rows.push_back(ComputeStatistics("stretch_energy_J_m2", "J/m^2", maps.stretch_energy_J_m2));
    rows.push_back(ComputeStatistics("shear_energy_J_m2", "J/m^2", maps.shear_energy_J_m2));
    rows.push_back(ComputeStatistics("bend_energy_J_m2", "J/m^2", maps.bend_energy_J_m2));
  }
  return rows;
}

}  // namespace drapelab::sim
