#include "sim/strain.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <utility>

#include <Eigen/Geometry>

#include "core/error.h"

namespace drapelab::sim {

TriangleRest ComputeTriangleRest(const Vector2d& uv0, const Vector2d& uv1, const Vector2d& uv2) {
  const Vector2d d1 = uv1 - uv0, d2 = uv2 - uv0;
  const double det = d1.x() * d2.y() - d2.x() * d1.y();
  const double longest2 = std::max({d1.squaredNorm(), d2.squaredNorm(), (uv2 - uv1).squaredNorm()});
  DRAPELAB_CHECK_INPUT(std::isfinite(det) && std::abs(det) > 1e-14 * longest2,
                       "degenerate rest triangle (uv " << uv0.transpose() << " / "
                                                       << uv1.transpose() << " / "
                                                       << uv2.transpose() << ")");
  // [w_u w_v] = [x1−x0, x2−x0] · D⁻¹ with D = [d1 d2] (columns (du, dv)); D⁻¹ = adj(D)/det.
  // w_u = ((x1−x0)·d2.y − (x2−x0)·d1.y)/det, w_v = (−(x1−x0)·d2.x + (x2−x0)·d1.x)/det.
  TriangleRest rest;
  rest.area_m2 = 0.5 * std::abs(det);
  const double a1 = d2.y() / det, a2 = -d1.y() / det;
  const double b1 = -d2.x() / det, b2 = d1.x() / det;
  rest.alpha_1_m = Vector3d(-a1 - a2, a1, a2);
  rest.beta_1_m = Vector3d(-b1 - b2, b1, b2);
  return rest;
}

TriangleDeformation ComputeTriangleDeformation(const TriangleRest& rest, const Vector3d& x0,
                                               const Vector3d& x1, const Vector3d& x2) {
  TriangleDeformation d;
  d.w_u = rest.alpha_1_m[0] * x0 + rest.alpha_1_m[1] * x1 + rest.alpha_1_m[2] * x2;
  d.w_v = rest.beta_1_m[0] * x0 + rest.beta_1_m[1] * x1 + rest.beta_1_m[2] * x2;
  d.stretch_u = d.w_u.norm() - 1.0;
  d.stretch_v = d.w_v.norm() - 1.0;
  d.shear_condition = d.w_u.dot(d.w_v);
  d.shear_angle_rad =
      std::numbers::pi / 2 - std::atan2(d.w_u.cross(d.w_v).norm(), d.shear_condition);
  return d;
}

TriangleDeformation ComputeTriangleDeformation(const Vector2d& uv0, const Vector2d& uv1,
                                               const Vector2d& uv2, const Vector3d& x0,
                                               const Vector3d& x1, const Vector3d& x2) {
  return ComputeTriangleDeformation(ComputeTriangleRest(uv0, uv1, uv2), x0, x1, x2);
}

double StretchEnergyDensity(const TriangleDeformation& d, const Material& m) {
  return 0.5 * (m.stretch_u_N_m * d.stretch_u * d.stretch_u +
                m.stretch_v_N_m * d.stretch_v * d.stretch_v);
}

double ShearEnergyDensity(const TriangleDeformation& d, const Material& m) {
  return 0.5 * m.shear_N_m * d.shear_condition * d.shear_condition;
}

std::vector<Hinge> BuildHinges(const ClothMesh& mesh) {
  // Directed edge (a→b) of triangle t with opposite vertex c; an interior edge appears once in
  // each direction.
  struct HalfEdge {
    int opposite;
    int triangle;
    int count;
  };
  std::map<std::pair<int, int>, HalfEdge> half_edges;
  const int m = mesh.num_triangles();
  for (int t = 0; t < m; ++t) {
    for (int k = 0; k < 3; ++k) {
      const int a = mesh.triangles(t, k), b = mesh.triangles(t, (k + 1) % 3),
                c = mesh.triangles(t, (k + 2) % 3);
      auto [it, inserted] = half_edges.try_emplace({a, b}, HalfEdge{c, t, 1});
      if (!inserted) ++it->second.count;
    }
  }
  std::vector<Hinge> hinges;
  for (const auto& [edge, he] : half_edges) {
    const auto [a, b] = edge;
    if (a > b || he.count != 1) continue;
    auto other = half_edges.find({b, a});
    if (other == half_edges.end() || other->second.count != 1) continue;
    Hinge h;
    h.v0 = a;
    h.v1 = b;
    h.v2 = he.opposite;
    h.triangle_a = he.triangle;
    h.v3 = other->second.opposite;
    h.triangle_b = other->second.triangle;
    hinges.push_back(h);
  }
  return hinges;
}

HingeRest ComputeHingeRest(const Vector2d& uv0, const Vector2d& uv1, const Vector2d& uv2,
                           const Vector2d& uv3) {
  HingeRest rest;
  const Vector2d e = uv1 - uv0;
  rest.edge_length_m = e.norm();
  auto area = [](const Vector2d& p, const Vector2d& q, const Vector2d& r) {
    const Vector2d a = q - p, b = r - p;
    return 0.5 * std::abs(a.x() * b.y() - a.y() * b.x());
  };
  rest.area_sum_m2 = area(uv0, uv1, uv2) + area(uv1, uv0, uv3);
  DRAPELAB_CHECK_INPUT(
      rest.edge_length_m > 0 && rest.area_sum_m2 > 0,
      "degenerate rest hinge at uv " << uv0.transpose() << " – " << uv1.transpose());
  // The uv-normal of the edge is (−e_v, e_u)/‖e‖: its u component squared is e_v²/‖e‖².
  rest.weight_u = e.y() * e.y() / e.squaredNorm();
  rest.weight_v = 1.0 - rest.weight_u;
  return rest;
}

double DihedralAngle(const Vector3d& x0, const Vector3d& x1, const Vector3d& x2,
                     const Vector3d& x3) {
  const Vector3d e = x1 - x0, a = x2 - x0, b = x3 - x0;
  const double s = e.norm() * e.dot(a.cross(b));
  const double c = e.cross(a).dot(b.cross(e));
  return std::atan2(s, c);
}

HingeCurvature ComputeHingeCurvature(const HingeRest& rest, const Vector3d& x0, const Vector3d& x1,
                                     const Vector3d& x2, const Vector3d& x3) {
  HingeCurvature c;
  c.angle_rad = DihedralAngle(x0, x1, x2, x3);
  c.curvature_1_m = c.angle_rad * rest.edge_length_m / rest.area_sum_m2;
  c.curvature_u_1_m = c.curvature_1_m * rest.weight_u;
  c.curvature_v_1_m = c.curvature_1_m * rest.weight_v;
  return c;
}

double BendEnergyDensity(const HingeRest& rest, const HingeCurvature& c, const Material& m) {
  return 1.5 * HingeBendingRigidity(rest, m) * c.curvature_1_m * c.curvature_1_m;
}

}  // namespace drapelab::sim
