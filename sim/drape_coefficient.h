#pragma once
/// The Cusick drape coefficient of a draped specimen on a drape tester's disk (Cusick 1968, "The
/// measurement of fabric drape", J. Text. Inst. 59, 253–260; the ISO 9073-9 and BS 5058 test):
/// DC = (A_s − A_d) / (A_D − A_d), with A_s the area of the specimen's shadow on the disk's plane
/// (its projection along the disk's normal, the part over the disk included), A_d the disk's area
/// and A_D the flat specimen's area. 1 for a specimen that stays flat, towards 0 for one that
/// hangs straight down round the disk.
#include "core/cloth_mesh.h"
#include "sim/scene.h"

namespace drapelab::sim {

struct DrapeCoefficient {
  double coefficient = 0;       ///< DC, dimensionless (× 100: the percentage usually quoted)
  double shadow_area_m2 = 0;    ///< A_s: the projection's area (union of the triangles), m²
  double specimen_area_m2 = 0;  ///< A_D: the rest mesh's area (uv), m²
  double disk_area_m2 = 0;      ///< A_d = π r², m²
  double resolution_m = 0;      ///< the raster's cell size the shadow was measured with, m
  /// The shadow's nodes (folds) about the disk's centre (CountShadowNodes, core/shadow.h).
  int nodes = 0;
};

/// DC of `draped` (xyz in the frame of `disk`, metres; uv the rest shape) on `disk` (an obstacle
/// of type kDisk). The shadow is rasterised on the disk's plane with cells of resolution_m
/// (RasterizeShadow, core/shadow.h: made coarser where the shadow would need more than 4096
/// cells along an axis; a cell counts when its centre lies in a projected triangle). Throws
/// InputError for an obstacle that is not a disk, a mesh with non-finite xyz or no triangles, a
/// resolution ≤ 0, or a specimen not larger than the disk.
DrapeCoefficient CusickDrapeCoefficient(const ClothMesh& draped, const Obstacle& disk,
                                        double resolution_m = 0.5e-3);

/// The drape tester's disk of `scene`: its one obstacle of type kDisk, or nullptr when it has
/// none or several (`num_disks`, when given, receives how many).
const Obstacle* TesterDisk(const Scene& scene, int* num_disks = nullptr);

}  // namespace drapelab::sim
