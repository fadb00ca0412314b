// Stereo renderer speed (issue 4 target: a 1024×768 pair in ≤ 2 s on the 2-core machine).
// Wall-clock time (UseRealTime): the renderer is multi-threaded.
#include <benchmark/benchmark.h>

#include "datasets/render.h"
#include "datasets/test_scene.h"

namespace drapelab::datasets {
namespace {

/// args: supersampling S, worker threads, mesh spacing in mm, shadows (0/1).
void BM_RenderStereoPair(benchmark::State& state) {
  TestSceneOptions o;
  o.fold_angle_deg = 12.0;
  o.yaw_deg = 12.0;
  o.spacing_m = state.range(2) * 1e-3;
  o.rig.distortion << -0.08, 0.02, 0.0, 0.0, 0.0;
  const ClothMesh mesh = MakeTestSheet(o);
  const StereoRig rig = MakeStereoRig(o.rig);
  RenderOptions render;
  render.supersampling = static_cast<int>(state.range(0));
  render.num_threads = static_cast<int>(state.range(1));
  render.shadows = state.range(3) != 0;
  for (auto _ : state) {
    StereoRender r = RenderStereo(mesh, o.pattern, rig, render);
    benchmark::DoNotOptimize(r.left.data);
  }
  state.counters["triangles"] = mesh.num_triangles();
  state.counters["Mpx_per_s"] =
      benchmark::Counter(2.0 * 1024 * 768 * 1e-6, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_RenderStereoPair)
    ->ArgNames({"S", "threads", "spacing_mm", "shadows"})
    ->Args({3, 2, 5, 1})
    ->Args({3, 1, 5, 1})
    ->Args({3, 2, 10, 1})
    ->Args({3, 2, 5, 0})
    ->Args({1, 2, 5, 1})
    ->Args({5, 2, 5, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(2.0);

/// Corner truth alone (525 intersections, ray-cast visibility in both views).
void BM_CornerTruth(benchmark::State& state) {
  TestSceneOptions o;
  o.fold_angle_deg = 12.0;
  const ClothMesh mesh = MakeTestSheet(o);
  const StereoRig rig = MakeStereoRig(o.rig);
  for (auto _ : state) {
    CornerTruth t = ComputeCornerTruth(mesh, o.pattern.grid, rig);
    benchmark::DoNotOptimize(t.px_left.data());
  }
}
BENCHMARK(BM_CornerTruth)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace drapelab::datasets

BENCHMARK_MAIN();
