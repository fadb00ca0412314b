#include "sim/drape_coefficient.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Geometry>

#include "core/error.h"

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
  // The disk's plane: an orthonormal basis (e1, e2) perpendicular to its normal.
  const Vector3d n = disk.normal.normalized();
  const Vector3d helper = std::abs(n.x()) < 0.9 ? Vector3d::UnitX() : Vector3d::UnitY();
  const Vector3d e1 = n.cross(helper).normalized(), e2 = n.cross(e1);
  const int nv = draped.num_vertices();
  std::vector<double> a(nv), b(nv);
  double a_min = std::numeric_limits<double>::infinity(), a_max = -a_min, b_min = a_min,
         b_max = -a_min;
  for (int v = 0; v < nv; ++v) {
    const Vector3d d = draped.xyz.row(v).transpose() - disk.center_m;
    a[v] = d.dot(e1);
    b[v] = d.dot(e2);
    a_min = std::min(a_min, a[v]);
    a_max = std::max(a_max, a[v]);
    b_min = std::min(b_min, b[v]);
    b_max = std::max(b_max, b[v]);
  }
  double cell = resolution_m;
  constexpr double kMaxCells = 4096;
  cell = std::max({cell, (a_max - a_min) / kMaxCells, (b_max - b_min) / kMaxCells});
  const int width = static_cast<int>(std::ceil((a_max - a_min) / cell)) + 1;
  const int height = static_cast<int>(std::ceil((b_max - b_min) / cell)) + 1;
  std::vector<unsigned char> covered(static_cast<size_t>(width) * height, 0);
  // Cell (x, y) has its centre at (a_min + (x + ½) cell, b_min + (y + ½) cell).
  for (int t = 0; t < draped.num_triangles(); ++t) {
    const int i0 = draped.triangles(t, 0), i1 = draped.triangles(t, 1), i2 = draped.triangles(t, 2);
    const double ax = a[i0], ay = b[i0], bx = a[i1], by = b[i1], cx = a[i2], cy = b[i2];
    const double area2 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax);
    if (std::abs(area2) < 1e-18) continue;  // seen edge-on: no shadow of its own
    const int x0 = std::max(0, static_cast<int>((std::min({ax, bx, cx}) - a_min) / cell - 1));
    const int x1 = std::min(width - 1, static_cast<int>((std::max({ax, bx, cx}) - a_min) / cell));
    const int y0 = std::max(0, static_cast<int>((std::min({ay, by, cy}) - b_min) / cell - 1));
    const int y1 = std::min(height - 1, static_cast<int>((std::max({ay, by, cy}) - b_min) / cell));
    const double s = area2 > 0 ? 1 : -1;
    for (int y = y0; y <= y1; ++y) {
      const double py = b_min + (y + 0.5) * cell;
      for (int x = x0; x <= x1; ++x) {
        const double px = a_min + (x + 0.5) * cell;
        const double w0 = s * ((bx - px) * (cy - py) - (by - py) * (cx - px));
        const double w1 = s * ((cx - px) * (ay - py) - (cy - py) * (ax - px));
        const double w2 = s * ((ax - px) * (by - py) - (ay - py) * (bx - px));
        if (w0 >= 0 && w1 >= 0 && w2 >= 0) covered[static_cast<size_t>(y) * width + x] = 1;
      }
    }
  }
  long cells = 0;
  for (unsigned char c : covered) cells += c;
  out.shadow_area_m2 = cells * cell * cell;
  out.resolution_m = cell;
  out.coefficient =
      (out.shadow_area_m2 - out.disk_area_m2) / (out.specimen_area_m2 - out.disk_area_m2);
  return out;
}

}  // namespace drapelab::sim
