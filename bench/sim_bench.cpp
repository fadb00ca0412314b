// sim benchmarks. Every time is also reported as a multiple of one numeric CHOLMOD
// factorization of that system's Hessian, measured in the same run ("factorizations" counter),
// so the figures survive a noisy machine. Scenes: a square sheet of n×n vertices (spacing 1 cm),
// vertical in the xy plane, hung from its two top corners under gravity −y.
#include <algorithm>
#include <ctime>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>

#include "sim/cloth_energy.h"
#include "sim/drape_coefficient.h"
#include "sim/dynamics.h"
#include "sim/energies.h"
#include "sim/linear_solver.h"
#include "sim/scene.h"
#include "sim/static_solver.h"
#include "sim/strain.h"
#include "tests/testing/sim_scenes.h"

namespace drapelab::sim {
namespace {

/// Process CPU time, s. The machine is shared (load ≫ cores), so wall-clock ratios are noise;
/// every ratio below is of CPU times of the same process (assembly threads counted in full).
double CpuNow() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

struct System {
  DrapeProblem problem;
  std::vector<int> free_slot;
  std::unique_ptr<ClothEnergy> energy;
  std::unique_ptr<HessianAssembler> assembler;
};

System MakeSystem(int n, double tilt = 0.2) {
  System s;
  s.problem = BuildDrapeProblem(testing::TwoCornerHangGrid(n, tilt));
  s.free_slot.assign(s.problem.mesh.num_vertices(), 0);
  for (int p : s.problem.pinned_vertices) s.free_slot[p] = -1;
  int slot = 0;
  for (int& f : s.free_slot) f = f < 0 ? -1 : slot++;
  s.energy = std::make_unique<ClothEnergy>(s.problem, s.free_slot);
  s.assembler = std::make_unique<HessianAssembler>(s.energy->MakeAssembler());
  return s;
}

/// Median time of one numeric CHOLMOD factorization of the projected Hessian at xyz (plus
/// `diagonal_mass_scale` · M on the diagonal, for the dynamics system), s.
double FactorizationTime(System& s, const MatrixX3d& xyz, double diagonal_mass_scale) {
  Eigen::VectorXd g;
  s.energy->Evaluate(xyz, s.problem.material, &g, s.assembler.get(), HessianMode::kProjected);
  const Eigen::VectorXd mass = s.problem.material.density_kg_m2 * s.energy->lumped_area_m2();
  for (size_t v = 0; v < s.free_slot.size(); ++v) {
    if (s.free_slot[v] >= 0)
      s.assembler->AddDiagonalBlock(s.free_slot[v],
                                    (diagonal_mass_scale * mass[v] + 1e-9) * Matrix3d::Identity());
  }
  auto solver = SparseSymmetricSolver::Create(LinearSolverType::kCholmod);
  solver->Analyze(s.assembler->matrix());
  std::vector<double> times;
  for (int k = 0; k < 7; ++k) {
    const double t0 = CpuNow();
    if (!solver->Factorize(s.assembler->matrix())) return -1;
    times.push_back(CpuNow() - t0);
  }
  std::sort(times.begin(), times.end());
  return times[times.size() / 2];
}

void BM_Factorization(benchmark::State& state) {
  System s = MakeSystem(static_cast<int>(state.range(0)));
  const auto type = static_cast<LinearSolverType>(state.range(1));
  Eigen::VectorXd g;
  s.energy->Evaluate(s.problem.mesh.xyz, s.problem.material, &g, s.assembler.get(),
                     HessianMode::kProjected);
  s.assembler->AddToDiagonal(1e-6);
  auto solver = SparseSymmetricSolver::Create(type);
  solver->Analyze(s.assembler->matrix());
  for (auto _ : state) benchmark::DoNotOptimize(solver->Factorize(s.assembler->matrix()));
  state.SetLabel(ToString(type));
  state.counters["dofs"] = s.assembler->matrix().n;
  state.counters["nnz_upper"] = s.assembler->matrix().nnz();
}

void BM_Assembly(benchmark::State& state) {
  System s = MakeSystem(static_cast<int>(state.range(0)));
  const int threads = static_cast<int>(state.range(1));
  Eigen::VectorXd g;
  MatrixX3d x = s.problem.mesh.xyz;
  x.col(2).array() += 0.001 * x.col(0).array().sin();  // bent, so every kernel does full work
  double cpu = 0.0;
  int runs = 0;
  for (auto _ : state) {
    const double t0 = CpuNow();
    s.energy->Evaluate(x, s.problem.material, &g, s.assembler.get(), HessianMode::kProjected,
                       threads);
    benchmark::ClobberMemory();
    cpu += CpuNow() - t0;
    ++runs;
  }
  const double tris = s.problem.mesh.num_triangles();
  // CPU time summed over the threads, so this is per core.
  state.counters["triangles_per_s_per_core"] = tris * runs / cpu;
  state.counters["hinges"] = s.energy->hinges().size();
}

/// The same energy, gradient and projected Hessian through the dense per-element kernels
/// (StretchShearEnergy / BendEnergy → 9×9 / 12×12 matrices → AddTriangle / AddHinge), i.e. the
/// assembly before the fused path: a same-run reference for BM_Assembly's speed-up.
void BM_AssemblyDenseKernels(benchmark::State& state) {
  System s = MakeSystem(static_cast<int>(state.range(0)));
  const ClothMesh& mesh = s.problem.mesh;
  MatrixX3d x = mesh.xyz;
  x.col(2).array() += 0.001 * x.col(0).array().sin();
  std::vector<TriangleRest> tri_rest(mesh.num_triangles());
  for (int t = 0; t < mesh.num_triangles(); ++t)
    tri_rest[t] = ComputeTriangleRest(mesh.uv.row(mesh.triangles(t, 0)).transpose(),
                                      mesh.uv.row(mesh.triangles(t, 1)).transpose(),
                                      mesh.uv.row(mesh.triangles(t, 2)).transpose());
  const std::vector<Hinge>& hinges = s.energy->hinges();
  std::vector<HingeRest> hinge_rest(hinges.size());
  for (size_t h = 0; h < hinges.size(); ++h)
    hinge_rest[h] = ComputeHingeRest(
        mesh.uv.row(hinges[h].v0).transpose(), mesh.uv.row(hinges[h].v1).transpose(),
        mesh.uv.row(hinges[h].v2).transpose(), mesh.uv.row(hinges[h].v3).transpose());
  const Material& material = s.problem.material;
  auto X = [&x](int v) { return Vector3d(x(v, 0), x(v, 1), x(v, 2)); };
  Eigen::VectorXd g(3 * mesh.num_vertices());
  double cpu = 0.0;
  int runs = 0;
  for (auto _ : state) {
    const double t0 = CpuNow();
    g.setZero();
    s.assembler->SetZero();
    double energy = 0.0;
    for (int t = 0; t < mesh.num_triangles(); ++t) {
      const int v[3] = {mesh.triangles(t, 0), mesh.triangles(t, 1), mesh.triangles(t, 2)};
      const TriangleEnergy e = StretchShearEnergy(tri_rest[t], StiffnessOf(material), X(v[0]),
                                                  X(v[1]), X(v[2]), HessianMode::kProjected);
      energy += e.energy_J;
      for (int k = 0; k < 3; ++k) g.segment<3>(3 * v[k]) += e.gradient_N.segment<3>(3 * k);
      s.assembler->AddTriangle(t, e.hessian_N_m);
    }
    for (size_t h = 0; h < hinges.size(); ++h) {
      const int v[4] = {hinges[h].v0, hinges[h].v1, hinges[h].v2, hinges[h].v3};
      const HingeEnergy e = BendEnergy(hinge_rest[h], HingeBendingRigidity(hinge_rest[h], material),
                                       X(v[0]), X(v[1]), X(v[2]), X(v[3]), HessianMode::kProjected);
      energy += e.energy_J;
      for (int k = 0; k < 4; ++k) g.segment<3>(3 * v[k]) += e.gradient_N.segment<3>(3 * k);
      s.assembler->AddHinge(static_cast<int>(h), e.hessian_N_m);
    }
    benchmark::DoNotOptimize(energy);
    benchmark::ClobberMemory();
    cpu += CpuNow() - t0;
    ++runs;
  }
  state.counters["triangles_per_s_per_core"] = mesh.num_triangles() * runs / cpu;
}

void BM_StaticTwoCornerHang(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  System s = MakeSystem(n, 0.01 * state.range(1));
  StaticSolverSummary last;
  double total = 0.0;
  int runs = 0;
  for (auto _ : state) {
    const double t0 = CpuNow();
    StaticSolverOptions options;
    options.factorize_at_solution = false;  // as SolveDrape: equilibrium only, no IFT factorization
    if (state.range(2) == 1) {              // range(2) = 1: with the (opt-in) globalisation options
      options.shift_indefinite_hessian = true;
      options.max_step_expansions = 10;
    }
    DrapeSolver solver(s.problem, options);
    last = solver.Solve(s.problem.material, s.problem.mesh.xyz);
    total += CpuNow() - t0;
    ++runs;
    state.PauseTiming();
    // A run that hits max_iterations is still reported (counter converged = 0).
    if (!last.IsSolutionUsable() && last.termination_type != TerminationType::kNoConvergence) {
      state.SkipWithError(last.BriefReport().c_str());
      break;
    }
    const double f = FactorizationTime(s, solver.xyz(), 0.0);
    state.counters["factorization_ms"] = 1e3 * f;
    state.counters["factorizations"] = (total / runs) / f;
    state.ResumeTiming();
  }
  state.counters["newton_iterations"] = last.iterations;
  state.counters["converged"] = last.IsSolutionUsable();
  state.counters["numeric_factorizations"] = last.num_factorizations;
  state.counters["assembly_s"] = last.assembly_time_s;
  state.counters["linear_s"] = last.linear_solver_time_s;
}

void BM_ImplicitStep(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const auto solver_type = static_cast<LinearSolverType>(state.range(1));
  System s = MakeSystem(n);
  DynamicsOptions options;
  options.linear_solver = solver_type;
  options.reuse_factorization =
      state.range(3) > 0;  // range(3): PCG iterations before refactorizing
  if (state.range(3) > 0) options.reuse_max_iterations = static_cast<int>(state.range(3));
  if (state.range(2) > 0) {  // Baraff–Witkin-style inexact CG: loose tolerance, capped iterations
    options.cg_relative_tolerance = 1e-2;
    options.cg_max_iterations = static_cast<int>(state.range(2));
  }
  // range(5): 1 = PCG with the smoothed-aggregation multigrid preconditioner (falls back to
  // CHOLMOD when it does not converge), 2 = the same with plain (unsmoothed) aggregation.
  options.multigrid_pcg = state.range(5) > 0;
  options.multigrid.smooth_prolongator = state.range(5) != 2;
  // range(6): inexact step (DynamicsOptions::inexact_step; 0 off, 1 block-Jacobi PCG, 2 plain-
  // aggregation multigrid PCG, 3 smoothed-aggregation multigrid PCG), range(7): η in percent.
  options.inexact_step = state.range(6) > 0;
  if (state.range(6) > 0) {
    options.inexact_preconditioner = state.range(6) == 1
                                         ? DynamicsOptions::StepPreconditioner::kBlockJacobi
                                         : DynamicsOptions::StepPreconditioner::kMultigrid;
    options.inexact_multigrid.smooth_prolongator = state.range(6) == 3;
    options.inexact_fraction = 0.01 * static_cast<double>(state.range(7));
  }
  ImplicitEulerIntegrator integrator(s.problem, options);
  // range(4): warm-up steps (5: swinging fast just after release; 150: 5 s later, settling).
  const int warm_up = state.range(4) > 0 ? static_cast<int>(state.range(4)) : 5;
  for (int k = 0; k < warm_up; ++k) integrator.Step();
  double total = 0.0;
  int steps = 0, cg = 0, factorizations = 0;
  for (auto _ : state) {
    const double t0 = CpuNow();
    const StepSummary summary = integrator.Step();
    total += CpuNow() - t0;
    cg += summary.linear_iterations;
    factorizations += summary.numeric_factorizations;
    ++steps;
  }
  const double h = options.time_step_s;
  const double f =
      FactorizationTime(s, integrator.xyz(), 1.0 / (h * h) + options.damping_mass_1_s / h);
  state.counters["factorization_ms"] = 1e3 * f;
  state.counters["factorizations"] = (total / steps) / f;
  state.counters["linear_iterations"] = static_cast<double>(cg) / steps;
  state.counters["numeric_factorizations"] = static_cast<double>(factorizations) / steps;
  state.SetLabel(
      ToString(solver_type) +
      (state.range(2) > 0 ? " tol 1e-2 max " + std::to_string(state.range(2)) : "") +
      (solver_type == LinearSolverType::kCholmod
           ? (options.reuse_factorization
                  ? " reuse k=" + std::to_string(options.reuse_max_iterations)
                  : " refactorize")
           : "") +
      (options.multigrid_pcg
           ? (options.multigrid.smooth_prolongator ? " + SA-AMG PCG" : " + plain-AMG PCG")
           : "") +
      (options.inexact_step ? std::string(" + inexact step (") +
                                  (state.range(6) == 1   ? "block-Jacobi"
                                   : state.range(6) == 2 ? "plain-aggregation multigrid"
                                                         : "smoothed-aggregation multigrid") +
                                  ", eta " + std::to_string(state.range(7)) + " %)"
                            : "") +
      " after " + std::to_string(warm_up) + " steps");
}

BENCHMARK(BM_Factorization)
    ->Args({50, 0})
    ->Args({100, 0})
    ->Args({150, 0})
    ->Args({200, 0})
    ->Args({50, 1})
    ->Args({100, 1})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Assembly)
    ->Args({100, 1})
    ->Args({100, 2})
    ->Args({200, 1})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_AssemblyDenseKernels)->Arg(100)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_StaticTwoCornerHang)  // args: n, tilt ×100, globalisation (0 = default off, 1 = on)
    ->Args({50, 0, 0})
    ->Args({101, 0, 0})
    ->Args({150, 0, 0})
    ->Args({200, 0, 0})
    ->Args({50, 0, 1})  // (101² with the options: 200 iterations, not converged, ~40 s CPU)
    ->Args({50, 20, 0})
    ->Args({50, 20, 1})
    ->Args({101, 20, 0})
    ->Args({101, 20, 1})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);
