// The fit's Jacobians (implicit function theorem through DrapeSolver, chain rule through exp and
// the barycentric interpolation) against central finite differences with Ceres' GradientChecker.
#include <cmath>
#include <memory>

#include <ceres/cost_function.h>
#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include "fit/drape_model.h"
#include "fit/residuals.h"
#include "fit_testing.h"

namespace drapelab::fit {
namespace {

using namespace testing_helpers;

/// A small two-corner hang measured on a 9×11 grid (pitch 2 cm), simulated on a 1 cm mesh
/// (the simulation mesh is finer than the measured grid).
FitExperiment SmallHang() {
  sim::Scene scene = Template("two_corner_hang");
  scene.cloth.width_m = 0.16;
  scene.cloth.height_m = 0.20;
  scene.cloth.spacing_m = 0.01;
  scene.pins[0].v_range_m = Vector2d(0.20, 0.20);
  scene.pins[0].offset_m = Vector3d(0.03, 0, 0);
  scene.pins[1].u_range_m = Vector2d(0.16, 0.16);
  scene.pins[1].v_range_m = Vector2d(0.20, 0.20);
  scene.pins[1].offset_m = Vector3d(-0.03, 0, 0);
  Material truth = scene.material;
  Material initial = truth;
  initial.shear_N_m = 30.0;
  initial.bend_u_Nm = 2e-5;
  initial.bend_v_Nm = 5e-6;
  return MakeExperiment(scene, truth, initial, Grid(9, 11, 0.02), Clean(), "small two-corner hang");
}

double MaxJacobianError(const FitExperiment& ex, const std::vector<MaterialParameter>& params,
                        bool gravity, std::vector<double> log_params, Eigen::Vector2d angles,
                        double* max_entry) {
  std::vector<DrapeModel> models;
  models.emplace_back(ex);
  ResidualEvaluator evaluator(&models, params, ex.scene.material, gravity);
  const auto cost = NewExperimentResidual(&evaluator, 0);
  ceres::NumericDiffOptions fd;
  fd.relative_step_size = 1e-4;
  const std::vector<const ceres::Manifold*>* no_manifolds = nullptr;
  ceres::GradientChecker checker(cost.get(), no_manifolds, fd);
  std::vector<double*> blocks = {log_params.data()};
  if (gravity) blocks.push_back(angles.data());
  ceres::GradientChecker::ProbeResults results;
  const bool probed = checker.Probe(blocks.data(), 1e300, &results);  // tolerance applied below
  EXPECT_TRUE(probed || results.return_value) << results.error_log;
  double max_error = 0.0;
  *max_entry = 0.0;
  for (size_t b = 0; b < results.jacobians.size(); ++b) {
    max_error = std::max(
        max_error, (results.jacobians[b] - results.numeric_jacobians[b]).cwiseAbs().maxCoeff());
    *max_entry = std::max(*max_entry, results.numeric_jacobians[b].cwiseAbs().maxCoeff());
  }
  return max_error;
}

TEST(FitJacobian, MaterialJacobianMatchesFiniteDifferencesOnAFinerSimulationMesh) {
  const FitExperiment ex = SmallHang();
  const std::vector<MaterialParameter> params = {
      MaterialParameter::kShear, MaterialParameter::kBendU, MaterialParameter::kBendV,
      MaterialParameter::kStretchU};
  std::vector<double> p;
  for (MaterialParameter q : params) p.push_back(std::log(Get(ex.scene.material, q)));
  double max_entry = 0.0;
  const double error = MaxJacobianError(ex, params, false, p, Eigen::Vector2d::Zero(), &max_entry);
  EXPECT_GT(max_entry, 1e-5);  // the drape does respond (m per unit log parameter)
  EXPECT_LT(error, 1e-4 * max_entry)
      << "max |J − J_fd| = " << error << " m, max |J| = " << max_entry;
}

TEST(FitJacobian, StereoNoiseModelWeightsResidualsAndJacobianAlike) {
  FitExperiment ex = SmallHang();
  ex.camera_center_m = Vector3d(0.05, 0.1, -1.0);  // a camera 1 m in front
  ex.across_over_along_noise = 0.25;
  const std::vector<MaterialParameter> params = {MaterialParameter::kShear,
                                                 MaterialParameter::kBendU};
  std::vector<double> p;
  for (MaterialParameter q : params) p.push_back(std::log(Get(ex.scene.material, q)));
  double max_entry = 0.0;
  const double error = MaxJacobianError(ex, params, false, p, Eigen::Vector2d::Zero(), &max_entry);
  EXPECT_GT(max_entry, 1e-5);
  EXPECT_LT(error, 1e-4 * max_entry)
      << "max |J − J_fd| = " << error << " m, max |J| = " << max_entry;
  // The weight keeps components across the line of sight and scales the one along it.
  const DrapeModel model(ex);
  const Matrix3d& w = model.measurement_weights()[0];
  const Vector3d ray = (model.measured_xyz().row(0).transpose() - *ex.camera_center_m).normalized();
  EXPECT_NEAR((w * ray).norm(), 0.25, 1e-12);
  EXPECT_NEAR((w * ray.cross(Vector3d::UnitX()).normalized()).norm(), 1.0, 1e-12);
}

TEST(DrapeModel, InitialStateIgnoresGrossOutliersAndFillsDroppedVertices) {
  // 3 % dropped and 3 outliers of 3 cm: the outliers are found by their edge lengths and the
  // initial state lies within a few noise levels of the true drape everywhere.
  sim::Scene scene = Template("two_corner_hang");
  const sim::DrapeResult truth = sim::SolveDrape(scene);
  ASSERT_TRUE(truth.summary.IsSolutionUsable());
  const FitExperiment ex = MakeExperiment(scene, scene.material, scene.material, Grid(21, 25, 0.02),
                                          Corrupted(12), "two-corner hang");
  const DrapeModel model(ex);
  EXPECT_EQ(model.num_initial_outliers(), 3);
  const MatrixX3d& initial = model.problem().mesh.xyz;
  double max_error = 0.0;
  for (Eigen::Index v = 0; v < initial.rows(); ++v)
    max_error = std::max(max_error, (initial.row(v) - truth.mesh.xyz.row(v)).norm());
  EXPECT_LT(max_error, 0.006) << "m";  // 1 mm noise per coordinate: ~5σ of a 3D error
}

TEST(DrapeModel, BranchTrackingReturnsToTheMeasuredFoldAfterAJump) {
  // Clean measurement of the two-corner hang: at shear 45 N/m (truth 50) the drape warm-started
  // from the truth jumps to another fold (1.7 mm rms off the measurement). Back at 50 N/m the
  // warm start would follow that fold (1.6 mm); branch tracking compares with the solve from the
  // measured surface and returns to the measured drape.
  sim::Scene scene = Template("two_corner_hang");
  const Material truth = scene.material;
  const FitExperiment ex =
      MakeExperiment(scene, truth, truth, Grid(21, 25, 0.02), Clean(), "two-corner hang");
  DrapeModel model(ex);
  auto rms = [&model] {
    const MatrixX3d r = model.SimulatedAtMeasurements() - model.measured_xyz();
    return std::sqrt(r.squaredNorm() / r.rows());
  };
  ASSERT_TRUE(model.Solve(truth, scene.gravity_m_s2).IsSolutionUsable());
  EXPECT_LT(rms(), 1e-6);
  Material other = truth;
  other.shear_N_m = 45.0;
  ASSERT_TRUE(model.Solve(other, scene.gravity_m_s2).IsSolutionUsable());
  EXPECT_GE(model.num_branch_jumps(), 1);
  EXPECT_GT(rms(), 1e-3);  // another fold: no equilibrium near the measured one at 45 N/m
  ASSERT_TRUE(model.Solve(truth, scene.gravity_m_s2).IsSolutionUsable());
  EXPECT_GE(model.num_branch_switches(), 1);
  EXPECT_LT(rms(), 1e-5) << "m";
}

TEST(FitJacobian, GravityDirectionJacobianMatchesFiniteDifferences) {
  const FitExperiment ex = SmallHang();
  const std::vector<MaterialParameter> params = {MaterialParameter::kBendU};
  std::vector<double> p = {std::log(ex.scene.material.bend_u_Nm)};
  double max_entry = 0.0;
  const double error =
      MaxJacobianError(ex, params, true, p, Eigen::Vector2d(0.05, -0.03), &max_entry);
  EXPECT_GT(max_entry, 1e-3);
  EXPECT_LT(error, 1e-4 * max_entry)
      << "max |J − J_fd| = " << error << " m, max |J| = " << max_entry;
}

TEST(RotatedGravity, KeepsMagnitudeAndItsDerivativeMatchesFiniteDifferences) {
  const Vector3d g0(0.3, 9.7, -0.5);
  Eigen::Matrix<double, 3, 2> d;
  const Vector3d g = RotatedGravity(g0, 0.2, -0.1, &d);
  EXPECT_NEAR(g.norm(), g0.norm(), 1e-12);
  EXPECT_LT((RotatedGravity(g0, 0, 0) - g0).norm(), 1e-12);
  const double h = 1e-6;
  const Vector3d da =
      (RotatedGravity(g0, 0.2 + h, -0.1) - RotatedGravity(g0, 0.2 - h, -0.1)) / (2 * h);
  const Vector3d db =
      (RotatedGravity(g0, 0.2, -0.1 + h) - RotatedGravity(g0, 0.2, -0.1 - h)) / (2 * h);
  EXPECT_LT((da - d.col(0)).norm(), 1e-7);
  EXPECT_LT((db - d.col(1)).norm(), 1e-7);
}

TEST(DrapeModel, PinsOnAFinerMeshAreHeldAtTheMeasuredCorners) {
  const FitExperiment ex = SmallHang();
  DrapeModelOptions options;
  options.pin_placement = PinPlacement::kMeasuredPerVertex;
  const DrapeModel model(ex, options);
  ASSERT_EQ(model.problem().pinned_vertices.size(), 2u);
  // Corners (0, 24)→(0,10) and (8,10) of the 9×11 grid.
  const Vector3d left = ex.measured.xyz.row(0 + 9 * 10).transpose();
  const Vector3d right = ex.measured.xyz.row(8 + 9 * 10).transpose();
  const MatrixX3d& held = model.problem().pinned_xyz_m;
  const double d =
      std::min((held.row(0).transpose() - left).norm() + (held.row(1).transpose() - right).norm(),
               (held.row(0).transpose() - right).norm() + (held.row(1).transpose() - left).norm());
  EXPECT_LT(d, 1e-12);
  // Every measured vertex except the two pinned corners is a residual.
  EXPECT_EQ(model.num_measurements(), 99 - 2);
}

}  // namespace
}  // namespace drapelab::fit
