// Implicit Euler on a 100×100 sheet at dt = 1/30 s: no blow-up, bounded energy (slow: ~10 s).
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "sim/dynamics.h"
#include "sim/scene.h"
#include "sim/static_solver.h"
#include "testing/sim_scenes.h"

namespace drapelab::sim {
namespace {

/// 45 steps of the tilted 100×100 sheet with `options`: asserts bounded energy and no blow-up.
void ExpectStableOnAHundredByHundredSheet(const DynamicsOptions& options, const std::string& name) {
  Scene scene = testing::TwoCornerHang(0.99, 0.01);  // 100 × 100 vertices
  // Tilt the sheet so that it swings out of plane, the hard case.
  scene.placement.v_axis = Vector3d(0, 1, 1).normalized();
  const DrapeProblem problem = BuildDrapeProblem(scene);
  ASSERT_EQ(problem.mesh.num_vertices(), 100 * 100);
  ImplicitEulerIntegrator integrator(problem, options);
  const double e0 = integrator.PotentialEnergy_J();  // at rest: kinetic 0
  double max_total = e0;
  double max_speed = 0.0;
  for (int step = 0; step < 45; ++step) {
    const StepSummary s = integrator.Step();
    ASSERT_TRUE(integrator.xyz().allFinite()) << "step " << step;
    max_total = std::max(max_total, s.kinetic_energy_J + s.potential_energy_J);
    max_speed = std::max(max_speed, integrator.velocity_m_s().rowwise().norm().maxCoeff());
  }
  std::printf(
      "%s 100x100 at dt=1/30 s: total energy start %.4g J, max %.4g J, end %.4g J; max speed %.2f "
      "m/s\n",
      name.c_str(), e0, max_total, integrator.KineticEnergy_J() + integrator.PotentialEnergy_J(),
      max_speed);
  // Backward Euler with damping dissipates: the mechanical energy never exceeds its start.
  EXPECT_LE(max_total, e0 + 1e-9 * std::abs(e0) + 1e-9);
  // No blow-up: nothing moves faster than free fall over the simulated time (g t).
  EXPECT_LT(max_speed, 9.81 * integrator.time_s());
}

class StableAtThirtyHertz : public ::testing::TestWithParam<LinearSolverType> {};

TEST_P(StableAtThirtyHertz, OnAHundredByHundredSheet) {
  DynamicsOptions options;
  options.time_step_s = 1.0 / 30.0;
  options.linear_solver = GetParam();  // CHOLMOD exact step
  options.inexact_step = false;
  ExpectStableOnAHundredByHundredSheet(options, ToString(GetParam()));
}

TEST(StableAtThirtyHertzMultigrid, OnAHundredByHundredSheet) {
  DynamicsOptions options;
  options.time_step_s = 1.0 / 30.0;
  options.inexact_step = false;
  options.multigrid_pcg = true;  // multigrid PCG to 1e-8 (CHOLMOD only where it fails)
  ExpectStableOnAHundredByHundredSheet(options, "multigrid pcg");
}

TEST(StableAtThirtyHertzInexactStep, OnAHundredByHundredSheet) {
  DynamicsOptions options;
  options.time_step_s = 1.0 / 30.0;
  options.inexact_step = true;  // multigrid PCG to η = 0.1 of the local error (dynamics.h)
  ExpectStableOnAHundredByHundredSheet(options, "inexact step");
}

INSTANTIATE_TEST_SUITE_P(Solvers, StableAtThirtyHertz,
                         ::testing::Values(LinearSolverType::kCholmod),
                         [](const auto& info) { return ToString(info.param); });

}  // namespace
}  // namespace drapelab::sim
