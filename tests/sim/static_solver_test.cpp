// Static drape validation: uniform stretch, the large-deflection cantilever against the elastica,
// pins, obstacles, and the implicit-function derivatives the fit uses.
#include "sim/static_solver.h"

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "sim/elastica.h"
#include "sim/scene.h"

namespace drapelab::sim {
namespace {

Scene StripScene(double length_m, double width_m, double spacing_m, bool along_u) {
  Scene s;
  s.cloth.width_m = along_u ? length_m : width_m;
  s.cloth.height_m = along_u ? width_m : length_m;
  s.cloth.spacing_m = spacing_m;
  s.gravity_m_s2 = Vector3d(0, 0, -9.81);
  s.obstacles.clear();
  return s;
}

TEST(Elastica, SmallLoadMatchesLinearBeamTheory) {
  // δ/L = λ/8 for a uniformly loaded cantilever; the next term is O(λ³).
  const ElasticaSolution s = SolveCantileverElastica(0.01);
  EXPECT_NEAR(s.tip.y() / (0.01 / 8), 1.0, 1e-4);
  EXPECT_NEAR(s.tip_angle_rad / (0.01 / 6), 1.0, 1e-4);  // θ(L) = λ/6
}

struct StretchCase {
  bool along_u;
};

class UniformStretch : public ::testing::TestWithParam<bool> {};

TEST_P(UniformStretch, StrainIsForceOverStiffnessTimesWidth) {
  const bool along_u = GetParam();
  const double length = 0.2, width = 0.05, h = 0.01, force = 3.0;
  Scene scene = StripScene(length, width, h, along_u);
  scene.gravity_m_s2.setZero();
  scene.material.stretch_u_N_m = 2000;
  scene.material.stretch_v_N_m = 800;
  PinSpec clamp;
  (along_u ? clamp.u_range_m : clamp.v_range_m) = Vector2d(0, 0);
  scene.pins = {clamp};
  DrapeProblem problem = BuildDrapeProblem(scene);
  // Consistent nodal loads on the far edge: F·h/width per vertex, half at the two corners.
  const int n = problem.mesh.num_vertices();
  problem.external_force_N.setZero(n, 3);
  const int axis = along_u ? 0 : 1;
  int loaded = 0;
  for (int v = 0; v < n; ++v) {
    if (std::abs(problem.mesh.uv(v, axis) - length) > 1e-9) continue;
    const double across = problem.mesh.uv(v, 1 - axis);
    const bool corner = std::abs(across) < 1e-9 || std::abs(across - width) < 1e-9;
    problem.external_force_N(v, axis) = force * h / width * (corner ? 0.5 : 1.0);
    ++loaded;
  }
  ASSERT_EQ(loaded, 6);
  StaticSolverOptions options;
  options.gradient_tolerance_N = 1e-10;
  const DrapeResult r = SolveDrape(problem, options);
  ASSERT_TRUE(r.summary.IsSolutionUsable()) << r.summary.BriefReport();
  const double k = along_u ? scene.material.stretch_u_N_m : scene.material.stretch_v_N_m;
  const double expected = force / (k * width);
  for (int v = 0; v < n; ++v) {
    if (std::abs(problem.mesh.uv(v, axis) - length) > 1e-9) continue;
    const double strain = (r.mesh.xyz(v, axis) - length) / length;
    EXPECT_NEAR(strain / expected, 1.0, 0.005) << "vertex " << v;
  }
}
INSTANTIATE_TEST_SUITE_P(AlongUAndV, UniformStretch, ::testing::Bool());

/// Tip of a clamped strip vs the elastica; returns the tip position (horizontal, downward), m.
struct CantileverResult {
  Vector2d tip_m;
  Vector2d expected_m;
  double overhang_m;
  double chord_deg;
};

CantileverResult RunCantilever(bool along_u, double lambda, double spacing) {
  // Two rows of vertices (u ≤ spacing) are held flat. Each hinge carries the curvature of its
  // dual strip, half a spacing either side, so the first free hinge (at u = spacing) bends the
  // beam from u = spacing/2: that is the clamp line of the discrete strip, and the overhang is
  // measured from it.
  const double length = 0.15 + spacing, width = 0.02;
  const double clamp = 0.5 * spacing, overhang = length - clamp;
  Scene scene = StripScene(length, width, spacing, along_u);
  scene.material.density_kg_m2 = 0.2;
  const double B = scene.material.density_kg_m2 * 9.81 * std::pow(overhang, 3) / lambda;
  // The other direction is much stiffer so that only the tested rigidity matters.
  scene.material.bend_u_Nm = along_u ? B : 100 * B;
  scene.material.bend_v_Nm = along_u ? 100 * B : B;
  PinSpec held;
  (along_u ? held.u_range_m : held.v_range_m) = Vector2d(0, spacing);
  scene.pins = {held};
  const DrapeProblem problem = BuildDrapeProblem(scene);
  StaticSolverOptions options;
  options.gradient_tolerance_N = 1e-10;
  options.max_iterations = 500;
  const DrapeResult r = SolveDrape(problem, options);
  EXPECT_TRUE(r.summary.IsSolutionUsable()) << r.summary.BriefReport();
  const int axis = along_u ? 0 : 1;
  Vector2d tip = Vector2d::Zero();
  int count = 0;
  for (int v = 0; v < problem.mesh.num_vertices(); ++v) {
    if (std::abs(problem.mesh.uv(v, axis) - length) > 1e-9) continue;
    tip += Vector2d(r.mesh.xyz(v, axis) - clamp, -r.mesh.xyz(v, 2));
    ++count;
  }
  tip /= count;
  const ElasticaSolution e = SolveCantileverElastica(lambda);
  return {tip, e.tip * overhang, overhang, e.chord_angle_rad * 180 / std::numbers::pi};
}

class Cantilever : public ::testing::TestWithParam<std::tuple<bool, double>> {};

TEST_P(Cantilever, TipMatchesElasticaWithinTwoPercentOfOverhang) {
  const auto [along_u, lambda] = GetParam();
  const CantileverResult r = RunCantilever(along_u, lambda, 0.005);
  const double error = (r.tip_m - r.expected_m).norm() / r.overhang_m;
  RecordProperty("tip_error_fraction_of_overhang", std::to_string(error));
  std::printf(
      "cantilever %s λ=%.1f chord %.1f°: tip (%.4f, %.4f) m vs elastica (%.4f, %.4f) m, error "
      "%.3f%% of overhang\n",
      along_u ? "u" : "v", lambda, r.chord_deg, r.tip_m.x(), r.tip_m.y(), r.expected_m.x(),
      r.expected_m.y(), 100 * error);
  EXPECT_LT(error, 0.02);
}
INSTANTIATE_TEST_SUITE_P(ChordAngles20To70, Cantilever,
                         ::testing::Combine(::testing::Bool(), ::testing::Values(3.0, 10.0, 40.0)));

TEST(Cantilever, TwoResolutionsAgreeWithinOnePercent) {
  const CantileverResult coarse = RunCantilever(true, 10.0, 0.005);
  const CantileverResult fine = RunCantilever(true, 10.0, 0.0025);
  // Same λ = ρgL³/B, so the same dimensionless problem: compare tips in units of the overhang.
  const double diff = (coarse.tip_m / coarse.overhang_m - fine.tip_m / fine.overhang_m).norm();
  std::printf("cantilever λ=10: spacing 5 mm vs 2.5 mm tips differ by %.3f%% of the overhang\n",
              100 * diff);
  EXPECT_LT(diff, 0.01);
}

Scene SmallHang() {
  Scene s;
  s.cloth.width_m = 0.1;
  s.cloth.height_m = 0.1;
  s.cloth.spacing_m = 0.02;
  s.material.stretch_u_N_m = 30;
  s.material.stretch_v_N_m = 20;
  s.material.shear_N_m = 3;
  s.material.bend_u_Nm = 2e-5;
  s.material.bend_v_Nm = 1e-5;
  PinSpec left, right;
  left.u_range_m = Vector2d(0, 0);
  left.v_range_m = Vector2d(0.1, 0.1);
  right.u_range_m = Vector2d(0.1, 0.1);
  right.v_range_m = Vector2d(0.1, 0.1);
  PinSpec corner;  // a third corner pulled out of the plane: the drape bends and twists
  corner.u_range_m = Vector2d(0, 0);
  corner.v_range_m = Vector2d(0, 0);
  corner.offset_m = Vector3d(0.02, 0.01, 0.03);
  s.pins = {left, right, corner};
  return s;
}

TEST(DrapeSolver, ReportsProgressAfterEveryIteration) {
  const DrapeProblem problem = BuildDrapeProblem(SmallHang());
  StaticSolverOptions options;
  std::vector<double> energies, gradients;
  int last = 0;
  options.progress = [&](int iteration, double energy_J, double max_gradient_N) {
    EXPECT_EQ(iteration, last + 1);
    last = iteration;
    energies.push_back(energy_J);
    gradients.push_back(max_gradient_N);
  };
  DrapeSolver solver(problem, options);
  const StaticSolverSummary s = solver.Solve(problem.material, problem.mesh.xyz);
  ASSERT_TRUE(s.IsSolutionUsable()) << s.BriefReport();
  ASSERT_EQ(static_cast<int>(energies.size()), s.iterations);
  for (size_t k = 1; k < energies.size(); ++k) EXPECT_LE(energies[k], energies[k - 1]);  // Armijo
  EXPECT_NEAR(gradients.back(), s.final_gradient_norm_N, 1e-6 * (1 + s.final_gradient_norm_N));
}

// A Newton step that vanishes while force is left is a stall, not convergence: with a step
// tolerance of 10 % of the cloth's size the first steps stop the solve, far from equilibrium.
// It used to be reported converged ("step tolerance reached"; a cloth without stretch stiffness
// stopped so at max |gradient| 80510 N). Near the gradient tolerance it still converges.
TEST(DrapeSolver, AVanishingStepWithForceLeftIsNotConvergence) {
  const DrapeProblem problem = BuildDrapeProblem(SmallHang());
  StaticSolverOptions options;
  options.relative_step_tolerance = 0.1;
  const DrapeResult stalled = SolveDrape(problem, options);
  EXPECT_FALSE(stalled.summary.IsSolutionUsable()) << stalled.summary.BriefReport();
  EXPECT_GT(stalled.summary.final_gradient_norm_N, 1e3 * options.gradient_tolerance_N);
  EXPECT_NE(stalled.summary.message.find("stalled"), std::string::npos) << stalled.summary.message;
  // The default tolerances reach the gradient tolerance itself.
  const DrapeResult converged = SolveDrape(problem);
  ASSERT_TRUE(converged.summary.IsSolutionUsable()) << converged.summary.BriefReport();
  EXPECT_LE(converged.summary.final_gradient_norm_N, StaticSolverOptions().gradient_tolerance_N);
}

TEST(DrapeSolver, EquilibriumDerivativeMatchesFiniteDifferences) {
  const DrapeProblem problem = BuildDrapeProblem(SmallHang());
  StaticSolverOptions options;
  options.gradient_tolerance_N = 1e-13;
  DrapeSolver solver(problem, options);
  const StaticSolverSummary base = solver.Solve(problem.material, problem.mesh.xyz);
  ASSERT_TRUE(base.IsSolutionUsable()) << base.BriefReport();
  const MatrixX3d x0 = solver.xyz();
  for (MaterialParameter p : {MaterialParameter::kStretchU, MaterialParameter::kShear,
                              MaterialParameter::kBendU, MaterialParameter::kBendV}) {
    solver.Solve(problem.material, x0);
    const Eigen::VectorXd analytic = solver.EquilibriumDerivative(p);
    const double theta = Get(problem.material, p), eps = 1e-4 * theta;
    Eigen::VectorXd side[2];
    for (int k = 0; k < 2; ++k) {
      Material m = problem.material;
      Set(m, p, theta + (k == 0 ? eps : -eps));
      ASSERT_TRUE(solver.Solve(m, x0).IsSolutionUsable());
      side[k].resize(solver.num_free_dofs());
      for (int v : solver.free_vertices()) {
        for (int a = 0; a < 3; ++a) side[k][solver.FreeDofIndex(v, a)] = solver.xyz()(v, a);
      }
    }
    const Eigen::VectorXd fd = (side[0] - side[1]) / (2 * eps);
    const double rel = (analytic - fd).norm() / fd.norm();
    std::printf("dx*/d%s: |FD| = %.3g, relative mismatch %.2e\n", std::string(ToString(p)).c_str(),
                fd.norm(), rel);
    EXPECT_LT(rel, 1e-4) << ToString(p);
  }
}

TEST(DrapeSolver, ParameterGradientDerivativeIsGradientPerUnitStiffness) {
  // ∂(∇E)/∂θ at a fixed state equals the FD of the free-DOF gradient in θ (E linear in θ).
  const DrapeProblem problem = BuildDrapeProblem(SmallHang());
  DrapeSolver solver(problem);
  ASSERT_TRUE(solver.Solve(problem.material, problem.mesh.xyz).IsSolutionUsable());
  // At equilibrium ∇E(θ) = 0, so Σ_θ θ ∂(∇E)/∂θ = −(gravity + contact force) on the free DOFs.
  Eigen::VectorXd elastic = Eigen::VectorXd::Zero(solver.num_free_dofs());
  for (int k = 0; k < kNumMaterialParameters; ++k) {
    const auto p = static_cast<MaterialParameter>(k);
    elastic += Get(problem.material, p) * solver.ParameterGradientDerivative(p);
  }
  Eigen::VectorXd weight = Eigen::VectorXd::Zero(solver.num_free_dofs());
  MatrixX3d areas = MatrixX3d::Zero(problem.mesh.num_vertices(), 3);
  for (int t = 0; t < problem.mesh.num_triangles(); ++t) {
    for (int c = 0; c < 3; ++c)
      areas(problem.mesh.triangles(t, c), 0) += problem.mesh.RestArea(t) / 3;
  }
  for (int v : solver.free_vertices()) {
    for (int a = 0; a < 3; ++a) {
      weight[solver.FreeDofIndex(v, a)] =
          problem.material.density_kg_m2 * areas(v, 0) * problem.gravity_m_s2[a];
    }
  }
  EXPECT_LT((elastic - weight).norm(), 1e-6 * weight.norm());
}

class ObstacleContact : public ::testing::TestWithParam<ObstacleType> {};

TEST_P(ObstacleContact, ClothRestsOnTheObstacleWithinOneMillimetre) {
  // A 0.3 m square pinned at its corners at z = 0, pushed up 3 cm in the middle by the obstacle.
  Scene s;
  s.cloth.width_m = s.cloth.height_m = 0.3;
  s.cloth.spacing_m = 0.015;
  s.gravity_m_s2 = Vector3d(0, 0, -9.81);
  for (double u : {0.0, 0.3}) {
    for (double v : {0.0, 0.3}) {
      PinSpec pin;
      pin.u_range_m = Vector2d(u, u);
      pin.v_range_m = Vector2d(v, v);
      s.pins.push_back(pin);
    }
  }
  s.material.stretch_u_N_m = s.material.stretch_v_N_m = 50;  // soft enough to wrap the obstacle
  s.material.shear_N_m = 5;
  Obstacle o;
  o.type = GetParam();
  const Vector3d c(0.15, 0.15, 0.0);
  switch (o.type) {
    case ObstacleType::kSphere:
      o.center_m = c + Vector3d(0, 0, -0.05), o.radius_m = 0.08;
      break;
    case ObstacleType::kBox:
      o.min_m = c + Vector3d(-0.05, -0.05, -0.2), o.max_m = c + Vector3d(0.05, 0.05, 0.03);
      break;
    case ObstacleType::kDisk:
      o.center_m = c + Vector3d(0, 0, 0.03), o.normal = Vector3d::UnitZ(), o.radius_m = 0.06,
      o.thickness_m = 0.1;
      break;
    case ObstacleType::kPlane:
      o.point_m = c + Vector3d(0, 0, 0.03), o.normal = Vector3d::UnitZ();
      break;
  }
  s.obstacles = {o};
  if (o.type == ObstacleType::kPlane) {
    // A plane above the pins would hold the whole cloth: lower the pins onto it instead.
    for (PinSpec& pin : s.pins) pin.offset_m = Vector3d(0, 0, 0.03);
    s.gravity_m_s2 = Vector3d(0, 0, -9.81);
  }
  const DrapeProblem problem = BuildDrapeProblem(s);
  StaticSolverOptions options;
  options.max_iterations = 400;
  const DrapeResult r = SolveDrape(problem, options);
  ASSERT_TRUE(r.summary.IsSolutionUsable()) << r.summary.BriefReport();
  std::printf("%s: %d Newton iterations, max penetration %.4f mm, highest vertex z = %.2f mm\n",
              ToString(o.type).c_str(), r.summary.iterations, 1e3 * r.summary.max_penetration_m,
              1e3 * r.mesh.xyz.col(2).maxCoeff());
  EXPECT_GT(r.summary.max_penetration_m, 0.0);  // the obstacle carries the cloth
  EXPECT_LE(r.summary.max_penetration_m, 1e-3);
  EXPECT_GT(r.mesh.xyz.col(2).maxCoeff(), 0.029);
}
INSTANTIATE_TEST_SUITE_P(EveryType, ObstacleContact,
                         ::testing::Values(ObstacleType::kPlane, ObstacleType::kSphere,
                                           ObstacleType::kBox, ObstacleType::kDisk),
                         [](const auto& info) { return ToString(info.param); });

}  // namespace
}  // namespace drapelab::sim
