#include "measure/chamfer.h"

#include <algorithm>
#include <cmath>
#include <cstddef>

#include "core/error.h"

namespace drapelab::measure {

namespace {
constexpr int kShift = 16;
const uint32_t kEdge = static_cast<uint32_t>(std::lround(0.955 * (1 << kShift)));
const uint32_t kDiagonal = static_cast<uint32_t>(std::lround(1.3693 * (1 << kShift)));
// "Far": 32768 px after scaling; crops up to 20000 px in width + height add steps to it without
// overflow.
constexpr uint32_t kFar = 1u << 31;
}  // namespace

void ChamferDistance3x3::Compute(const uint8_t* source, int width, int height, float* out) {
  // A path adds at most width + height steps to kFar, each at most a diagonal.
  DRAPELAB_CHECK(width > 0 && height > 0 && width + height <= 20000,
                 "chamfer crop of " << width << "x" << height << " px (width + height <= 20000)");
  const int stride = width + 2;
  buffer_.resize(static_cast<size_t>(stride) * (height + 2));
  // Only the frame needs "far": the forward pass writes every pixel of the crop.
  std::fill(buffer_.begin(), buffer_.begin() + stride, kFar);
  std::fill(buffer_.end() - stride, buffer_.end(), kFar);
  uint32_t* t = buffer_.data() + stride + 1;  // (0, 0) of the crop
  // Forward pass: the neighbours above and to the left.
  for (int y = 0; y < height; ++y) {
    const uint8_t* s = source + static_cast<size_t>(y) * width;
    uint32_t* r = t + static_cast<std::ptrdiff_t>(y) * stride;
    r[-1] = r[width] = kFar;
    const uint32_t* up = r - stride;
    uint32_t left = kFar;
    for (int x = 0; x < width; ++x) {
      uint32_t v = 0;
      if (!s[x]) {
        v = up[x - 1] + kDiagonal;
        const uint32_t b = up[x] + kEdge, c = up[x + 1] + kDiagonal, d = left + kEdge;
        if (b < v) v = b;
        if (c < v) v = c;
        if (d < v) v = d;
      }
      r[x] = left = v;
    }
  }
  // Backward pass: the neighbours below and to the right.
  const float scale = 1.0f / (1 << kShift);
  for (int y = height - 1; y >= 0; --y) {
    uint32_t* r = t + static_cast<std::ptrdiff_t>(y) * stride;
    const uint32_t* down = r + stride;
    float* o = out + static_cast<size_t>(y) * width;
    uint32_t right = kFar;
    for (int x = width - 1; x >= 0; --x) {
      uint32_t v = r[x];
      const uint32_t a = down[x + 1] + kDiagonal, b = down[x] + kEdge, c = down[x - 1] + kDiagonal,
                     d = right + kEdge;
      if (a < v) v = a;
      if (b < v) v = b;
      if (c < v) v = c;
      if (d < v) v = d;
      r[x] = right = v;
      o[x] = static_cast<float>(v) * scale;
    }
  }
}

}  // namespace drapelab::measure
