// Speed of the material fit (issue 8): a 3-parameter fit (shear, bend_u, bend_v) of the
// top-edge hang (the seed's setup) measured on a 21×25 grid, against one static drape solve of the
// same scene from its rest state. Target: fit ≤ 30 × one solve. Run: build-*/bench/bench_fit
//
// BM_Fit3Parameters is the flat top-edge hang (datasets/experiments/top_edge_hang.json): the data
// do not determine shear at all and hardly the bending there, so Levenberg–Marquardt stops after
// two iterations with them on their bounds, a factor 10 from the start (counter shear_N_m; before
// the bounds, shear went to 6.6e-22 N/m in one step). An easy case. BM_Fit3ParametersWarpWeft is
// the case that determines all three, as in the demo: a joint fit of the seed's folded hang
// (datasets/scenes/seed_top_edge.json, 43×51 vertices) and the same fabric cut the other way
// (seed_top_edge_weft.json), measured on 21×25 grids with 1 mm noise, started 2× off the truth,
// timed against one static solve of each scene in the same run (counter fit_over_solves), with the
// estimates' errors as counters.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include <benchmark/benchmark.h>

#include "core/error.h"
#include "fit/drape_coefficient_fit.h"
#include "fit/material_fit.h"
#include "fit/synthetic_measurement.h"
#include "sim/drape_coefficient.h"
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
  double shear_N_m = 0.0;
  for (auto _ : state) {
    const fit::FitSummary s = fit::FitMaterial({ex}, options);
    if (!s.converged) state.SkipWithError("fit did not converge");
    std::fprintf(stderr, "%s\n", s.BriefReport().c_str());
    solves = s.num_drape_solves;
    iterations = s.iterations;
    shear_N_m = s.material.shear_N_m;
  }
  state.counters["shear_N_m"] = shear_N_m;  // not determined: stays within ×/÷10 of the start (20)
  state.counters["drape_solves"] = solves;
  state.counters["lm_iterations"] = iterations;
}
BENCHMARK(BM_Fit3Parameters)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

sim::Scene BundledScene(const std::string& name) {
  return sim::LoadScene((std::filesystem::path(__FILE__).parent_path().parent_path() /
                         "datasets/scenes" / (name + ".json"))
                            .string());
}

void BM_Fit3ParametersWarpWeft(benchmark::State& state) {
  const sim::Scene hang = BundledScene("seed_top_edge");
  const sim::Scene turned = BundledScene("seed_top_edge_weft");
  const Material truth = hang.material;
  double solve_s = 0.0;
  std::vector<fit::FitExperiment> experiments;
  for (const sim::Scene* scene : {&hang, &turned}) {
    const auto t0 = std::chrono::steady_clock::now();
    const sim::DrapeResult drape = sim::SolveDrape(*scene);
    solve_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!drape.summary.IsSolutionUsable()) {
      state.SkipWithError("truth drape did not converge");
      return;
    }
    fit::SyntheticMeasurementOptions m;
    m.grid.num_u = static_cast<int>(std::floor(scene->cloth.width_m / 0.02 + 1e-6));
    m.grid.num_v = static_cast<int>(std::floor(scene->cloth.height_m / 0.02 + 1e-6));
    m.grid.pitch_u_m = m.grid.pitch_v_m = 0.02;
    m.seed = 5 + experiments.size();
    fit::FitExperiment ex;
    ex.name = experiments.empty() ? "top-edge hang" : "turned hang";
    ex.scene = *scene;
    ex.scene.material.shear_N_m = 2.0 * truth.shear_N_m;
    ex.scene.material.bend_u_Nm = 0.5 * truth.bend_u_Nm;
    ex.scene.material.bend_v_Nm = 2.0 * truth.bend_v_Nm;
    ex.measured = fit::MakeSyntheticMeasurement(drape.mesh, m);
    experiments.push_back(std::move(ex));
  }
  fit::FitOptions options;  // shear, bend_u, bend_v
  fit::FitSummary s;
  for (auto _ : state) {
    s = fit::FitMaterial(experiments, options);
    if (!s.converged) state.SkipWithError("fit did not converge");
  }
  std::fprintf(stderr, "%s\n", s.BriefReport().c_str());
  const double fit_s = s.total_time_s;
  state.counters["drape_solves"] = s.num_drape_solves;
  state.counters["lm_iterations"] = s.iterations;
  state.counters["fit_over_solves"] = fit_s / solve_s;  // both static solves from rest, same run
  state.counters["shear_err_pct"] = 100.0 * (s.material.shear_N_m / truth.shear_N_m - 1.0);
  state.counters["bend_u_err_pct"] = 100.0 * (s.material.bend_u_Nm / truth.bend_u_Nm - 1.0);
  state.counters["bend_v_err_pct"] = 100.0 * (s.material.bend_v_Nm / truth.bend_v_Nm - 1.0);
}
BENCHMARK(BM_Fit3ParametersWarpWeft)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

// The bending rigidity a Cusick DC implies (fit/drape_coefficient_fit.h) on the bundled Cusick
// experiment (datasets/experiments/cusick.json): the DC of its drape at 2 × its rigidity, with
// the interval [DC at 1 ×, DC at 8 ×], solved from the scene's own rigidity. Counters: the static
// drapes made, the wall time over one static solve of the scene (timed in the same run), and the
// estimate's error.
void BM_BendingFromDc(benchmark::State& state) {
  const sim::Scene scene =
      sim::LoadScene(std::string(DRAPELAB_SOURCE_DIR) + "/datasets/experiments/cusick.json");
  auto dc_at = [&](double factor) {
    sim::Scene s = scene;
    s.material.bend_u_Nm *= factor;
    s.material.bend_v_Nm *= factor;
    return sim::CusickDrapeCoefficient(sim::SolveDrape(s).mesh, s.obstacles.at(0)).coefficient;
  };
  const auto t0 = std::chrono::steady_clock::now();
  const double dc1 = dc_at(1);
  const double one_solve_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double dc2 = dc_at(2), dc8 = dc_at(8);
  fit::BendingFromDc r;
  for (auto _ : state) r = fit::FitBendingToDrapeCoefficient(scene, dc2, dc1, dc8);
  state.counters["static_drapes"] = r.drapes;
  state.counters["factor_error_pct"] = 100 * (r.factor / 2 - 1);
  state.counters["one_solve_s"] = one_solve_s;
}
BENCHMARK(BM_BendingFromDc)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
