// Smoothed-aggregation multigrid preconditioner (sim/multigrid.h) on the implicit-Euler system of
// the benchmarked sheet: PCG convergence, symmetry and positive definiteness of the V-cycle,
// input checks.
#include "sim/multigrid.h"

#include <chrono>
#include <cstdio>
#include <random>

#include <gtest/gtest.h>

#include "core/error.h"
#include "sim/cloth_energy.h"
#include "sim/dynamics.h"
#include "sim/linear_solver.h"
#include "sim/scene.h"
#include "sim/static_solver.h"
#include "testing/sim_scenes.h"

namespace drapelab::sim {
namespace {

/// The implicit-Euler matrix K + (1/h² + α/h) M of the sheet after `steps` CHOLMOD steps (the
/// sheet swinging), with the free vertices' adjacency and positions.
struct StepSystem {
  DrapeProblem problem;
  std::vector<int> free_slot, free_vertices;
  std::unique_ptr<ClothEnergy> energy;
  std::unique_ptr<HessianAssembler> assembler;
  std::vector<std::vector<int>> adjacency;
  MatrixX3d free_xyz;
};

StepSystem MakeStepSystem(int n, int steps) {
  StepSystem s;
  s.problem = BuildDrapeProblem(testing::TwoCornerHangGrid(n, 0.2));
  MatrixX3d xyz = s.problem.mesh.xyz;
  if (steps > 0) {
    DynamicsOptions exact;
    exact.inexact_step = false;  // the exact CHOLMOD steps (a reproducible state)
    ImplicitEulerIntegrator integrator(s.problem, exact);
    for (int k = 0; k < steps; ++k) integrator.Step();
    xyz = integrator.xyz();
  }
  const int nv = s.problem.mesh.num_vertices();
  s.free_slot.assign(nv, 0);
  for (int p : s.problem.pinned_vertices) s.free_slot[p] = -1;
  for (int i = 0; i < nv; ++i) {
    if (s.free_slot[i] < 0) continue;
    s.free_slot[i] = static_cast<int>(s.free_vertices.size());
    s.free_vertices.push_back(i);
  }
  s.energy = std::make_unique<ClothEnergy>(s.problem, s.free_slot);
  s.assembler = std::make_unique<HessianAssembler>(s.energy->MakeAssembler());
  Eigen::VectorXd g;
  s.energy->Evaluate(xyz, s.problem.material, &g, s.assembler.get(), HessianMode::kProjected);
  const double h = 1.0 / 30.0, alpha = 0.5;
  const Eigen::VectorXd mass = s.problem.material.density_kg_m2 * s.energy->lumped_area_m2();
  for (size_t k = 0; k < s.free_vertices.size(); ++k)
    s.assembler->AddDiagonalBlock(
        static_cast<int>(k),
        mass[s.free_vertices[k]] * (1.0 / (h * h) + alpha / h) * Matrix3d::Identity());
  s.adjacency.resize(s.free_vertices.size());
  const MatrixX3i& tri = s.problem.mesh.triangles;
  for (int t = 0; t < tri.rows(); ++t)
    for (int e = 0; e < 3; ++e) {
      const int a = s.free_slot[tri(t, e)], b = s.free_slot[tri(t, (e + 1) % 3)];
      if (a < 0 || b < 0) continue;
      s.adjacency[a].push_back(b);
      s.adjacency[b].push_back(a);
    }
  s.free_xyz.resize(s.free_vertices.size(), 3);
  for (size_t k = 0; k < s.free_vertices.size(); ++k)
    s.free_xyz.row(k) = xyz.row(s.free_vertices[k]);
  return s;
}

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

TEST(Multigrid, PcgConvergesOnTheBenchmarkedSwingingSheet) {
  // The bench system (BM_ImplicitStep): 100² sheet 5 steps after release, swinging out of plane.
  StepSystem s = MakeStepSystem(100, 5);
  const SymmetricCsc& A = s.assembler->matrix();
  ASSERT_EQ(A.n, 3 * 9998);
  std::mt19937 rng(7);
  std::normal_distribution<double> normal;
  Eigen::VectorXd x_true(A.n);
  for (int i = 0; i < A.n; ++i) x_true[i] = normal(rng);
  Eigen::VectorXd b;
  A.Multiply(x_true, b);
  for (bool smooth : {true, false}) {
    MultigridOptions options;
    options.smooth_prolongator = smooth;
    SmoothedAggregationMultigrid mg(s.adjacency, options);
    ASSERT_TRUE(mg.Setup(A, s.free_xyz));  // symbolic + numeric
    auto t0 = std::chrono::steady_clock::now();
    ASSERT_TRUE(mg.Setup(A, s.free_xyz));  // numeric only, as in every later step
    const double setup_s = Seconds(t0);
    Eigen::VectorXd x;
    t0 = std::chrono::steady_clock::now();
    const PcgResult r = SolveMultigridPcg(A, mg, b, 1e-8, 200, x);
    const double solve_s = Seconds(t0);
    std::string levels;
    for (int d : mg.level_dofs()) levels += std::to_string(d) + " ";
    std::printf(
        "%s aggregation: levels (DOFs) %s| setup %.1f ms, PCG %d iterations %.1f ms, "
        "relative residual %.2g, relative error %.2g\n",
        smooth ? "smoothed" : "plain", levels.c_str(), 1e3 * setup_s, r.iterations, 1e3 * solve_s,
        r.relative_residual, (x - x_true).norm() / x_true.norm());
    ASSERT_TRUE(r.converged);
    Eigen::VectorXd check;
    A.Multiply(x, check);
    EXPECT_LT((b - check).norm(), 1.01e-8 * b.norm());  // the true residual, not the recurrence
    EXPECT_LT((x - x_true).norm(), 1e-4 * x_true.norm());
    // Measured 54 (smoothed) and 72 (plain) iterations; block-Jacobi PCG needs > 500.
    EXPECT_LE(r.iterations, smooth ? 65 : 85);
    EXPECT_GE(mg.num_levels(), 3);
  }
}

TEST(Multigrid, VCycleIsSymmetricPositiveDefinite) {
  StepSystem s = MakeStepSystem(30, 3);
  const SymmetricCsc& A = s.assembler->matrix();
  std::mt19937 rng(3);
  std::normal_distribution<double> normal;
  for (bool smooth : {true, false}) {
    MultigridOptions options;
    options.smooth_prolongator = smooth;
    options.coarsest_max_dofs = 60;  // 4 levels on 2.7 k DOFs
    SmoothedAggregationMultigrid mg(s.adjacency, options);
    ASSERT_TRUE(mg.Setup(A, s.free_xyz));
    ASSERT_GE(mg.num_levels(), 3);
    for (int trial = 0; trial < 5; ++trial) {
      Eigen::VectorXd x(A.n), y(A.n), Mx, My;
      for (int i = 0; i < A.n; ++i) x[i] = normal(rng), y[i] = normal(rng);
      mg.Apply(x, Mx);
      mg.Apply(y, My);
      const double xMy = x.dot(My), yMx = y.dot(Mx);
      EXPECT_NEAR(xMy, yMx, 1e-10 * (std::abs(xMy) + x.norm() * My.norm()));
      EXPECT_GT(x.dot(Mx), 0.0);
      EXPECT_GT(y.dot(My), 0.0);
    }
  }
}

TEST(Multigrid, SingleLevelIsTheExactSolve) {
  StepSystem s = MakeStepSystem(8, 2);  // 62 free vertices: 186 DOFs ≤ coarsest_max_dofs
  const SymmetricCsc& A = s.assembler->matrix();
  SmoothedAggregationMultigrid mg(s.adjacency);
  ASSERT_TRUE(mg.Setup(A, s.free_xyz));
  EXPECT_EQ(mg.num_levels(), 1);
  Eigen::VectorXd x_true = Eigen::VectorXd::LinSpaced(A.n, -1.0, 2.0), b, x;
  A.Multiply(x_true, b);
  mg.Apply(b, x);
  EXPECT_LT((x - x_true).norm(), 1e-9 * x_true.norm());
  const PcgResult r = SolveMultigridPcg(A, mg, b, 1e-12, 5, x);
  EXPECT_TRUE(r.converged);
  EXPECT_LE(r.iterations, 1);
}

TEST(Multigrid, BadInputIsAnError) {
  using Adjacency = std::vector<std::vector<int>>;
  EXPECT_THROW(SmoothedAggregationMultigrid(Adjacency{{1}, {}}), InputError);   // not symmetric
  EXPECT_THROW(SmoothedAggregationMultigrid(Adjacency{{0}}), InputError);       // self entry
  EXPECT_THROW(SmoothedAggregationMultigrid(Adjacency{{3}, {0}}), InputError);  // out of range
  MultigridOptions bad;
  bad.smoothing_sweeps = 0;
  EXPECT_THROW(SmoothedAggregationMultigrid(Adjacency{{1}, {0}}, bad), InputError);
  StepSystem s = MakeStepSystem(8, 0);
  SmoothedAggregationMultigrid mg(s.adjacency);
  EXPECT_THROW(mg.Setup(s.assembler->matrix(), s.free_xyz.topRows(3)), InputError);
}

}  // namespace
}  // namespace drapelab::sim
