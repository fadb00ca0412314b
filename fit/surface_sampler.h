#pragma once
/// Evaluation of a deformed cloth surface at given rest (u,v) points: each point is located once
/// in the rest triangle of a mesh that contains it and then reproduced by barycentric
/// interpolation of the triangle's current positions, x(u,v) = Σ_k w_k x_k. This is how the
/// fit compares a simulated equilibrium (possibly on a finer mesh) with a measured grid, and how
/// synthetic measurements are sampled from a simulated drape.
#include <string>
#include <vector>

#include "core/cloth_mesh.h"
#include "core/types.h"

namespace drapelab::fit {

/// Where one rest point lies in the mesh.
struct SurfaceSample {
  int triangle = -1;                        ///< containing rest triangle (−1: outside)
  Eigen::Vector3i vertices = {-1, -1, -1};  ///< its vertex indices
  Vector3d weights = Vector3d::Zero();      ///< barycentric weights, Σ = 1
};

/// Locates rest points in a mesh's rest (uv) triangulation.
class SurfaceSampler {
 public:
  /// `mesh`: rest uv (N×2, m) and triangles; `points_uv_m`: P×2 rest points, m. A point is
  /// accepted when it lies inside a triangle or outside it by at most `tolerance_m` (it is then
  /// clamped onto the triangle); other points get triangle −1.
  SurfaceSampler(const ClothMesh& mesh, const MatrixX2d& points_uv_m, double tolerance_m = 1e-6);

  int num_points() const { return static_cast<int>(samples_.size()); }
  const std::vector<SurfaceSample>& samples() const { return samples_; }
  /// True when point p was located in the mesh.
  bool IsInside(int p) const { return samples_[p].triangle >= 0; }

  /// P×3 positions of the points on the surface with vertex positions xyz_m (N×3, m);
  /// NaN rows for points outside the mesh.
  MatrixX3d Evaluate(const MatrixX3d& xyz_m) const;

 private:
  std::vector<SurfaceSample> samples_;
};

}  // namespace drapelab::fit
