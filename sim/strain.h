#pragma once
/// Strain measures of a deformed cloth mesh — the ONE definition shared by the simulator's
/// energies (sim/energies.h) and the stretch/shear/bend maps.
///
/// Triangles (Baraff & Witkin 1998, "Large steps in cloth simulation", eq. 8–9): with rest
/// (u,v) and current positions x of the vertices, the deformation map W = [w_u w_v] (3×2) is
///   [x1−x0, x2−x0] = W · [u1−u0, u2−u0; v1−v0, v2−v0],
/// so w_u = ∂x/∂u, w_v = ∂x/∂v. Stretch along u is ‖w_u‖ − 1, along v ‖w_v‖ − 1; the shear
/// angle is the departure from 90° of the angle between w_u and w_v (positive when the angle
/// closes), and BW's shear condition is w_u·w_v.
///
/// Hinges (interior edges, Grinspun et al. 2003 "Discrete shells"): the signed dihedral angle
/// θ between the two triangles (atan2, 0 when flat), the discrete curvature κ = θ‖ē‖/(Ā1+Ā2)
/// (exact for cylinders meshed on a regular grid; bars = rest quantities) attributed to the
/// u and v directions by the rest orientation of the edge: with n̄ the unit uv-normal of the rest
/// edge, κ_u = κ n̄_u², κ_v = κ n̄_v², and flexural rigidity B_e = B_u n̄_u² + B_v n̄_v².
#include <vector>

#include "core/cloth_mesh.h"
#include "core/material.h"
#include "core/types.h"

namespace drapelab::sim {

/// Rest data of one triangle, from its rest uv. The deformation is linear in the positions:
/// w_u = Σ_k alpha[k]·x_k, w_v = Σ_k beta[k]·x_k.
struct TriangleRest {
  double area_m2 = 0.0;                   ///< rest area ā, m²
  Vector3d alpha_1_m = Vector3d::Zero();  ///< ∂w_u/∂x_k per vertex k, 1/m
  Vector3d beta_1_m = Vector3d::Zero();   ///< ∂w_v/∂x_k per vertex k, 1/m
};

/// Rest data from the rest uv of vertices 0,1,2 (m). Throws InputError when the rest triangle
/// is degenerate (area ≤ 1e-14 · squared longest edge).
TriangleRest ComputeTriangleRest(const Vector2d& uv0_m, const Vector2d& uv1_m,
                                 const Vector2d& uv2_m);

/// Deformation of one triangle.
struct TriangleDeformation {
  Vector3d w_u = Vector3d::UnitX();  ///< ∂x/∂u (dimensionless)
  Vector3d w_v = Vector3d::UnitY();  ///< ∂x/∂v (dimensionless)
  double stretch_u = 0.0;            ///< ‖w_u‖ − 1 (engineering strain along u)
  double stretch_v = 0.0;            ///< ‖w_v‖ − 1 (engineering strain along v)
  double shear_condition = 0.0;      ///< w_u·w_v (Baraff–Witkin shear condition)
  double shear_angle_rad = 0.0;      ///< π/2 − ∠(w_u, w_v), rad (atan2-based)
};

/// Deformation from rest data and current positions x0,x1,x2 (m).
TriangleDeformation ComputeTriangleDeformation(const TriangleRest& rest, const Vector3d& x0_m,
                                               const Vector3d& x1_m, const Vector3d& x2_m);
/// Convenience: from rest uv and current xyz of the three vertices.
TriangleDeformation ComputeTriangleDeformation(const Vector2d& uv0_m, const Vector2d& uv1_m,
                                               const Vector2d& uv2_m, const Vector3d& x0_m,
                                               const Vector3d& x1_m, const Vector3d& x2_m);

/// Stretch energy per unit rest area, ½ (k_u (‖w_u‖−1)² + k_v (‖w_v‖−1)²), J/m².
double StretchEnergyDensity(const TriangleDeformation& d, const Material& material);
/// Shear energy per unit rest area, ½ k_shear (w_u·w_v)², J/m².
double ShearEnergyDensity(const TriangleDeformation& d, const Material& material);

/// An interior edge (v0,v1) with its two triangles: A = (v0, v1, v2) and B = (v1, v0, v3),
/// both counter-clockwise in uv as in the mesh.
struct Hinge {
  int v0 = -1, v1 = -1;  ///< the shared edge
  int v2 = -1;           ///< opposite vertex in triangle A
  int v3 = -1;           ///< opposite vertex in triangle B
  int triangle_a = -1, triangle_b = -1;
};

/// Every interior edge of the mesh (edges shared by exactly two triangles; non-manifold edges
/// are skipped), in a deterministic order. Triangles must be CCW in uv (ClothMesh convention).
std::vector<Hinge> BuildHinges(const ClothMesh& mesh);

/// Rest data of a hinge, from the rest uv of v0..v3.
struct HingeRest {
  double edge_length_m = 0.0;  ///< ‖ē‖, m
  double area_sum_m2 = 0.0;    ///< Ā1 + Ā2, m²
  double weight_u = 0.5;       ///< n̄_u², the share of u-direction curvature (n̄ ⟂ rest edge)
  double weight_v = 0.5;       ///< n̄_v² = 1 − weight_u
};
HingeRest ComputeHingeRest(const Vector2d& uv0_m, const Vector2d& uv1_m, const Vector2d& uv2_m,
                           const Vector2d& uv3_m);

/// Signed dihedral angle θ ∈ (−π, π] of the hinge x0..x3 (0 flat; robust atan2 form
/// θ = atan2(‖e‖ e·(a×b), (e×a)·(b×e)), e = x1−x0, a = x2−x0, b = x3−x0). Positive when the
/// hinge folds towards the side of triangle A's normal e×a (x3 moves along that normal).
double DihedralAngle(const Vector3d& x0_m, const Vector3d& x1_m, const Vector3d& x2_m,
                     const Vector3d& x3_m);

/// Curvature measures of one hinge.
struct HingeCurvature {
  double angle_rad = 0.0;        ///< θ
  double curvature_1_m = 0.0;    ///< κ = θ ‖ē‖ / (Ā1 + Ā2), 1/m
  double curvature_u_1_m = 0.0;  ///< κ · weight_u, 1/m
  double curvature_v_1_m = 0.0;  ///< κ · weight_v, 1/m
};
HingeCurvature ComputeHingeCurvature(const HingeRest& rest, const Vector3d& x0_m,
                                     const Vector3d& x1_m, const Vector3d& x2_m,
                                     const Vector3d& x3_m);

/// Flexural rigidity of the hinge, B_u weight_u + B_v weight_v, N·m (inline: the assembly's
/// hot loop calls it per hinge).
inline double HingeBendingRigidity(const HingeRest& rest, const Material& material) {
  return material.bend_u_Nm * rest.weight_u + material.bend_v_Nm * rest.weight_v;
}

/// The hinge's bending energy is E_e = ½ B_e θ² ‖ē‖²/(Ā1+Ā2) = ½ B_e κ² (Ā1+Ā2) (energies.h);
/// this returns it per unit rest area attributed to the hinge, 3 E_e/(Ā1+Ā2) = 3/2 B_e κ², J/m²
/// (each triangle belongs to three hinges, so averaging over hinges integrates to the total).
/// A cylinder of curvature κ meshed on the regular grid has mean density ½ B κ².
double BendEnergyDensity(const HingeRest& rest, const HingeCurvature& curvature,
                         const Material& material);

}  // namespace drapelab::sim
