#include "measure/chamfer.h"

#include <algorithm>
#include <cmath>
#include <cstddef>

namespace drapelab::measure {

namespace {
constexpr int kShift = 16;
const uint32_t kEdge = static_cast<uint32_t>(std::lround(0.955 * (1 << kShift)));
const uint32_t kDiagonal = static_cast<uint32_t>(std::lround(1.3693 * (1 << kShift)));
// "Far": 32768 px after scaling; crops up to 2e4 px across add steps to it without overflow.
constexpr uint32_t kFar = 1u << 31;
}  // namespace

void ChamferDistance3x3::Compute(const uint8_t* source, int width, int height, float* out) {
  const int stride = width + 2;
  buffer_.assign(static_cast<size_t>(stride) * (height + 2), kFar);
  uint32_t* t = buffer_.data() + stride + 1;  // (0, 0) of the crop
  // Forward pass: the neighbours above and to the left.
  for (int y = 0; y < height; ++y) {
    const uint8_t* s = source + static_cast<size_t>(y) * width;
    uint32_t* r = t + static_cast<std::ptrdiff_t>(y) * stride;
    for (int x = 0; x < width; ++x) {
      if (s[x]) {
        r[x] = 0;
        continue;
      }
      const uint32_t* up = r + x - stride;
      r[x] = std::min({up[-1] + kDiagonal, up[0] + kEdge, up[1] + kDiagonal, r[x - 1] + kEdge});
    }
  }
  // Backward pass: the neighbours below and to the right.
  const float scale = 1.0f / (1 << kShift);
  for (int y = height - 1; y >= 0; --y) {
    uint32_t* r = t + static_cast<std::ptrdiff_t>(y) * stride;
    float* o = out + static_cast<size_t>(y) * width;
    for (int x = width - 1; x >= 0; --x) {
      const uint32_t* down = r + x + stride;
      const uint32_t v = std::min(
          {r[x], down[1] + kDiagonal, down[0] + kEdge, down[-1] + kDiagonal, r[x + 1] + kEdge});
      r[x] = v;
      o[x] = static_cast<float>(v) * scale;
    }
  }
}

}  // namespace drapelab::measure
