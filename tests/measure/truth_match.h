#pragma once
// Matching a measured corner to the renderer's corner truth (datasets::CornerTruth).
#include <limits>

#include "core/types.h"
#include "datasets/render.h"

namespace drapelab::measure::testing_truth {

/// Index of the true intersection visible in the left image nearest to `px_left` (pixels),
/// whatever its label, and its distance (pixels); −1 when none is visible.
inline int NearestVisibleLeft(const datasets::CornerTruth& truth, const Vector2d& px_left,
                              double* distance_px) {
  int best = -1;
  double best_d = std::numeric_limits<double>::infinity();
  for (int k = 0; k < truth.size(); ++k) {
    if (!truth.visible_left(k)) continue;
    const double d = (truth.px_left.row(k).transpose() - px_left).norm();
    if (d < best_d) {
      best_d = d;
      best = k;
    }
  }
  *distance_px = best_d;
  return best;
}

}  // namespace drapelab::measure::testing_truth
