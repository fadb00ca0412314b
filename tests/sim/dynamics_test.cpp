// Implicit Euler: agreement with the static solver, stability at dt = 1/30 s, energy behaviour.
#include "sim/dynamics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include <gtest/gtest.h>

#include "sim/scene.h"
#include "sim/static_solver.h"
#include "testing/sim_scenes.h"

namespace drapelab::sim {
namespace {

double MaxDistance(const MatrixX3d& a, const MatrixX3d& b) {
  return (a - b).rowwise().norm().maxCoeff();
}

/// The 40×40 sheet leaned out of the vertical and released: it swings out of plane (the hard
/// case for iterative solvers).
DrapeProblem SwingingSheet() {
  Scene scene = testing::TwoCornerHang(0.39, 0.01);
  scene.placement.v_axis = Vector3d(0, 1, 0.2).normalized();
  return BuildDrapeProblem(scene);
}

/// `steps` steps of `problem` with `reference` and `other` side by side.
struct Comparison {
  double e0 = 0.0;              ///< other's initial total energy, J
  double max_total = 0.0;       ///< other's largest total energy, J
  double max_difference = 0.0;  ///< largest vertex distance between the two, m
  double max_travel = 0.0;      ///< reference's largest vertex displacement, m
  int fallbacks = 0;            ///< other's CHOLMOD factorizations
  int iterations = 0;           ///< other's PCG iterations
};
Comparison CompareTrajectories(const DrapeProblem& problem, const DynamicsOptions& reference,
                               const DynamicsOptions& other, int steps) {
  ImplicitEulerIntegrator a(problem, reference), b(problem, other);
  Comparison c;
  c.e0 = c.max_total = b.PotentialEnergy_J();
  for (int step = 0; step < steps; ++step) {
    a.Step();
    const StepSummary s = b.Step();
    c.fallbacks += s.numeric_factorizations;
    c.iterations += s.linear_iterations;
    c.max_total = std::max(c.max_total, s.kinetic_energy_J + s.potential_energy_J);
    c.max_difference = std::max(c.max_difference, MaxDistance(a.xyz(), b.xyz()));
    c.max_travel = std::max(c.max_travel, MaxDistance(a.xyz(), problem.mesh.xyz));
  }
  return c;
}

TEST(Dynamics, LongDampedDynamicsReachesTheStaticEquilibrium) {
  Scene scene = testing::TwoCornerHang(0.3, 0.015);
  // A soft knit, so that the sheet sags well out of its rest shape.
  scene.material.stretch_u_N_m = scene.material.stretch_v_N_m = 20.0;
  scene.material.shear_N_m = 2.0;
  const DrapeProblem problem = BuildDrapeProblem(scene);
  StaticSolverOptions static_options;
  static_options.gradient_tolerance_N = 1e-10;
  const DrapeResult equilibrium = SolveDrape(problem, static_options);
  ASSERT_TRUE(equilibrium.summary.IsSolutionUsable()) << equilibrium.summary.BriefReport();
  const double sag = MaxDistance(equilibrium.mesh.xyz, problem.mesh.xyz);
  ASSERT_GT(sag, 0.005);  // the sheet moves visibly

  DynamicsOptions options;
  options.time_step_s = 1.0 / 30.0;
  options.damping_mass_1_s = 2.0;
  options.cg_relative_tolerance = 1e-8;
  options.inexact_step = false;  // the exact step with factorization reuse
  options.reuse_factorization = true;
  ImplicitEulerIntegrator integrator(problem, options);
  double distance = 0.0;
  int factorizations = 0, pcg_iterations = 0;
  for (int step = 0; step < 300; ++step) {
    const StepSummary summary = integrator.Step();
    factorizations += summary.numeric_factorizations;
    if (summary.numeric_factorizations == 0) pcg_iterations += summary.linear_iterations;
  }
  std::printf(
      "factorization reuse: %d numeric factorizations in 300 steps, %d PCG iterations on reused "
      "ones\n",
      factorizations, pcg_iterations);
  distance = MaxDistance(integrator.xyz(), equilibrium.mesh.xyz);
  std::printf(
      "two-corner hang: static sag %.2f mm, dynamics after %.0f s differs by %.3g mm (max over "
      "vertices)\n",
      1e3 * sag, integrator.time_s(), 1e3 * distance);
  EXPECT_LT(distance, 1e-4);  // 0.1 mm
  // reuse_factorization: as the sheet settles the old Cholesky factor preconditions PCG
  // to the tight tolerance, so most steps need no factorization (measured 8 in 300 steps).
  EXPECT_LT(factorizations, 100);
  EXPECT_LT(integrator.KineticEnergy_J(), 1e-10);
}

TEST(Dynamics, MultigridPcgFollowsTheCholmodTrajectory) {
  // The swinging sheet, 1 s at 30 Hz with the direct solve and with multigrid PCG.
  DynamicsOptions direct;
  direct.inexact_step = false;  // the exact CHOLMOD step
  DynamicsOptions multigrid = direct;
  multigrid.multigrid_pcg = true;  // relative residual 1e-8
  const Comparison c = CompareTrajectories(SwingingSheet(), direct, multigrid, 30);
  std::printf(
      "multigrid PCG vs CHOLMOD, 40x40, 30 steps: max position difference %.3g mm (sheet moved "
      "up to %.1f mm), %.1f PCG iterations/step, %d CHOLMOD fallbacks\n",
      1e3 * c.max_difference, 1e3 * c.max_travel, c.iterations / 30.0, c.fallbacks);
  ASSERT_GT(c.max_travel, 0.05);      // it really swings (> 5 cm)
  EXPECT_LT(c.max_difference, 1e-8);  // 10 nm over the whole second (measured 2.6e-10 m)
  EXPECT_EQ(c.fallbacks, 0);          // every step solved by PCG
  EXPECT_LE(c.max_total, c.e0 + 1e-9 * std::abs(c.e0) + 1e-9);  // dissipative, as the direct step
}

/// ‖a − b‖_M over the vertices (N×3 each, masses in kg), kg^½·(units of a).
double MassNorm(const MatrixX3d& a, const MatrixX3d& b, const Eigen::VectorXd& mass) {
  return std::sqrt(
      ((a - b).rowwise().squaredNorm().transpose().array() * mass.transpose().array()).sum());
}

TEST(Dynamics, InexactStepErrorIsAFractionOfBackwardEulersLocalError) {
  // The 40×40 sheet swinging out of plane (as above). At every step the inexact integrator
  // restarts from the exact one's state, both take one step, and the difference (the inexact
  // solve's error) is compared with backward Euler's local error ½ h ‖Δv‖_M: inexact_step
  // promises at most inexact_fraction of it.
  const DrapeProblem problem = SwingingSheet();
  DynamicsOptions exact;
  exact.inexact_step = false;
  DynamicsOptions inexact = exact;
  inexact.inexact_step = true;
  ASSERT_EQ(inexact.inexact_preconditioner, DynamicsOptions::StepPreconditioner::kMultigrid);
  ImplicitEulerIntegrator a(problem, exact), b(problem, inexact);
  const Eigen::VectorXd& mass = a.lumped_mass_kg();
  const double h = exact.time_step_s;
  double worst = 0.0, travel = 0.0;
  int fallbacks = 0, iterations = 0;
  for (int step = 0; step < 30; ++step) {
    const MatrixX3d v_n = a.velocity_m_s();
    b.SetState(a.xyz(), v_n);
    a.Step();
    const StepSummary s = b.Step();
    fallbacks += s.numeric_factorizations;
    iterations += s.linear_iterations;
    const double local_error = 0.5 * h * MassNorm(a.velocity_m_s(), v_n, mass);
    const double solve_error = MassNorm(a.xyz(), b.xyz(), mass);
    worst = std::max(worst, solve_error / local_error);
    travel = std::max(travel, MaxDistance(a.xyz(), problem.mesh.xyz));
  }
  std::printf(
      "inexact step, 40x40, 30 steps: solve error up to %.3g of backward Euler's local error "
      "(bound %.2g), %.1f PCG iterations/step, %d CHOLMOD fallbacks\n",
      worst, inexact.inexact_fraction, iterations / 30.0, fallbacks);
  ASSERT_GT(travel, 0.05);  // it really swings (> 5 cm)
  EXPECT_EQ(fallbacks, 0);  // every step solved by PCG
  EXPECT_LE(worst, inexact.inexact_fraction);
}

TEST(Dynamics, InexactStepIsDissipativeAndSettlesToTheStaticEquilibrium) {
  // The 40×40 swinging sheet for 1 s, inexact against exact: energy never above its start; then
  // the soft sheet of the settling test above, whose end state must be the static equilibrium.
  {
    DynamicsOptions exact, inexact;
    exact.inexact_step = false;
    inexact.inexact_step = true;
    const Comparison c = CompareTrajectories(SwingingSheet(), exact, inexact, 30);
    std::printf(
        "inexact vs exact step, 40x40, 30 steps: max position difference %.3g mm (sheet moved up "
        "to %.1f mm); energy start %.6g J, max %.6g J\n",
        1e3 * c.max_difference, 1e3 * c.max_travel, c.e0, c.max_total);
    EXPECT_LE(c.max_total, c.e0 + 1e-9 * std::abs(c.e0) + 1e-9);
    EXPECT_LT(c.max_difference, 0.01 * c.max_travel);  // the trajectories agree to 1 % of the swing
  }
  // Settling: the soft knit of the first test, leaned out of the vertical so that it has one
  // way to fall (hung exactly vertical, it has a planar equilibrium that is a saddle, which the
  // exact step leaves through round-off and the inexact step need not), 10 s at α = 2/s, exact
  // and inexact: the same resting state, and a static equilibrium.
  Scene scene = testing::TwoCornerHang(0.3, 0.015, 0.2);
  scene.material.stretch_u_N_m = scene.material.stretch_v_N_m = 20.0;
  scene.material.shear_N_m = 2.0;
  const DrapeProblem problem = BuildDrapeProblem(scene);
  DynamicsOptions exact;
  exact.damping_mass_1_s = 2.0;
  exact.inexact_step = false;
  DynamicsOptions inexact = exact;
  inexact.inexact_step = true;
  ImplicitEulerIntegrator a(problem, exact), b(problem, inexact);
  int fallbacks = 0, iterations = 0;
  for (int step = 0; step < 300; ++step) {
    a.Step();
    const StepSummary s = b.Step();
    fallbacks += s.numeric_factorizations;
    iterations += s.linear_iterations;
  }
  DrapeProblem from_rest = problem;
  from_rest.mesh.xyz = b.xyz();
  StaticSolverOptions static_options;
  static_options.gradient_tolerance_N = 1e-10;
  const DrapeResult polished = SolveDrape(from_rest, static_options);
  ASSERT_TRUE(polished.summary.IsSolutionUsable()) << polished.summary.BriefReport();
  const double difference = MaxDistance(a.xyz(), b.xyz());
  const double off_equilibrium = MaxDistance(polished.mesh.xyz, b.xyz());
  std::printf(
      "inexact step settling, 10 s: %.3g mm from the exact step's resting state, %.3g mm from a "
      "static equilibrium (sag %.1f mm); %.1f PCG iterations/step, %d CHOLMOD fallbacks in 300 "
      "steps\n",
      1e3 * difference, 1e3 * off_equilibrium, 1e3 * MaxDistance(a.xyz(), problem.mesh.xyz),
      iterations / 300.0, fallbacks);
  EXPECT_LT(difference, 1e-4);       // 0.1 mm
  EXPECT_LT(off_equilibrium, 1e-4);  // at rest at an equilibrium, as the exact step
  EXPECT_LT(b.KineticEnergy_J(), 1e-10);
}

TEST(Dynamics, InexactStepOptionsAreChecked) {
  DynamicsOptions options;
  std::string error;
  options.inexact_fraction = 1.5;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("inexact_fraction"), std::string::npos) << error;
  options.inexact_fraction = 0.1;
  options.inexact_max_iterations = 0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("inexact_max_iterations"), std::string::npos) << error;
  options.inexact_max_iterations = 60;
  EXPECT_TRUE(options.IsValid(&error)) << error;
}

}  // namespace
}  // namespace drapelab::sim
