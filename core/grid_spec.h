#pragma once
/// GridSpec: the printed grid on the cloth (`drapelab measure --grid 21x25 --pitch-mm 20`).
#include <string>
#include <string_view>

#include "core/types.h"

namespace drapelab {

/// A printed grid of num_u × num_v line intersections. Intersection (i,j), i ∈ [0,num_u),
/// j ∈ [0,num_v), has rest uv = origin_uv_m + (i·pitch_u_m, j·pitch_v_m); (0,0) is the
/// bottom-left intersection as seen by the camera, i to image-right, j to image-up.
struct GridSpec {
  int num_u = 21;                           ///< intersections along u (first index i)
  int num_v = 25;                           ///< intersections along v (second index j)
  double pitch_u_m = 0.02;                  ///< line spacing along u, metres
  double pitch_v_m = 0.02;                  ///< line spacing along v, metres
  Vector2d origin_uv_m = Vector2d::Zero();  ///< rest uv of intersection (0,0), metres

  Vector2d RestUv(int i, int j) const {
    return origin_uv_m + Vector2d(i * pitch_u_m, j * pitch_v_m);
  }
  int num_intersections() const { return num_u * num_v; }
  /// Throws InputError unless counts ≥ 2 and pitches positive/finite.
  void Validate(const std::string& what = "grid") const;
  /// Parses "21x25" into num_u, num_v (throws InputError naming the text).
  static GridSpec Parse(std::string_view counts, double pitch_u_m, double pitch_v_m);
};

}  // namespace drapelab
