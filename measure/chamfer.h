#pragma once
// Two-pass chamfer distance transform on small crops, without allocations per call.
#include <cstdint>
#include <vector>

namespace drapelab::measure {

/// Chamfer distance (Borgefors, "Distance transformations in digital images", CVGIP 34, 1986)
/// with the 3×3 weights a = 0.955 (edge step), b = 1.3693 (diagonal step), the weights
/// cv::distanceTransform uses for DIST_L2 with DIST_MASK_3, in 16-bit fixed point as it does.
/// Reuses its buffer between calls, for the thousands of small crops of a grid detection (a
/// square's neighbourhood, an intersection's minimax point), where cv::distanceTransform
/// allocates on every call (measured on the benchmark frame: the minimax seeds 12.5 → 8.6 ms
/// with a first version of this class, both passes further sped up since).
class ChamferDistance3x3 {
 public:
  /// `source`: width × height bytes, row-major; nonzero = a source pixel (distance 0);
  /// width + height ≤ 20000 (an internal error beyond).
  /// `out`: width × height distances in pixels to the nearest source pixel through the crop;
  /// with no source pixel in the crop, every distance is ≥ 3.2e4 (too far to matter).
  void Compute(const uint8_t* source, int width, int height, float* out);

 private:
  std::vector<uint32_t> buffer_;  // (width + 2) × (height + 2), a frame of "far" around the crop
};

}  // namespace drapelab::measure
