#pragma once
/// ClothMesh: the "uv-xyz mesh" of DESIGN.md — rest coordinates and 3D positions of a cloth.
#include <string>

#include "core/types.h"

namespace drapelab {

/// A triangle mesh of a cloth.
///  - uv:        N×2, rest (u,v) coordinates of the flat cloth, metres (u warp, v weft).
///  - xyz:       N×3, positions, metres (a measured mesh: left camera frame; a simulated one:
///               the scene's world frame).
///  - valid:     N, 1 where xyz is known (measured meshes have missing corners), 0 elsewhere.
///  - ij:        N×2 grid index (i along u, j along v) or (-1,-1) where the vertex is not a
///               grid intersection.
///  - triangles: M×3 vertex indices, 0-based, counter-clockwise in the (u,v) plane.
struct ClothMesh {
  MatrixX2d uv;
  MatrixX3d xyz;
  VectorXu8 valid;
  MatrixX2i ij;
  MatrixX3i triangles;

  int num_vertices() const { return static_cast<int>(uv.rows()); }
  int num_triangles() const { return static_cast<int>(triangles.rows()); }

  /// A regular grid of num_u × num_v vertices with rest uv = origin_uv_m + (i·pitch_u_m,
  /// j·pitch_v_m), vertex index i + num_u·j, every vertex a grid intersection (ij set), each
  /// grid cell split into two triangles along alternating diagonals. xyz = (u, v, 0), valid = 1.
  /// Throws InputError unless num_u, num_v ≥ 2 and the pitches are positive and finite.
  static ClothMesh FromGrid(int num_u, int num_v, double pitch_u_m, double pitch_v_m,
                            const Vector2d& origin_uv_m = Vector2d::Zero());

  /// The rest rectangle u ∈ [0, width_m], v ∈ [0, height_m] meshed at (about) spacing_m:
  /// round(width/spacing)+1 by round(height/spacing)+1 vertices, evenly spaced so that the
  /// rectangle is covered exactly. ij = (-1,-1) (these are simulation vertices, not grid
  /// intersections). Throws InputError for non-positive or non-finite sizes.
  static ClothMesh FromRectangle(double width_m, double height_m, double spacing_m);

  /// Checks shapes agree, indices are in range, every valid xyz and every uv is finite, no
  /// triangle has (near) zero rest area (relative to the mean) and no two triangles have the same
  /// three vertices. Throws InputError naming `what` (e.g. the file the mesh came from) and the
  /// first offending vertex/triangle.
  void Validate(const std::string& what = "mesh") const;

  /// Rest area of triangle t, m² (from uv).
  double RestArea(int t) const;
};

}  // namespace drapelab