BENCHMARK(BM_ImplicitStep)
    ->Args({100, static_cast<int>(LinearSolverType::kConjugateGradient), 0, 0, 5, 0, 0, 0})
    ->Args({100, static_cast<int>(LinearSolverType::kConjugateGradient), 30, 0, 5, 0, 0, 0})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 5, 0, 0, 0})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 10, 5, 0, 0, 0})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 30, 5, 0, 0, 0})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 100, 5, 0, 0, 0})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 150, 0, 0, 0})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 10, 150, 0, 0, 0})
    ->Args({50, static_cast<int>(LinearSolverType::kCholmod), 0, 10, 5, 0, 0, 0})
    ->Args({150, static_cast<int>(LinearSolverType::kCholmod), 0, 10, 5, 0, 0, 0})
    ->Args({200, static_cast<int>(LinearSolverType::kCholmod), 0, 10, 5, 0, 0, 0})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 5, 1, 0, 0})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 5, 2, 0, 0})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 150, 1, 0, 0})
    ->Args({200, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 5, 0, 0, 0})
    ->Args({200, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 5, 1, 0, 0})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 5, 0, 2, 10})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 150, 0, 2, 10})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 5, 0, 3, 10})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 150, 0, 3, 10})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 5, 0, 1, 10})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 5, 0, 2, 25})
    ->Args({100, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 150, 0, 2, 25})
    ->Args({50, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 5, 0, 2, 10})
    ->Args({150, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 5, 0, 2, 10})
    ->Args({200, static_cast<int>(LinearSolverType::kCholmod), 0, 0, 5, 0, 2, 10})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(10);

