#pragma once
/// Obstacles as smooth one-sided penalties on the cloth vertices. For a vertex with lumped rest
/// area ā_v and signed distance φ to the obstacle (negative inside), the energy is
///   E = ½ k_c ā_v φ²  when φ < 0, else 0,
/// with k_c the contact stiffness (N/m³, a pressure per metre of penetration): a cloth of areal
/// density ρ resting on a surface under gravity g penetrates by about ρ g / k_c (2 µm for
/// 0.2 kg/m² at the default 1e6 N/m³; ≤ 1 mm as long as the contact pressure is ≤ 1000 Pa).
/// The energy is C¹ with a piecewise-continuous Hessian (Newton with line search handles it).
/// ClothEnergy applies it at the vertices and at DrapeProblem::contact_edge_samples points along
/// every mesh edge (each weighing as the mean of its edge's two vertices), so that a sharp rim
/// cannot pass between vertices.
#include <limits>

#include "core/types.h"
#include "sim/scene.h"

namespace drapelab::sim {

/// Signed distance of x to the obstacle's solid (m, negative inside), its gradient (unit
/// outward normal) and the Hessian of φ (1/m; zero for flat faces).
struct SignedDistance {
  double phi_m = 0.0;
  Vector3d gradient = Vector3d::UnitZ();
  Matrix3d hessian_1_m = Matrix3d::Zero();
};
/// Exact for plane and sphere; for box and disk exact outside and, inside, the distance to the
/// nearest face (gradient its normal). The Hessian is that of φ where φ is smooth (the
/// curvature of a disk's side and rim, a box's edges and corners).
SignedDistance ComputeSignedDistance(const Obstacle& obstacle, const Vector3d& x_m);

/// Contact energy (J), gradient (N) and Hessian (N/m) of one vertex against all obstacles.
/// `projected`: drop the φ·∂²φ term (negative inside a convex solid) so the Hessian is PSD.
struct ContactEnergy {
  double energy_J = 0.0;
  Vector3d gradient_N = Vector3d::Zero();
  Matrix3d hessian_N_m = Matrix3d::Zero();
  double max_penetration_m = 0.0;
  /// The smallest signed distance to an obstacle (m; negative inside; +∞ without obstacles).
  double clearance_m = std::numeric_limits<double>::infinity();
};
ContactEnergy VertexContactEnergy(const std::vector<Obstacle>& obstacles, double stiffness_N_m3,
                                  double lumped_area_m2, const Vector3d& x_m, bool projected);

/// Throws InputError naming `what` when the obstacle's fields are invalid (non-unit normal after
/// normalisation impossible, non-positive radius, min > max, ...).
void ValidateObstacle(const Obstacle& obstacle, const std::string& what);

}  // namespace drapelab::sim
