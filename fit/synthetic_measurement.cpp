#include "fit/synthetic_measurement.h"

#include <algorithm>
#include <numeric>
#include <random>

#include "core/error.h"
#include "fit/surface_sampler.h"

namespace drapelab::fit {

bool SyntheticMeasurementOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* why) {
    if (error) *error = why;
    return false;
  };
  if (!(noise_m >= 0.0)) return fail("noise_m must be ≥ 0");
  if (!(drop_fraction >= 0.0 && drop_fraction < 1.0))
    return fail("drop_fraction must be in [0, 1)");
  if (num_outliers < 0) return fail("num_outliers must be ≥ 0");
  if (!(outlier_offset_m >= 0.0)) return fail("outlier_offset_m must be ≥ 0");
  return true;
}

ClothMesh MakeSyntheticMeasurement(const ClothMesh& drape,
                                   const SyntheticMeasurementOptions& options) {
  std::string error;
  DRAPELAB_CHECK_INPUT(options.IsValid(&error), "synthetic measurement: " << error);
  options.grid.Validate("synthetic measurement grid");
  const GridSpec& g = options.grid;
  ClothMesh mesh = ClothMesh::FromGrid(g.num_u, g.num_v, g.pitch_u_m, g.pitch_v_m, g.origin_uv_m);
  const SurfaceSampler sampler(drape, mesh.uv, 1e-9 + 1e-6 * std::max(g.pitch_u_m, g.pitch_v_m));
  mesh.xyz = sampler.Evaluate(drape.xyz);
  const int n = mesh.num_vertices();
  std::vector<int> inside;
  for (int v = 0; v < n; ++v) {
    mesh.valid[v] = sampler.IsInside(v) ? 1 : 0;
    if (!sampler.IsInside(v))
      mesh.xyz.row(v).setZero();
    else
      inside.push_back(v);
  }
  std::mt19937_64 rng(options.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int v : inside)
    for (int a = 0; a < 3; ++a) mesh.xyz(v, a) += options.noise_m * normal(rng);
  std::shuffle(inside.begin(), inside.end(), rng);
  const int num_drop = static_cast<int>(std::round(options.drop_fraction * inside.size()));
  const int num_out =
      std::min<int>(options.num_outliers, static_cast<int>(inside.size()) - num_drop);
  for (int k = 0; k < num_drop; ++k) {
    mesh.valid[inside[k]] = 0;
    mesh.xyz.row(inside[k]).setZero();
  }
  for (int k = num_drop; k < num_drop + num_out; ++k) {
    Vector3d dir(normal(rng), normal(rng), normal(rng));
    mesh.xyz.row(inside[k]) += options.outlier_offset_m * dir.normalized().transpose();
  }
  return mesh;
}

}  // namespace drapelab::fit