// The Cusick drape coefficient of the bundled Cusick experiment's drape (the 30 cm disc at 1 cm
// spacing, the shadow in 0.5 mm cells), solved once.
void BM_CusickDrapeCoefficient(benchmark::State& state) {
  const Scene scene =
      LoadScene(std::string(DRAPELAB_SOURCE_DIR) + "/datasets/experiments/cusick.json");
  const DrapeResult r = SolveDrape(scene);
  for (auto _ : state) {
    const DrapeCoefficient dc = CusickDrapeCoefficient(r.mesh, scene.obstacles.at(0));
    benchmark::DoNotOptimize(dc.coefficient);
  }
  state.SetLabel(std::to_string(r.mesh.num_vertices()) +
                 " vertices (the 30 cm disc), 0.5 mm cells");
}
BENCHMARK(BM_CusickDrapeCoefficient)->Unit(benchmark::kMillisecond);

// The bundled Cusick experiment's static drape (761 vertices on the 9 cm disk), with
// solve.contact_edge_samples = arg 0 (points per edge besides its vertices) and
// placement.imperfection_m = arg 1 µm.
void BM_CusickStaticDrape(benchmark::State& state) {
  Scene scene = LoadScene(std::string(DRAPELAB_SOURCE_DIR) + "/datasets/experiments/cusick.json");
  scene.solve.contact_edge_samples = static_cast<int>(state.range(0));
  scene.placement.imperfection_m = 1e-6 * static_cast<double>(state.range(1));
  int iterations = 0;
  double dc = 0;
  int nodes = 0;
  for (auto _ : state) {
    const DrapeResult r = SolveDrape(scene);
    iterations = r.summary.iterations;
    const DrapeCoefficient d = CusickDrapeCoefficient(r.mesh, scene.obstacles.at(0));
    dc = d.coefficient;
    nodes = d.nodes;
  }
  state.counters["newton_iterations"] = iterations;
  state.counters["dc"] = dc;
  state.counters["nodes"] = nodes;
}
BENCHMARK(BM_CusickStaticDrape)
    ->Args({0, 0})
    ->Args({3, 0})
    ->Args({3, 100})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(3);

}  // namespace
}  // namespace drapelab::sim

BENCHMARK_MAIN();
