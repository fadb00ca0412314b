#pragma once
/// Stretch, shear and bend maps of a cloth mesh (measured, with missing vertices, or simulated),
/// computed with the simulator's own strain definitions (sim/strain.h) — one implementation.
///
/// Per triangle: strain along u and v (‖w_u‖−1, ‖w_v‖−1, in %), shear angle (departure from
/// 90° of the angle between w_u and w_v, degrees), and the stretch/shear energy densities.
/// Per hinge (interior edge): signed dihedral angle and curvature attributed to u and v.
/// Per triangle curvature: the discrete curvature tensor in rest (u,v) coordinates,
///   K_t = Σ_{interior edges e of t} ½ θ_e ‖ē‖ n̄_e n̄_eᵀ / Ā_t   (1/m),
/// (the hinge's integrated curvature θ_e‖ē‖ shared equally by its two triangles; n̄_e the unit
/// rest normal of the edge in uv; cf. Cohen-Steiner & Morvan 2003), whose diagonal gives the
/// curvature along u (K_uu) and along v (K_vv). On a cylinder of radius R meshed on a regular
/// grid this is exactly 1/R along the wrapped direction and 0 along the axis. Per vertex: the
/// rest-area-weighted mean of its triangles' tensors; the reported per-triangle curvature is the
/// mean of its three vertices' values (a one-ring smoothing; the raw tensor is kept too). Bend
/// energy density per triangle: half of each of its hinges' energy ½ B_e κ_e² (Ā1+Ā2) divided by
/// Ā_t, J/m².
///
/// Missing data leaves holes, never wrong values: a triangle with an invalid vertex, a hinge
/// with an invalid vertex, and a triangle curvature that needs such a hinge are NaN; so is the
/// curvature of a triangle on the cloth's border (its border edge has no hinge).
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/cloth_mesh.h"
#include "core/material.h"
#include "sim/strain.h"

namespace drapelab::sim {

struct ClothMaps {
  // Per triangle (M entries; NaN where unknown).
  Eigen::VectorXd strain_u_pct;  ///< (‖w_u‖−1)·100, %
  Eigen::VectorXd strain_v_pct;  ///< (‖w_v‖−1)·100, %
  Eigen::VectorXd shear_deg;     ///< 90° − ∠(w_u, w_v), degrees
  /// Curvature along u / v per triangle, 1/m: the mean of its three vertices' curvatures (below),
  /// which smooths the mesh-diagonal checkerboard that folds at 45° leave in the raw tensor.
  Eigen::VectorXd curvature_u_1_m;
  Eigen::VectorXd curvature_v_1_m;
  /// K_uu, K_vv of each triangle's own curvature tensor, 1/m (NaN on the border).
  Eigen::VectorXd curvature_u_raw_1_m;
  Eigen::VectorXd curvature_v_raw_1_m;
  // Per vertex (N entries; NaN where no valid triangle touches it).
  Eigen::VectorXd vertex_curvature_u_1_m;  ///< 1/m
  Eigen::VectorXd vertex_curvature_v_1_m;  ///< 1/m
  // Per hinge (H entries).
  std::vector<Hinge> hinges;
  Eigen::VectorXd hinge_angle_rad;        ///< signed dihedral angle, rad (NaN if unknown)
  Eigen::VectorXd hinge_curvature_u_1_m;  ///< κ n̄_u², 1/m
  Eigen::VectorXd hinge_curvature_v_1_m;  ///< κ n̄_v², 1/m
  // Energy densities per triangle, J/m² (empty unless a material was given).
  Eigen::VectorXd stretch_energy_J_m2;
  Eigen::VectorXd shear_energy_J_m2;
  Eigen::VectorXd bend_energy_J_m2;

  int num_valid_triangles = 0;  ///< triangles whose strain is known
  /// Triangles with three valid vertices but (nearly) no area in 3D — below 1e-6 of their rest
  /// area, their corners measured at one point or on one line: no strain directions, left
  /// unknown like their hinges.
  int num_collapsed_triangles = 0;
};

/// Computes the maps of `mesh` (ClothMesh::Validate is applied: NaN in a valid vertex or a
/// degenerate rest triangle is an InputError naming `what`). With a material, also the energy
/// densities.
ClothMaps ComputeClothMaps(const ClothMesh& mesh, const std::optional<Material>& material,
                           const std::string& what = "mesh");

/// Summary statistics of one quantity over its finite entries.
struct MapStatistics {
  std::string quantity;  ///< e.g. "strain_u_pct"
  std::string unit;      ///< e.g. "%"
  int count = 0;         ///< finite entries
  double mean = 0, std = 0, min = 0, p05 = 0, p50 = 0, p95 = 0, max = 0;
};
/// Statistics of a per-triangle map weighted equally per entry (NaN skipped; all NaN → count 0
/// and NaN values).
MapStatistics ComputeStatistics(const std::string& quantity, const std::string& unit,
                                const Eigen::VectorXd& values);

/// The rows of stats.csv, in order: strain_u_pct, strain_v_pct, shear_deg, curvature_u_1_m,
/// curvature_v_1_m, then stretch/shear/bend energy densities when present.
std::vector<MapStatistics> ComputeAllStatistics(const ClothMaps& maps);

}  // namespace drapelab::sim
