#pragma once
/// Synthetic measured meshes for recovery tests and benchmarks (ground truth → noise → fit →
/// compare): a simulated drape sampled at the intersections of a printed grid, with Gaussian
/// noise, dropped vertices and gross outliers (false corners), from a fixed seed.
#include <cstdint>

#include "core/cloth_mesh.h"
#include "core/grid_spec.h"

namespace drapelab::fit {

struct SyntheticMeasurementOptions {
  GridSpec grid;                   ///< intersections sampled (rest uv = grid.RestUv(i, j))
  double noise_m = 1e-3;           ///< σ of the Gaussian noise added to each coordinate, m
  double drop_fraction = 0.03;     ///< share of vertices marked invalid (not measured), [0, 1)
  int num_outliers = 3;            ///< vertices displaced by a gross error
  double outlier_offset_m = 0.03;  ///< length of each gross error (random direction), m
  uint64_t seed = 1;

  bool IsValid(std::string* error = nullptr) const;
};

/// The measured grid mesh (ClothMesh::FromGrid of options.grid, ij set) with xyz = the drape
/// (`drape`: rest uv N×2 m, xyz N×3 m) at each intersection (barycentric in the rest triangle),
/// corrupted as the options say. Intersections outside the drape's rest cloth are invalid.
ClothMesh MakeSyntheticMeasurement(const ClothMesh& drape,
                                   const SyntheticMeasurementOptions& options);

}  // namespace drapelab::fit
