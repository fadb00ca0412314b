#include "core/cloth_mesh.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "core/error.h"

namespace drapelab {

ClothMesh ClothMesh::FromGrid(int num_u, int num_v, double pitch_u_m, double pitch_v_m,
                              const Vector2d& origin_uv_m) {
  DRAPELAB_CHECK_INPUT(num_u >= 2 && num_v >= 2,
                       "grid must have at least 2×2 vertices, got " << num_u << "×" << num_v);
  DRAPELAB_CHECK_INPUT(
      std::isfinite(pitch_u_m) && std::isfinite(pitch_v_m) && pitch_u_m > 0 && pitch_v_m > 0,
      "grid pitch must be positive and finite, got " << pitch_u_m << " × " << pitch_v_m << " m");
  ClothMesh mesh;
  const int n = num_u * num_v;
  mesh.uv.resize(n, 2);
  mesh.xyz.resize(n, 3);
  mesh.valid.setOnes(n);
  mesh.ij.resize(n, 2);
  for (int j = 0; j < num_v; ++j) {
    for (int i = 0; i < num_u; ++i) {
      const int k = i + num_u * j;
      mesh.uv(k, 0) = origin_uv_m.x() + i * pitch_u_m;
      mesh.uv(k, 1) = origin_uv_m.y() + j * pitch_v_m;
      mesh.xyz.row(k) << mesh.uv(k, 0), mesh.uv(k, 1), 0.0;
      mesh.ij(k, 0) = i;
      mesh.ij(k, 1) = j;
    }
  }
  mesh.triangles.resize(2 * (num_u - 1) * (num_v - 1), 3);
  int t = 0;
  for (int j = 0; j + 1 < num_v; ++j) {
    for (int i = 0; i + 1 < num_u; ++i) {
      const int a = i + num_u * j, b = a + 1, c = a + num_u, d = c + 1;
      // Alternate the diagonal so the mesh has no preferred shear direction.
      if ((i + j) % 2 == 0) {
        mesh.triangles.row(t++) << a, b, d;
        mesh.triangles.row(t++) << a, d, c;
      } else {
        mesh.triangles.row(t++) << a, b, c;
        mesh.triangles.row(t++) << b, d, c;
      }
    }
  }
  return mesh;
}

ClothMesh ClothMesh::FromRectangle(double width_m, double height_m, double spacing_m) {
  DRAPELAB_CHECK_INPUT(std::isfinite(width_m) && std::isfinite(height_m) &&
                           std::isfinite(spacing_m) && width_m > 0 && height_m > 0 && spacing_m > 0,
                       "cloth size and spacing must be positive and finite, got width "
                           << width_m << " m, height " << height_m << " m, spacing " << spacing_m
                           << " m");
  // Checked before rounding: lround of a ratio beyond the range of long is undefined.
  DRAPELAB_CHECK_INPUT(width_m / spacing_m <= 1e8 && height_m / spacing_m <= 1e8,
                       "cloth mesh of width " << width_m << " m, height " << height_m
                                              << " m at spacing " << spacing_m
                                              << " m is too large");
  const int nu = std::max(1, static_cast<int>(std::lround(width_m / spacing_m))) + 1;
  const int nv = std::max(1, static_cast<int>(std::lround(height_m / spacing_m))) + 1;
  DRAPELAB_CHECK_INPUT(static_cast<long long>(nu) * nv <= 50'000'000,
                       "cloth mesh of " << nu << "×" << nv << " vertices is too large");
  ClothMesh mesh = FromGrid(nu, nv, width_m / (nu - 1), height_m / (nv - 1));
  mesh.ij.setConstant(-1);
  return mesh;
}

double ClothMesh::RestArea(int t) const {
  const Vector2d a = uv.row(triangles(t, 0)).transpose();
  const Vector2d b = uv.row(triangles(t, 1)).transpose();
  const Vector2d c = uv.row(triangles(t, 2)).transpose();
  const Vector2d e1 = b - a, e2 = c - a;
  return 0.5 * std::abs(e1.x() * e2.y() - e1.y() * e2.x());
}

void ClothMesh::Validate(const std::string& what) const {
  const int n = num_vertices();
  DRAPELAB_CHECK_INPUT(n > 0, what << ": mesh has no vertices");
  DRAPELAB_CHECK_INPUT(xyz.rows() == n,
                       what << ": xyz has " << xyz.rows() << " rows but uv has " << n);
  DRAPELAB_CHECK_INPUT(valid.size() == n,
                       what << ": valid has " << valid.size() << " entries but uv has " << n);
  DRAPELAB_CHECK_INPUT(ij.rows() == n,
                       what << ": ij has " << ij.rows() << " rows but uv has " << n);
  for (int k = 0; k < n; ++k) {
    DRAPELAB_CHECK_INPUT(std::isfinite(uv(k, 0)) && std::isfinite(uv(k, 1)),
                         what << ": vertex " << k << " has a non-finite uv");
    if (valid(k)) {
      DRAPELAB_CHECK_INPUT(xyz.row(k).allFinite(),
                           what << ": vertex " << k << " is marked valid but has non-finite xyz ("
                                << xyz(k, 0) << ", " << xyz(k, 1) << ", " << xyz(k, 2) << ")");
    }
  }
  const int m = num_triangles();
  double total_area = 0.0;
  for (int t = 0; t < m; ++t) {
    for (int c = 0; c < 3; ++c) {
      const int v = triangles(t, c);
      DRAPELAB_CHECK_INPUT(v >= 0 && v < n, what << ": triangle " << t << " refers to vertex " << v
                                                 << ", outside 0.." << n - 1);
    }
    DRAPELAB_CHECK_INPUT(triangles(t, 0) != triangles(t, 1) && triangles(t, 1) != triangles(t, 2) &&
                             triangles(t, 0) != triangles(t, 2),
                         what << ": triangle " << t << " repeats a vertex");
    total_area += RestArea(t);
  }
  // The same three vertices twice (in any order): a doubled face, not a surface. It made every
  // edge of a mesh listed twice look interior and its curvature NaN.
  std::vector<std::array<int, 4>> sorted(m);  // sorted vertex indices, then the triangle
  for (int t = 0; t < m; ++t) {
    std::array<int, 3> v = {triangles(t, 0), triangles(t, 1), triangles(t, 2)};
    std::sort(v.begin(), v.end());
    sorted[t] = {v[0], v[1], v[2], t};
  }
  std::sort(sorted.begin(), sorted.end());
  for (int k = 1; k < m; ++k) {
    const auto& a = sorted[k - 1];
    const auto& b = sorted[k];
    if (a[0] != b[0] || a[1] != b[1] || a[2] != b[2]) continue;
    const int first = std::min(a[3], b[3]), again = std::max(a[3], b[3]);
    DRAPELAB_CHECK_INPUT(false, what << ": triangle " << again << " (vertices "
                                     << triangles(again, 0) << ", " << triangles(again, 1) << ", "
                                     << triangles(again, 2) << ") repeats triangle " << first
                                     << " (the same three vertices)");
  }
  if (m > 0) {
    const double mean_area = total_area / m;
    DRAPELAB_CHECK_INPUT(mean_area > 0, what << ": every triangle has zero rest area");
    for (int t = 0; t < m; ++t) {
      DRAPELAB_CHECK_INPUT(RestArea(t) > 1e-8 * mean_area,
                           what << ": triangle " << t << " (vertices " << triangles(t, 0) << ", "
                                << triangles(t, 1) << ", " << triangles(t, 2)
                                << ") has zero rest area (degenerate)");
    }
  }
}

}  // namespace drapelab
