// SurfaceSampler: locating rest points in a (finer) simulation mesh and interpolating positions;
// MakeSyntheticMeasurement: the noise, drops and outliers it promises.
#include "fit/surface_sampler.h"

#include <cmath>

#include <gtest/gtest.h>

#include "core/cloth_mesh.h"
#include "fit/synthetic_measurement.h"

namespace drapelab::fit {
namespace {

/// An affine deformation x = A [u v]ᵀ + b, which barycentric interpolation reproduces exactly.
Vector3d Affine(const Vector2d& uv) {
  Eigen::Matrix<double, 3, 2> a;
  a << 0.9, 0.2, -0.1, 1.1, 0.3, -0.4;
  return a * uv + Vector3d(0.05, -0.2, 1.0);
}

ClothMesh DeformedRectangle(double w, double h, double spacing) {
  ClothMesh mesh = ClothMesh::FromRectangle(w, h, spacing);
  for (int v = 0; v < mesh.num_vertices(); ++v)
    mesh.xyz.row(v) = Affine(mesh.uv.row(v).transpose()).transpose();
  return mesh;
}

TEST(SurfaceSampler, ReproducesAffineDeformationAtGridPointsOfACoarserGrid) {
  const ClothMesh sim = DeformedRectangle(0.40, 0.48, 0.01);
  const ClothMesh grid = ClothMesh::FromGrid(21, 25, 0.02, 0.02);
  const SurfaceSampler sampler(sim, grid.uv);
  const MatrixX3d x = sampler.Evaluate(sim.xyz);
  double max_error = 0.0;
  for (int p = 0; p < grid.num_vertices(); ++p) {
    ASSERT_TRUE(sampler.IsInside(p)) << p;
    EXPECT_NEAR(sampler.samples()[p].weights.sum(), 1.0, 1e-12);
    EXPECT_GE(sampler.samples()[p].weights.minCoeff(), -1e-12);
    max_error =
        std::max(max_error, (x.row(p).transpose() - Affine(grid.uv.row(p).transpose())).norm());
  }
  EXPECT_LT(max_error, 1e-12);
}

TEST(SurfaceSampler, ReproducesAffineDeformationAtArbitraryInteriorPoints) {
  const ClothMesh sim = DeformedRectangle(0.30, 0.20, 0.013);
  MatrixX2d pts(200, 2);
  for (int p = 0; p < 200; ++p)
    pts.row(p) << 0.30 * std::fmod(0.6180339887 * p, 1.0),
        0.20 * std::fmod(0.41421356 * p + 0.1, 1.0);
  const SurfaceSampler sampler(sim, pts);
  const MatrixX3d x = sampler.Evaluate(sim.xyz);
  for (int p = 0; p < 200; ++p) {
    ASSERT_TRUE(sampler.IsInside(p));
    EXPECT_LT((x.row(p).transpose() - Affine(pts.row(p).transpose())).norm(), 1e-12) << p;
  }
}

TEST(SurfaceSampler, RejectsPointsOutsideBeyondToleranceAndClampsWithin) {
  const ClothMesh sim = DeformedRectangle(0.10, 0.10, 0.02);
  MatrixX2d pts(3, 2);
  pts << 0.05, 0.1004, 0.05, 0.13, -0.5, 0.05;
  const SurfaceSampler sampler(sim, pts, 0.001);
  EXPECT_TRUE(sampler.IsInside(0));
  EXPECT_FALSE(sampler.IsInside(1));
  EXPECT_FALSE(sampler.IsInside(2));
  const MatrixX3d x = sampler.Evaluate(sim.xyz);
  EXPECT_LT((x.row(0).transpose() - Affine(Vector2d(0.05, 0.10))).norm(),
            1e-12);  // clamped to the edge
  EXPECT_TRUE(std::isnan(x(1, 0)));
}

TEST(SyntheticMeasurement, AddsTheRequestedNoiseDropsAndOutliers) {
  const ClothMesh sim = DeformedRectangle(0.40, 0.48, 0.01);
  SyntheticMeasurementOptions options;
  options.grid.num_u = 21;
  options.grid.num_v = 25;
  options.noise_m = 1e-3;
  options.drop_fraction = 0.03;
  options.num_outliers = 4;
  options.outlier_offset_m = 0.05;
  options.seed = 7;
  const ClothMesh m = MakeSyntheticMeasurement(sim, options);
  ASSERT_EQ(m.num_vertices(), 525);
  int valid = 0, outliers = 0;
  double sum_sq = 0.0;
  int inliers = 0;
  for (int v = 0; v < m.num_vertices(); ++v) {
    EXPECT_EQ(m.ij(v, 0), v % 21);
    EXPECT_EQ(m.ij(v, 1), v / 21);
    if (!m.valid[v]) continue;
    ++valid;
    const double d = (m.xyz.row(v).transpose() - Affine(m.uv.row(v).transpose())).norm();
    if (d > 0.03) {
      ++outliers;
    } else {
      sum_sq += d * d;
      ++inliers;
    }
  }
  EXPECT_EQ(valid, 525 - 16);  // round(0.03 · 525) = 16 dropped
  EXPECT_EQ(outliers, 4);
  // E‖n‖² = 3σ² for isotropic noise of σ per coordinate.
  EXPECT_NEAR(std::sqrt(sum_sq / inliers), std::sqrt(3.0) * 1e-3, 0.15e-3);
  // Same seed, same mesh.
  const ClothMesh again = MakeSyntheticMeasurement(sim, options);
  EXPECT_EQ((again.xyz - m.xyz).cwiseAbs().maxCoeff(), 0.0);
}

}  // namespace
}  // namespace drapelab::fit
