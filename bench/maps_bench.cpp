// Speed of the stretch/shear/bend maps: the numbers (sim::ComputeClothMaps) and the pictures
// (datasets::RenderUvLayout) on sheets of 50² to 200² vertices wrapped on a cylinder.
#include <cmath>

#include <benchmark/benchmark.h>

#include "datasets/figures.h"
#include "sim/maps.h"

namespace {

drapelab::ClothMesh Cylinder(int n) {
  auto mesh = drapelab::ClothMesh::FromGrid(n, n, 0.5 / (n - 1), 0.5 / (n - 1));
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    const double a = mesh.uv(k, 0) / 0.3;
    mesh.xyz.row(k) << 0.3 * std::sin(a), mesh.uv(k, 1), 0.3 * (1 - std::cos(a));
  }
  return mesh;
}

void BM_ComputeClothMaps(benchmark::State& state) {
  const auto mesh = Cylinder(static_cast<int>(state.range(0)));
  const drapelab::Material material;
  for (auto _ : state) {
    auto maps = drapelab::sim::ComputeClothMaps(mesh, material);
    benchmark::DoNotOptimize(maps.strain_u_pct.data());
  }
  state.counters["triangles/s"] =
      benchmark::Counter(mesh.num_triangles(), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_ComputeClothMaps)->Arg(50)->Arg(100)->Arg(200)->Unit(benchmark::kMillisecond);

void BM_RenderUvLayout(benchmark::State& state) {
  const auto mesh = Cylinder(static_cast<int>(state.range(0)));
  const auto maps = drapelab::sim::ComputeClothMaps(mesh, std::nullopt);
  const auto scale = drapelab::datasets::AutoScale(maps.curvature_u_1_m,
                                                   drapelab::datasets::ColorMapKind::kDiverging,
                                                   "Curvature along u", "1/m");
  for (auto _ : state) {
    auto image = drapelab::datasets::RenderUvLayout(mesh, maps.curvature_u_1_m, scale, 900);
    benchmark::DoNotOptimize(image.data);
  }
}
BENCHMARK(BM_RenderUvLayout)->Arg(50)->Arg(200)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
