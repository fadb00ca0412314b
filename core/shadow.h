#pragma once
/// The shadow of a surface on a plane: the union of its triangles projected along the plane's
/// normal, rasterised in square cells; and the nodes of that shadow's outline. Shared by the
/// simulated Cusick drape (sim/drape_coefficient.h) and the measured one (measure/drape_shadow.h),
/// so that both are measured the same way.
#include <cstdint>
#include <vector>

#include "core/types.h"

namespace drapelab {

struct ShadowRaster {
  Vector3d plane_point_m = Vector3d::Zero();  ///< the plane's origin, m
  Vector3d e1 = Vector3d::UnitX();            ///< in-plane axes (orthonormal, ⟂ normal)
  Vector3d e2 = Vector3d::UnitY();
  double cell_m = 0;                ///< the cells' side, m
  double a_min_m = 0, b_min_m = 0;  ///< cell (x, y) has its centre at (a_min + (x + ½) cell,
                                    ///< b_min + (y + ½) cell) along (e1, e2) from plane_point
  int width = 0, height = 0;        ///< cells
  std::vector<uint8_t> covered;     ///< width × height, row-major: 1 = in the shadow
  int64_t num_covered = 0;          ///< cells covered
  int64_t num_filled = 0;           ///< of those, cells added by fill_holes
  double area_m2() const { return static_cast<double>(num_covered) * cell_m * cell_m; }
  bool at(int x, int y) const { return covered[static_cast<size_t>(y) * width + x] != 0; }
  /// The in-plane coordinates (along e1, e2) of a point, m.
  Vector2d InPlane(const Vector3d& p_m) const {
    const Vector3d d = p_m - plane_point_m;
    return Vector2d(d.dot(e1), d.dot(e2));
  }
};

/// Rasterises the projection of `triangles` (rows of 0-based indices into `xyz_m`, N×3 in m)
/// onto the plane through `plane_point_m` with normal `normal` (any length > 0) in cells of
/// `resolution_m` (made coarser where the shadow would need more than 4096 cells along an axis).
/// A cell counts when its centre lies in a projected triangle; triangles seen edge-on add none.
/// Rows of `xyz_m` that no triangle uses may be non-finite. With `fill_holes`, cells enclosed by
/// the shadow (not 4-connected to the raster's border through uncovered cells) count too: the
/// shadow within its outline, as Cusick's traced outline measures it.
/// The in-plane axis e1 is `e1_hint` projected onto the plane where that is not (nearly)
/// parallel to the normal, else an arbitrary direction; e2 = normal × e1.
/// Throws InputError for no triangles, an index out of range, a used vertex that is not finite,
/// a zero normal or a resolution ≤ 0.
ShadowRaster RasterizeShadow(const MatrixX3d& xyz_m, const MatrixX3i& triangles,
                             const Vector3d& plane_point_m, const Vector3d& normal,
                             double resolution_m, bool fill_holes,
                             const Vector3d& e1_hint = Vector3d::Zero());

/// The Cusick drape coefficient DC = (A_s − A_d) / (A_D − A_d) of a shadow A_s on a disk A_d
/// under a flat specimen A_D (all m²; Cusick 1968).
inline double CusickCoefficient(double shadow_m2, double specimen_m2, double disk_m2) {
  return (shadow_m2 - disk_m2) / (specimen_m2 - disk_m2);
}

/// The outline's radius about `centre` (in-plane coordinates, m) in `num_bins` equal sectors:
/// the largest distance from it to the centre of a covered cell in each sector (0 where none).
std::vector<double> ShadowRadiusProfile(const ShadowRaster& shadow, const Vector2d& centre_m,
                                        int num_bins = 360);

/// The number of nodes (folds) of a drape's shadow: the outline's excursions beyond its mean
/// radius about `centre`, counted on the radius profile (ShadowRadiusProfile, 1° sectors)
/// smoothed by a circular moving average over ±`smoothing_deg`. 0 for a round outline (no
/// excursion from the mean by more than a cell).
int CountShadowNodes(const ShadowRaster& shadow, const Vector2d& centre_m,
                     double smoothing_deg = 10.0);

}  // namespace drapelab
