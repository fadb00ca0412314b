// Speed of the material fit (issue 8): a 3-parameter fit (shear, bend_u, bend_v) of the
// top-edge hang (the seed's setup) measured on a 21×25 grid, against one static drape solve of the
// same scene from its rest state. Target: fit ≤ 30 × one solve. Run: build-*/bench/bench_fit
#include <filesystem>

#include <benchmark/benchmark.h>

#include "core/error.h"
#include "fit/material_fit.h"
#include "fit/synthetic_measurement.h"
#include "sim/scene.h"
#include "sim/static_solver.h"

namespace {

using namespace drapelab;

sim::Scene BenchScene() {
  return sim::LoadScene((std::filesystem::path(__FILE__).parent_path().parent_path() /
                         "datasets/experiments/top_edge_hang.json")
                            .string());
}

void BM_StaticDrapeSolve(benchmark::State& state) {
  const sim::Scene scene = BenchScene();
  for (auto _ : state) {
    const sim::DrapeResult r = sim::SolveDrape(scene);
    if (!r.summary.IsSolutionUsable()) state.SkipWithError("drape did not converge");
    benchmark::DoNotOptimize(r.mesh.xyz.data());
  }
}
BENCHMARK(BM_StaticDrapeSolve)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Fit3Parameters(benchmark::State& state) {
  const sim::Scene scene = BenchScene();
  const sim::DrapeResult truth = sim::SolveDrape(scene);
  fit::SyntheticMeasurementOptions m;
  m.grid.num_u = 21;
  m.grid.num_v = 25;
  m.grid.pitch_u_m = m.grid.pitch_v_m = 0.02;
  m.seed = 5;
  fit::FitExperiment ex;
  ex.name = "top-edge hang";
  ex.scene = scene;
  ex.scene.material.shear_N_m = 20.0;
  ex.scene.material.bend_u_Nm = 3e-5;
  ex.scene.material.bend_v_Nm = 3e-5;
  ex.measured = fit::MakeSyntheticMeasurement(truth.mesh, m);
  fit::FitOptions options;  // shear, bend_u, bend_v
  int solves = 0, iterations = 0;
  for (auto _ : state) {
    const fit::FitSummary s = fit::FitMaterial({ex}, options);
    if (!s.converged) state.SkipWithError("fit did not converge");
    solves = s.num_drape_solves;
    iterations = s.iterations;
  }
  state.counters["drape_solves"] = solves;
  state.counters["lm_iterations"] = iterations;
}
BENCHMARK(BM_Fit3Parameters)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
