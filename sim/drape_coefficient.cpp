#include "sim/drape_coefficient.h"

#include <cmath>

#include "core/error.h"
#include "core/shadow.h"

namespace drapelab::sim {

DrapeCoefficient CusickDrapeCoefficient(const ClothMesh& draped, const Obstacle& disk,
                                        double resolution_m) {
  DRAPELAB_CHECK_INPUT(disk.type == ObstacleType::kDisk,
                       "drape coefficient: the obstacle is not a disk");
  DRAPELAB_CHECK_INPUT(
      disk.radius_m > 0 && std::isfinite(disk.radius_m),
      "drape coefficient: the disk's radius must be positive, got " << disk.radius_m << " m");
  DRAPELAB_CHECK_INPUT(resolution_m > 0 && std::isfinite(resolution_m),
                       "drape coefficient: the resolution must be positive, got " << resolution_m);
  DRAPELAB_CHECK_INPUT(draped.num_triangles() > 0, "drape coefficient: the mesh has no triangles");
  DRAPELAB_CHECK_INPUT(draped.xyz.allFinite() && draped.xyz.rows() == draped.num_vertices(),
                       "drape coefficient: the draped mesh has non-finite or missing positions");
  DrapeCoefficient out;
  for (int t = 0; t < draped.num_triangles(); ++t) out.specimen_area_m2 += draped.RestArea(t);
  out.disk_area_m2 = M_PI * disk.radius_m * disk.radius_m;
  DRAPELAB_CHECK_INPUT(out.specimen_area_m2 > out.disk_area_m2,
                       "drape coefficient: the specimen (" << out.specimen_area_m2
                                                           << " m²) is not larger than the disk ("
                                                           << out.disk_area_m2 << " m²)");
  const ShadowRaster shadow = RasterizeShadow(draped.xyz, draped.triangles, disk.center_m,
                                              disk.normal, resolution_m, /*fill_holes=*/false);
  out.shadow_area_m2 = shadow.area_m2();
  out.resolution_m = shadow.cell_m;
  out.nodes = CountShadowNodes(shadow, Vector2d::Zero());
  out.coefficient = CusickCoefficient(out.shadow_area_m2, out.specimen_area_m2, out.disk_area_m2);
  return out;
}

const Obstacle* TesterDisk(const Scene& scene, int* num_disks) {
  const Obstacle* disk = nullptr;
  int n = 0;
  for (const Obstacle& o : scene.obstacles)
    if (o.type == ObstacleType::kDisk) {
      disk = &o;
      ++n;
    }
  if (num_disks) *num_disks = n;
  return n == 1 ? disk : nullptr;
}

}  // namespace drapelab::sim
