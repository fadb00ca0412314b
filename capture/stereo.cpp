#include "capture/stereo.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <sstream>
#include <utility>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/segmentation.h"
#include "core/error.h"

namespace drapelab::capture {

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

cv::Mat ToCvMat(const Eigen::MatrixXd& m) {
  cv::Mat out(static_cast<int>(m.rows()), static_cast<int>(m.cols()), CV_64F);
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) out.at<double>(r, c) = m(r, c);
  return out;
}

cv::Mat ToGray(const cv::Mat& image) {
  if (image.channels() == 1) return image;
  cv::Mat gray;
  cv::cvtColor(image, gray, image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  return gray;
}

int RoundUp16(int n) {
  return ((std::max(n, 16) + 15) / 16) * 16;
}

/// The dominant disparity of a rectified pair, d = x_l − x_r in full-resolution px, and the
/// phase correlation's peak (*peak, 0–1); NaN when the images are too small.
double DominantDisparity(const cv::Mat& left, const cv::Mat& right, double* peak) {
  // At most 320 px wide, cropped about the centre to sizes the DFT factors well (an awkward
  // size such as Aloe's 555 rows costs 10× more).
  const int factor = std::max(1, (left.cols + 319) / 320);
  cv::Mat l, r;  // downsampled first, then grey (4× cheaper than the other way round)
  cv::resize(left, l, cv::Size(), 1.0 / factor, 1.0 / factor, cv::INTER_AREA);
  cv::resize(right, r, cv::Size(), 1.0 / factor, 1.0 / factor, cv::INTER_AREA);
  l = ToGray(l);
  r = ToGray(r);
  auto fast_size = [](int n) {
    while (n > 1 && cv::getOptimalDFTSize(n) != n) --n;
    return n;
  };
  const cv::Rect roi((l.cols - fast_size(l.cols)) / 2, (l.rows - fast_size(l.rows)) / 2,
                     fast_size(l.cols), fast_size(l.rows));
  *peak = 0;
  if (roi.width < 16 || roi.height < 16) return std::numeric_limits<double>::quiet_NaN();
  l(roi).convertTo(l, CV_32F);
  r(roi).convertTo(r, CV_32F);
  cv::Mat window;
  cv::createHanningWindow(window, l.size(), CV_32F);
  const cv::Point2d shift = cv::phaseCorrelate(l, r, window, peak);  // of right against left
  return -factor * shift.x;                                          // x_r = x_l − d
}

/// StereoMatcherOptions::check_pair_order on a rectified pair and its search range
/// [min_disparity, min_disparity + num_disparities): throws InputError when the images were given
/// the wrong way round. Either the dominant disparity is negative, below the range (by more than
/// 5 % of its width, at least 2 px), and its mirror lies inside it (±16 px); or, where the range
/// spans zero (a converging rig, where the sign cannot tell) and `rectify_swapped` is given (it
/// rectifies the original pair the other way round: calibrated pairs), the pair rectified the
/// other way round lines up with a correlation peak over 1.5× sharper (rotated: 0.24 against
/// 0.12) and its disparity inside the range.
void CheckPairOrder(const cv::Mat& left, const cv::Mat& right, int min_disparity,
                    int num_disparities,
                    const std::function<std::pair<cv::Mat, cv::Mat>()>& rectify_swapped = {}) {
  double peak = 0;
  const double d = DominantDisparity(left, right, &peak);
  if (!std::isfinite(d)) return;
  const int max_disparity = min_disparity + num_disparities - 1;
  std::ostringstream s;
  s.precision(3);
  s << "stereo: the left and right images look swapped: ";
  const char* kAdvice =
      "; give the left camera's image as the left one (StereoMatcherOptions::check_pair_order "
      "skips this check)";
  // Below the range by a margin (a dominant disparity just under it can be calibration error);
  // the mirror within it, with a block's slack at either end.
  const double margin = std::max(2.0, 0.05 * num_disparities);
  const double lo = min_disparity - 16.0, hi = min_disparity + num_disparities + 16.0;
  constexpr double kMinPeak = 0.05;
  if (peak >= kMinPeak && d < 0 && d < min_disparity - margin && -d >= lo && -d <= hi) {
    s << "the right image is shifted " << -d
      << " px to the right of the left one (phase correlation of the rectified pair, peak " << peak
      << "), a disparity of " << d << " px, below the search range " << min_disparity << ".."
      << max_disparity << " px, whose mirror " << -d << " px lies inside it" << kAdvice;
    throw InputError(s.str());
  }
  if (!rectify_swapped || min_disparity >= 0 || max_disparity < 0) return;
  const auto [left_swapped, right_swapped] = rectify_swapped();
  double peak_swapped = 0;
  const double d_swapped = DominantDisparity(left_swapped, right_swapped, &peak_swapped);
  constexpr double kMinSwappedPeak = 0.1, kMinRatio = 1.5;
  if (std::isfinite(d_swapped) && peak_swapped >= kMinSwappedPeak &&
      peak_swapped > kMinRatio * peak && d_swapped >= min_disparity && d_swapped <= max_disparity) {
    s << "rectified the other way round they line up (phase correlation peak " << peak_swapped
      << " against " << peak << " as given, disparity " << d_swapped
      << " px within the search range " << min_disparity << ".." << max_disparity << " px)"
      << kAdvice;
    throw InputError(s.str());
  }
}

/// SGBM/BM fixed-point output (×16) → float px with NaN invalid.
cv::Mat FixedToFloat(const cv::Mat& fixed16, int min_disparity) {
  cv::Mat out(fixed16.size(), CV_32F);
  const short invalid_below = static_cast<short>(min_disparity * 16);
  for (int y = 0; y < fixed16.rows; ++y) {
    const short* s = fixed16.ptr<short>(y);
    float* d = out.ptr<float>(y);
    for (int x = 0; x < fixed16.cols; ++x) d[x] = s[x] < invalid_below ? kNaN : s[x] / 16.0f;
  }
  return out;
}

int CountFinite(const cv::Mat& m) {
  int n = 0;
  for (int y = 0; y < m.rows; ++y) {
    const float* p = m.ptr<float>(y);
    for (int x = 0; x < m.cols; ++x) n += std::isfinite(p[x]);
  }
  return n;
}

/// Columns added on each side of both rectified images before matching (see
/// StereoMatcherOptions::pad_borders).
struct MatchingPad {
  int left = 0, right = 0;
};

/// OpenCV's SGBM computes disparities only for left columns x ≥ maxD = min_disparity +
/// num_disparities (calcPixelCostBT / computeDisparitySGBM: minX1 = max(maxD, 0), so that every
/// candidate x − d stays inside the right image) and, for a negative min_disparity, only for
/// x < W + min_disparity; StereoBM's valid ROI is the same band narrowed by half a block.
/// Padding both images by num_disparities (+ a block) on the left and by −min_disparity (+ a
/// block) on the right moves that band into the padding: every left pixel x ≥ min_disparity,
/// the first that can match at all, gets a disparity.
MatchingPad PadFor(const StereoMatcherOptions& o) {
  if (!o.pad_borders) return {};
  return {RoundUp16(o.num_disparities) + o.block_size,
          std::max(0, -o.min_disparity) + o.block_size};
}

cv::Mat PadImage(const cv::Mat& image, MatchingPad pad) {
  if (pad.left == 0 && pad.right == 0) return image;
  cv::Mat out;
  cv::copyMakeBorder(image, out, 0, 0, pad.left, pad.right, cv::BORDER_CONSTANT,
                     cv::Scalar::all(0));
  return out;
}

/// The matcher's fixed-point output (×16) on the padded grid → a view of the original columns,
/// in place. Matches whose right pixel x − d lies in the padding (left of the right image's
/// first column, or right of its last) are set invalid (16 · (min_disparity − 1)): they found
/// the constant border, not the scene.
cv::Mat CropMatched(const cv::Mat& fixed_padded, MatchingPad pad, int width, int min_disparity) {
  if (pad.left == 0 && pad.right == 0) return fixed_padded;
  cv::Mat fixed = fixed_padded(cv::Rect(pad.left, 0, width, fixed_padded.rows));
  const short invalid_below = static_cast<short>(16 * min_disparity),
              invalid = static_cast<short>(16 * (min_disparity - 1));
  for (int y = 0; y < fixed.rows; ++y) {
    short* s = fixed.ptr<short>(y);
    for (int x = 0; x < width; ++x) {
      if (s[x] < invalid_below) continue;
      const int xr16 = 16 * x - s[x];  // 16 · (x − d)
      if (xr16 < 0 || xr16 > 16 * (width - 1)) s[x] = invalid;
    }
  }
  return fixed;
}

/// matcher->compute on the padded pair, cropped (CropMatched) into `fixed` (CV_16S ×16).
void ComputePadded(cv::StereoMatcher& matcher, const cv::Mat& left, const cv::Mat& right,
                   const StereoMatcherOptions& o, cv::Mat& padded_buffer, cv::Mat* fixed) {
  const MatchingPad pad = PadFor(o);
  matcher.compute(PadImage(left, pad), PadImage(right, pad), padded_buffer);
  *fixed = CropMatched(padded_buffer, pad, left.cols, o.min_disparity);
}

cv::Ptr<cv::StereoSGBM> MakeSgbm(const StereoMatcherOptions& o, int block, int channels,
                                 int speckle_window, int speckle_range_16, int disp12) {
  const int area = channels * block * block;
  return cv::StereoSGBM::create(
      o.min_disparity, RoundUp16(o.num_disparities), block, 8 * area, 32 * area, disp12, 63,
      o.uniqueness_ratio_percent, speckle_window, speckle_range_16,
      o.sgbm_paths == 8 ? cv::StereoSGBM::MODE_HH : cv::StereoSGBM::MODE_SGBM);
}

/// Plain OpenCV SGBM, samples/cpp/stereo_match.cpp settings.
cv::Mat MatchOpenCvSgbm(const cv::Mat& left, const cv::Mat& right, const StereoMatcherOptions& o) {
  const int block = 3;
  const int cn = left.channels();
  auto sgbm = cv::StereoSGBM::create(o.min_disparity, RoundUp16(o.num_disparities), block,
                                     8 * cn * block * block, 32 * cn * block * block, 1, 63, 10,
                                     100, 32, cv::StereoSGBM::MODE_SGBM);
  cv::Mat padded, fixed;
  ComputePadded(*sgbm, left, right, o, padded, &fixed);
  return FixedToFloat(fixed, o.min_disparity);
}

/// Triclops (seed report Table 1) on StereoBM; see docs/capture.md for the mapping.
cv::Mat MatchTriclops(const cv::Mat& left, const cv::Mat& right, const StereoMatcherOptions& o) {
  cv::Mat l = ToGray(left), r = ToGray(right);
  // Low-pass filter (Triclops "lowpass" option): 3×3 Gaussian.
  cv::GaussianBlur(l, l, cv::Size(3, 3), 0);
  cv::GaussianBlur(r, r, cv::Size(3, 3), 0);
  auto bm = cv::StereoBM::create(RoundUp16(o.num_disparities), o.block_size);
  bm->setMinDisparity(o.min_disparity);
  bm->setPreFilterType(cv::StereoBM::PREFILTER_XSOBEL);  // edge filtering
  bm->setPreFilterCap(31);
  bm->setTextureThreshold(static_cast<int>(std::lround(o.texture_threshold)));
  bm->setUniquenessRatio(o.uniqueness_ratio_percent);
  bm->setSpeckleWindowSize(o.speckle_window_px);
  bm->setSpeckleRange(static_cast<int>(std::lround(o.speckle_range_px)));  // BM: already ×16 inside
  bm->setDisp12MaxDiff(-1);
  cv::Mat padded, fixed;
  ComputePadded(*bm, l, r, o, padded, &fixed);
  return FixedToFloat(fixed, o.min_disparity);
}

/// Runs body(y0, y1) over row ranges on the OpenCV thread pool.
template <typename Body>
void ParallelRows(int rows, const Body& body) {
  cv::parallel_for_(
      cv::Range(0, rows), [&](const cv::Range& r) { body(r.start, r.end); },
      std::max(1, rows / 64));
}

/// Comparators (i < j: min → i, max → j) of a network that sorts n ≤ 32 values: Batcher's
/// odd–even merge sort for 32 inputs with every comparator that touches an index ≥ n dropped
/// (those indices hold +∞ padding, so such comparators never move anything).
std::vector<std::pair<int, int>> SortingNetwork(int n) {
  std::vector<std::pair<int, int>> net;
  constexpr int kN = 32;
  for (int p = 1; p < kN; p <<= 1)
    for (int k = p; k >= 1; k >>= 1)
      for (int j = k % p; j + k < kN; j += 2 * k)
        for (int i = 0; i < std::min(k, kN - j - k); ++i)
          if ((i + j) / (2 * p) == (i + j + k) / (2 * p) && i + j + k < n)
            net.emplace_back(i + j, i + j + k);
  return net;
}

/// k×k median (k = 3 or 5) over the valid neighbours of every valid pixel (invalid pixels
/// stay invalid; fewer than a majority of valid neighbours → unchanged), straight from the
/// SGBM output `sgbm16` (CV_16S, 16 × disparity, < 16 · min_disparity = invalid), exactly in
/// its 1/16-px fixed point. Returns CV_32F px, NaN invalid; `num_valid` ← valid pixels. Fast path:
/// where the whole window is valid, cv::medianBlur. Elsewhere (near invalid pixels and the
/// image border) 8 pixels at a time: their k² window values (0 = invalid or outside) are
/// sorted by a sorting network on 8 lanes (vectorised min/max), and with n valid values
/// the median of the valid ones, rank ⌊n/2⌋ among them, is rank k² − n + ⌊n/2⌋ of all.
cv::Mat MedianOfValid(const cv::Mat& sgbm16, int k, int min_disparity, int* num_valid) {
  DRAPELAB_CHECK(k == 3 || k == 5, "median window must be 3 or 5");
  // Reused per-thread buffers (fresh multi-MB allocations cost more in page faults than the
  // filter). (Local references: the worker threads below must see this thread's buffers.)
  thread_local cv::Mat buffers[4];
  cv::Mat &padded = buffers[0], &invalid = buffers[1], &med = buffers[2], &any_invalid = buffers[3];
  constexpr int kLanes = 8;
  const int r = k / 2, H = sgbm16.rows, W = sgbm16.cols;
  // Zero border of r px (r + kLanes on the right, so a chunk may read past the last column).
  padded.create(H + 2 * r, W + 2 * r + kLanes, CV_16S);
  padded.setTo(cv::Scalar(0));
  cv::Mat fixed = padded(cv::Rect(r, r, W, H));
  invalid.create(sgbm16.size(), CV_8U);
  // Fixed point relative to offset = min_disparity − 1: valid values are ≥ 16 and < 2¹⁵
  // (num_disparities ≤ 1024), 0 = invalid.
  const float offset = static_cast<float>(min_disparity - 1);
  const int invalid_below = 16 * min_disparity, shift = 16 * (min_disparity - 1);
  int valid = 0;
  for (int y = 0; y < H; ++y) {
    const short* s = sgbm16.ptr<short>(y);
    int16_t* f = fixed.ptr<int16_t>(y);
    uchar* inv = invalid.ptr<uchar>(y);
    for (int x = 0; x < W; ++x) {
      inv[x] = s[x] < invalid_below;
      f[x] = inv[x] ? 0 : static_cast<int16_t>(s[x] - shift);
      valid += !inv[x];
    }
  }
  if (num_valid) *num_valid = valid;
  cv::medianBlur(fixed, med, k);
  cv::dilate(invalid, any_invalid, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(k, k)));
  static const std::vector<std::pair<int, int>> net9 = SortingNetwork(9);
  static const std::vector<std::pair<int, int>> net25 = SortingNetwork(25);
  const std::vector<std::pair<int, int>>& net = k == 3 ? net9 : net25;
  const int kk = k * k;
  cv::Mat out(H, W, CV_32F);
  ParallelRows(H, [&](int y0, int y1) {
    cv::v_int16x8 v[25];
    int16_t sorted[25][kLanes];
    for (int y = y0; y < y1; ++y) {
      float* o = out.ptr<float>(y);
      const int16_t* m = med.ptr<int16_t>(y);
      const int16_t* own = fixed.ptr<int16_t>(y);
      const uchar* inv = invalid.ptr<uchar>(y);
      const uchar* ai = any_invalid.ptr<uchar>(y);
      const bool border_row = y < r || y >= H - r;
      for (int x0 = 0; x0 < W; x0 += kLanes) {
        const int n_lanes = std::min(kLanes, W - x0);
        bool slow = border_row || x0 < r || x0 + n_lanes > W - r;
        for (int l = 0; l < n_lanes && !slow; ++l) slow = ai[x0 + l] && !inv[x0 + l];
        if (!slow) {
          for (int l = 0; l < n_lanes; ++l)
            o[x0 + l] = inv[x0 + l] ? kNaN : m[x0 + l] / 16.0f + offset;
          continue;
        }
        // Window rows y−r..y+r, columns x−r..x+r: rows y..y+2r, columns x..x+2r of `padded`.
        const cv::v_int16x8 zero = cv::v_setzero_s16();
        cv::v_int16x8 count = zero;
        int i = 0;
        for (int dy = 0; dy < k; ++dy) {
          const int16_t* row = padded.ptr<int16_t>(y + dy) + x0;
          for (int dx = 0; dx < k; ++dx, ++i) {
            v[i] = cv::v_load(row + dx);
            count = count - (v[i] != zero);  // the mask is −1 where valid
          }
        }
        int16_t n[kLanes];
        cv::v_store(n, count);
        // The sort is needed only for valid pixels with a valid majority (the others keep
        // their value), e.g. not in sparse noise of the background.
        bool need_sort = false;
        for (int l = 0; l < n_lanes; ++l) need_sort |= !inv[x0 + l] && n[l] * 2 > kk;
        if (need_sort) {
          for (const auto& [a, b] : net) {
            const cv::v_int16x8 lo = cv::v_min(v[a], v[b]);
            v[b] = cv::v_max(v[a], v[b]);
            v[a] = lo;
          }
          for (int j = 0; j < kk; ++j) cv::v_store(sorted[j], v[j]);
        }
        for (int l = 0; l < n_lanes; ++l) {
          const int x = x0 + l;
          if (inv[x])
            o[x] = kNaN;
          else if (n[l] * 2 <= kk)
            o[x] = own[x] / 16.0f + offset;
          else
            o[x] = sorted[kk - n[l] + n[l] / 2][l] / 16.0f + offset;
        }
      }
    }
  });
  return out;
}

/// Band-pass (difference of low-passes) of a grey image, CV_32F: a 5×5 Gaussian (σ = 1)
/// minus a twice-applied 11×11 box (≈ Gaussian σ ≈ 4.5) — smooth, non-aliased gradients for
/// the Gauss–Newton step and insensitivity to gain/bias differences between the cameras.
/// Reusable buffers of the ridge suppression, one set per thread. A 1024×768 frame needs about
/// 30 float images; allocating them afresh on every call made the kernel zero ~90 MB of new
/// pages per frame (page faults were ~5× the arithmetic). cv::Mat::create is a no-op when the
/// size and type are unchanged, so repeated frames reuse the same memory.
struct RidgeWorkspace {
  cv::Mat f, low, L, R, Rx, Lx, d0, d_iter[2], ssd0;
  cv::Mat hi, lo, dmax, dmin, smooth;
};

RidgeWorkspace& Workspace() {
  thread_local RidgeWorkspace ws;
  return ws;
}

/// Band-pass (difference of low-passes) of a grey image into `out` (CV_32F): a 5×5 Gaussian
/// (σ = 1) minus a twice-applied 11×11 box (≈ Gaussian σ ≈ 4.5) — smooth, non-aliased
/// gradients for the Gauss–Newton step and insensitivity to gain/bias differences between
/// the cameras.
void BandPass(const cv::Mat& gray, cv::Mat& out, RidgeWorkspace& ws) {
  gray.convertTo(out, CV_32F);
  cv::GaussianBlur(out, out, cv::Size(5, 5), 1.0);
  cv::blur(out, ws.low, cv::Size(11, 11));
  cv::blur(ws.low, ws.low, cv::Size(11, 11));
  cv::subtract(out, ws.low, out);
}

void HorizontalGradient(const cv::Mat& f, cv::Mat& g) {
  const cv::Mat kernel = (cv::Mat_<float>(1, 3) << -0.5f, 0.0f, 0.5f);
  cv::filter2D(f, g, CV_32F, kernel, cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
}

/// ws.smooth = 255 where the window around a pixel is all valid and its disparity range ≤ range_px.
void SmoothWindows(const cv::Mat& d, int window_px, double range_px, RidgeWorkspace& ws) {
  ws.hi.create(d.size(), CV_32F);
  ws.lo.create(d.size(), CV_32F);
  ws.smooth.create(d.size(), CV_8U);
  ParallelRows(d.rows, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y) {
      const float* p = d.ptr<float>(y);
      float* hi = ws.hi.ptr<float>(y);
      float* lo = ws.lo.ptr<float>(y);
      for (int x = 0; x < d.cols; ++x) {
        const bool nan = p[x] != p[x];
        hi[x] = nan ? -1e9f : p[x];
        lo[x] = nan ? 1e9f : p[x];
      }
    }
  });
  const cv::Mat se = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(window_px, window_px));
  cv::dilate(ws.hi, ws.dmax, se);
  cv::erode(ws.lo, ws.dmin, se);
  const float range = static_cast<float>(range_px);
  ParallelRows(d.rows, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y) {
      const float* hi = ws.dmax.ptr<float>(y);
      const float* lo = ws.dmin.ptr<float>(y);
      uchar* sm = ws.smooth.ptr<uchar>(y);
      for (int x = 0; x < d.cols; ++x) sm[x] = hi[x] - lo[x] <= range ? 255 : 0;
    }
  });
}

/// Runs body(y0, y1) over row strips of at least min_rows rows (a few per thread), for
/// streaming passes whose halo rows are recomputed by every strip.
template <typename Body>
void ParallelStrips(int rows, int min_rows, const Body& body) {
  const int strips = std::max(1, std::min(2 * cv::getNumThreads(), rows / std::max(1, min_rows)));
  cv::parallel_for_(
      cv::Range(0, strips),
      [&](const cv::Range& r) {
        for (int k = r.start; k < r.end; ++k)
          body(static_cast<int>(static_cast<long>(rows) * k / strips),
               static_cast<int>(static_cast<long>(rows) * (k + 1) / strips));
      },
      strips);
}

/// Window sums streamed row by row (the same sums as cv::boxFilter(normalize = false,
/// BORDER_CONSTANT), accumulated in double, without full-frame intermediate images):
/// produce(yy, vals) fills kChannels rows of W per-pixel values of image row yy;
/// consume(y, sums) receives their window_px × window_px sums (float) for every row y in
/// [y0, y1). Rows and columns outside the image count as zero.
template <int kChannels, typename Produce, typename Consume>
void StreamWindowSums(int H, int W, int window_px, int y0, int y1, const Produce& produce,
                      const Consume& consume) {
  const int rad = window_px / 2;
  thread_local std::vector<double> ring, column, horizontal;
  thread_local std::vector<float> values, sums;
  ring.resize(static_cast<size_t>(window_px) * kChannels * W);
  column.assign(static_cast<size_t>(kChannels) * W, 0.0);
  horizontal.resize(static_cast<size_t>(kChannels) * W);
  values.resize(static_cast<size_t>(kChannels) * W);
  sums.resize(static_cast<size_t>(kChannels) * W);
  float* vals[kChannels];
  float* out[kChannels];
  for (int c = 0; c < kChannels; ++c) {
    vals[c] = values.data() + static_cast<size_t>(c) * W;
    out[c] = sums.data() + static_cast<size_t>(c) * W;
  }
  const int first = y0 - rad;
  for (int yy = first; yy < y1 + rad; ++yy) {
    const int age = yy - first;
    // The slot of row yy − window_px (if any) is replaced by row yy.
    double* slot = ring.data() + static_cast<size_t>(age % window_px) * kChannels * W;
    const bool had_old = age >= window_px;
    const bool inside = yy >= 0 && yy < H;
    if (inside) {
      produce(yy, vals);
      // Running sums along the row, the channels interleaved (independent dependency
      // chains); zero outside the row.
      double sum[kChannels] = {};
      double* h[kChannels];
      for (int c = 0; c < kChannels; ++c) h[c] = horizontal.data() + static_cast<size_t>(c) * W;
      const int lead = std::min(rad, W);
      for (int x = 0; x < lead; ++x)
        for (int c = 0; c < kChannels; ++c) sum[c] += vals[c][x];
      for (int x = 0; x < W; ++x) {
        if (x + rad < W)
          for (int c = 0; c < kChannels; ++c) sum[c] += vals[c][x + rad];
        for (int c = 0; c < kChannels; ++c) h[c][x] = sum[c];
        if (x - rad >= 0)
          for (int c = 0; c < kChannels; ++c) sum[c] -= vals[c][x - rad];
      }
    }
    const int y = yy - rad;
    const bool emit = y >= y0;
    for (int c = 0; c < kChannels; ++c) {
      double* col = column.data() + static_cast<size_t>(c) * W;
      double* sl = slot + static_cast<size_t>(c) * W;
      const double* h = horizontal.data() + static_cast<size_t>(c) * W;
      if (inside && had_old) {
        for (int x = 0; x < W; ++x) {
          col[x] += h[x] - sl[x];
          sl[x] = h[x];
        }
      } else if (inside) {
        for (int x = 0; x < W; ++x) {
          col[x] += h[x];
          sl[x] = h[x];
        }
      } else {
        for (int x = 0; x < W; ++x) {
          if (had_old) col[x] -= sl[x];
          sl[x] = 0.0;
        }
      }
      if (emit) {
        float* o = out[c];
        for (int x = 0; x < W; ++x) o[x] = static_cast<float>(col[x]);
      }
    }
    if (emit) consume(y, static_cast<const float* const*>(out));
  }
}

}  // namespace

std::string ToString(MatcherPreset preset) {
  switch (preset) {
    case MatcherPreset::kTriclops:
      return "triclops";
    case MatcherPreset::kSgbm:
      return "sgbm";
    case MatcherPreset::kOpenCvSgbm:
      return "opencv-sgbm";
  }
  return "unknown";
}

MatcherPreset MatcherPresetFromString(const std::string& name, const std::string& what) {
  if (name == "triclops") return MatcherPreset::kTriclops;
  if (name == "sgbm") return MatcherPreset::kSgbm;
  if (name == "opencv-sgbm") return MatcherPreset::kOpenCvSgbm;
  throw InputError(what + ": unknown matcher preset '" + name +
                   "' (valid: sgbm, triclops, opencv-sgbm)");
}

StereoMatcherOptions StereoMatcherOptions::FromPreset(MatcherPreset preset) {
  StereoMatcherOptions o;
  o.preset = preset;
  if (preset == MatcherPreset::kTriclops) {
    o.block_size = 11;       // Table 1: stereo mask 11
    o.num_disparities = 64;  // Table 1: 64 disparities
    o.left_right_check = LeftRightCheck::kNone;
    o.uniqueness_ratio_percent = 15;  // Table 1: uniqueness validation
    o.texture_threshold = 10;   // Table 1: texture validation (StereoBM units: Σ|prefiltered|)
    o.speckle_window_px = 0;    // not in Table 1
    o.refine_subpixel = false;  // Table 1: plain (parabolic) subpixel interpolation
  } else if (preset == MatcherPreset::kOpenCvSgbm) {
    o.block_size = 3;
    o.left_right_check = LeftRightCheck::kCostVolume;
    o.texture_threshold = 0;
    o.speckle_window_px = 100;
    o.speckle_range_px = 2;  // 32/16
    o.refine_subpixel = false;
    o.pad_borders = false;       // the plain reference leaves OpenCV's invalid left band
    o.check_pair_order = false;  // and matches whatever it is given
  }
  return o;
}

std::string StereoMatcherOptions::Check() const {
  std::ostringstream s;
  if (num_disparities < 1 || num_disparities > 1024)
    s << "num_disparities must be in [1, 1024], got " << num_disparities;
  else if (min_disparity < -1024 || min_disparity > 4096)
    s << "min_disparity out of range: " << min_disparity;
  else if (block_size < 1 || block_size % 2 == 0 || block_size > 51)
    s << "block_size must be odd in [1, 51], got " << block_size;
  else if (preset == MatcherPreset::kTriclops && block_size < 5)
    s << "block_size must be ≥ 5 for the triclops preset (StereoBM), got " << block_size;
  else if (sgbm_paths != 5 && sgbm_paths != 8)
    s << "sgbm_paths must be 5 or 8, got " << sgbm_paths;
  else if (!(left_right_max_diff_px >= 0))
    s << "left_right_max_diff_px must be ≥ 0";
  else if (uniqueness_ratio_percent < 0 || uniqueness_ratio_percent > 100)
    s << "uniqueness_ratio_percent must be in [0, 100]";
  else if (!(texture_threshold >= 0 && std::isfinite(texture_threshold)))
    s << "texture_threshold must be finite and ≥ 0";
  else if (median_filter_px != 0 && median_filter_px != 3 && median_filter_px != 5)
    s << "median_filter_px must be 0, 3 or 5, got " << median_filter_px;
  else if (speckle_window_px < 0)
    s << "speckle_window_px must be ≥ 0";
  else if (!(speckle_range_px >= 0))
    s << "speckle_range_px must be ≥ 0";
  else if (refine_window_px < 1 || refine_window_px % 2 == 0)
    s << "refine_window_px must be odd ≥ 1, got " << refine_window_px;
  else if (refine_iterations < 0 || refine_iterations > 50)
    s << "refine_iterations must be in [0, 50]";
  else if (!(refine_max_step_px > 0))
    s << "refine_max_step_px must be > 0";
  else if (!(refine_smooth_range_px > 0))
    s << "refine_smooth_range_px must be > 0";
  else if (plane_fit_window_px != 0 && (plane_fit_window_px < 3 || plane_fit_window_px % 2 == 0))
    s << "plane_fit_window_px must be 0 or odd ≥ 3, got " << plane_fit_window_px;
  else if (!(plane_fit_smooth_range_px > 0))
    s << "plane_fit_smooth_range_px must be > 0";
  else if (!(plane_fit_max_residual_px > 0))
    s << "plane_fit_max_residual_px must be > 0";
  else if ((min_depth_m > 0) != (max_depth_m > 0) ||
           (max_depth_m > 0 && !(max_depth_m > min_depth_m)))
    s << "depth range must have 0 < min_depth_m < max_depth_m, got " << min_depth_m << ".."
      << max_depth_m;
  else if (!(rectify_alpha >= -1 && rectify_alpha <= 1))
    s << "rectify_alpha must be in [-1, 1]";
  else if (const std::string m = segmentation.Check(); !m.empty())
    s << "segmentation: " << m;
  return s.str();
}

std::string StereoSummary::BriefReport() const {
  std::ostringstream s;
  s.precision(4);
  s << "stereo[" << ToString(preset) << "]: disparities " << min_disparity << ".."
    << (min_disparity + num_disparities - 1) << " px; valid " << num_valid << "/" << num_pixels
    << " (" << 100.0 * valid_fraction << "%) rectified";
  if (depth_valid_fraction > 0)
    s << ", " << 100.0 * depth_valid_fraction << "% of the left image with depth";
  s << "; rejected LR " << num_rejected_left_right << ", texture " << num_rejected_texture
    << ", refinement " << num_rejected_refinement << "; " << match_time_s * 1e3 << " ms";
  return s.str();
}

Rectification ComputeRectification(const StereoCalibration& calibration, double alpha) {
  calibration.Validate("calibration");
  Rectification r;
  r.size = cv::Size(calibration.image_width, calibration.image_height);
  const cv::Mat K1 = ToCvMat(calibration.left.K), K2 = ToCvMat(calibration.right.K);
  const cv::Mat D1 = ToCvMat(calibration.left.distortion),
                D2 = ToCvMat(calibration.right.distortion);
  const cv::Mat R = ToCvMat(calibration.R), T = ToCvMat(calibration.T);
  // Without CALIB_ZERO_DISPARITY: each rectified camera keeps its own principal point, so a
  // converging rig's images are not shifted towards each other by the convergence disparity
  // (which alpha then had to zoom into, cropping the original image: 1.37× and half of the
  // left image lost on datasets/scenes/rotated.json). The shift is in disparity_offset_px and Q.
  cv::stereoRectify(K1, D1, K2, D2, r.size, R, T, r.R1, r.R2, r.P1, r.P2, r.Q, 0, alpha, r.size);
  cv::initUndistortRectifyMap(K1, D1, r.R1, r.P1, r.size, CV_32FC1, r.left_map_x, r.left_map_y);
  cv::initUndistortRectifyMap(K2, D2, r.R2, r.P2, r.size, CV_32FC1, r.right_map_x, r.right_map_y);
  // A rig with the right camera above or below the left one is rectified vertically (its
  // disparity along the columns), and the matcher searches along rows: its depth came out 13 m for
  // a 1 m scene, with exit 0.
  DRAPELAB_CHECK_INPUT(
      std::abs(r.P2.at<double>(1, 3)) <= std::abs(r.P2.at<double>(0, 3)),
      "calibration: the right camera lies above or below the left one (T = ["
          << calibration.T.x() << ", " << calibration.T.y() << ", " << calibration.T.z()
          << "] m): the matcher needs the cameras side by side, the right one to the right "
             "(turn the rig, or rotate both images by 90° and calibrate them so)");
  r.focal_px = r.P1.at<double>(0, 0);
  r.baseline_m = std::abs(r.P2.at<double>(0, 3) / r.P2.at<double>(0, 0));
  r.disparity_offset_px = r.P1.at<double>(0, 2) - r.P2.at<double>(0, 2);
  // Original left pixel → rectified left pixel.
  std::vector<cv::Point2f> pixels;
  pixels.reserve(static_cast<size_t>(r.size.area()));
  for (int y = 0; y < r.size.height; ++y)
    for (int x = 0; x < r.size.width; ++x)
      pixels.emplace_back(static_cast<float>(x), static_cast<float>(y));
  std::vector<cv::Point2f> rectified;
  cv::undistortPoints(pixels, rectified, K1, D1, r.R1, r.P1,
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 1e-6));
  r.left_inverse_x.create(r.size, CV_32F);
  r.left_inverse_y.create(r.size, CV_32F);
  size_t i = 0;
  for (int y = 0; y < r.size.height; ++y) {
    float* px = r.left_inverse_x.ptr<float>(y);
    float* py = r.left_inverse_y.ptr<float>(y);
    for (int x = 0; x < r.size.width; ++x, ++i) {
      px[x] = rectified[i].x;
      py[x] = rectified[i].y;
    }
  }
  return r;
}

cv::Mat RectifyImage(const Rectification& r, const cv::Mat& image, bool right) {
  DRAPELAB_CHECK_INPUT(image.size() == r.size, "image is " << image.cols << "×" << image.rows
                                                           << " but the calibration is for "
                                                           << r.size.width << "×" << r.size.height);
  cv::Mat out;
  cv::remap(image, out, right ? r.right_map_x : r.left_map_x, right ? r.right_map_y : r.left_map_y,
            cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  return out;
}

namespace {

/// Gauss–Newton refinement on band-passed images (see RefineDisparitySubpixel). Every
/// iteration is one streamed pass (StreamWindowSums): per row, the residual e = L(x) − R(x − d)
/// and its Jacobian R_x(x − d), then the window sums Σ e R_x, Σ R_x², Σ e² and the update
/// of the row — all from the previous iterate (Jacobi), double-buffered.
int RefineOnBandPassed(const cv::Mat& L, const cv::Mat& R, const cv::Mat& Rx, cv::Mat* disparity,
                       int window_px, int iterations, double max_step_px, double smooth_range_px,
                       RidgeWorkspace& ws) {
  if (iterations == 0) return 0;
  const int H = L.rows, W = L.cols;
  cv::Mat& d = *disparity;
  d.copyTo(ws.d0);
  const cv::Mat& d0 = ws.d0;
  ws.ssd0.create(H, W, CV_32F);
  for (cv::Mat& m : ws.d_iter) m.create(H, W, CV_32F);
  // Keep a refined value only where it lowered the windowed SSD, moved ≤ max_step_px and the
  // window is a smooth surface (the box-filtered step mixes both sides of a depth edge).
  SmoothWindows(d0, window_px, smooth_range_px, ws);
  // Residual (and Jacobian) of row y for the disparity `src`, sampled by exact linear
  // interpolation along the (horizontal) epipolar line; 0 where not valid.
  auto residual_row = [&](const cv::Mat& src, int y, float* ee, float* ej, float* jj) {
    const float* dp = src.ptr<float>(y);
    const float* l = L.ptr<float>(y);
    const float* r = R.ptr<float>(y);
    const float* rxp = Rx.ptr<float>(y);
    for (int x = 0; x < W; ++x) {
      const float xr = x - dp[x];
      if (!(std::isfinite(dp[x]) && xr >= 1 && xr <= W - 2)) {
        ee[x] = 0.0f;
        if (ej) ej[x] = jj[x] = 0.0f;
        continue;
      }
      const int x0 = static_cast<int>(xr);  // xr ≥ 1, so truncation = floor
      const float t = xr - x0;
      const float e = l[x] - (r[x0] + t * (r[x0 + 1] - r[x0]));
      ee[x] = e * e;
      if (ej) {
        const float rx = rxp[x0] + t * (rxp[x0 + 1] - rxp[x0]);
        ej[x] = e * rx;
        jj[x] = rx * rx;
      }
    }
  };
  for (int it = 0; it < iterations; ++it) {
    const cv::Mat& src = it == 0 ? d0 : ws.d_iter[(it - 1) & 1];
    cv::Mat& dst = ws.d_iter[it & 1];
    ParallelStrips(H, 8 * window_px, [&](int ya, int yb) {
      StreamWindowSums<3>(
          H, W, window_px, ya, yb,
          [&](int yy, float* const* v) { residual_row(src, yy, v[0], v[1], v[2]); },
          [&](int y, const float* const* sum) {
            const float* dp = src.ptr<float>(y);
            float* out = dst.ptr<float>(y);
            if (it == 0) std::copy(sum[0], sum[0] + W, ws.ssd0.ptr<float>(y));
            for (int x = 0; x < W; ++x) {
              // r(d) = L(x) − R(x − d), ∂r/∂d = R_x(x − d): δ = −Σ r R_x / Σ R_x².
              const float xr = x - dp[x];
              const bool ok = std::isfinite(dp[x]) && xr >= 1 && xr <= W - 2;
              out[x] = ok && sum[2][x] > 1e-3f ? dp[x] - sum[1][x] / sum[2][x] : dp[x];
            }
          });
    });
  }
  // The last pass evaluates the windowed SSD of the final iterate and keeps or undoes it.
  const cv::Mat& fin = ws.d_iter[(iterations - 1) & 1];
  std::atomic<int> kept{0};
  ParallelStrips(H, 8 * window_px, [&](int ya, int yb) {
    int k = 0;
    StreamWindowSums<1>(
        H, W, window_px, ya, yb,
        [&](int yy, float* const* v) { residual_row(fin, yy, v[0], nullptr, nullptr); },
        [&](int y, const float* const* sum) {
          const float* df = fin.ptr<float>(y);
          const float* p0 = d0.ptr<float>(y);
          const float* s0 = ws.ssd0.ptr<float>(y);
          const uchar* sm = ws.smooth.ptr<uchar>(y);
          float* out = d.ptr<float>(y);
          for (int x = 0; x < W; ++x) {
            if (std::isfinite(p0[x]) &&
                !(std::abs(df[x] - p0[x]) <= max_step_px && sum[0][x] <= s0[x] && sm[x])) {
              out[x] = p0[x];
              ++k;
            } else {
              out[x] = df[x];
            }
          }
        });
    kept += k;
  });
  return kept.load();
}

/// Information-weighted local plane fit on the band-passed left gradient (see
/// SmoothDisparityLocalPlanes).
int PlanesOnGradient(const cv::Mat& Lx, cv::Mat* disparity, int window_px, double smooth_range_px,
                     double max_residual_px, RidgeWorkspace& ws) {
  cv::Mat& d = *disparity;
  const int H = d.rows, W = d.cols;
  // Moments in float about the image centre, of δ = d − mean(d): small magnitudes keep the
  // centring below (about each pixel) accurate; boxFilter accumulates in double.
  double mean_d = 0, mean_w = 0;
  long n = 0;
  for (int y = 0; y < H; ++y) {
    const float* dp = d.ptr<float>(y);
    const float* g = Lx.ptr<float>(y);
    for (int x = 0; x < W; ++x)
      if (std::isfinite(dp[x])) {
        mean_d += dp[x];
        mean_w += static_cast<double>(g[x]) * g[x];
        ++n;
      }
  }
  if (n == 0) return 0;
  mean_d /= n;
  const double w_scale = mean_w > 0 ? n / mean_w : 1.0;
  const float cx = 0.5f * W, cy = 0.5f * H;
  constexpr int kMoments = 10;  // w, wx, wy, wxx, wxy, wyy, wd, wdx, wdy, wdd
  // The window sums of the ten moments are streamed (StreamWindowSums) from a copy of the
  // input, so that rows already fitted do not feed the moments of their neighbours.
  SmoothWindows(d, window_px, smooth_range_px, ws);
  d.copyTo(ws.d_iter[0]);
  const cv::Mat& src = ws.d_iter[0];
  const double max_res2 = max_residual_px * max_residual_px;
  std::atomic<int> changed{0};
  ParallelStrips(H, 4 * window_px, [&](int ya, int yb) {
    int ch = 0;
    StreamWindowSums<kMoments>(
        H, W, window_px, ya, yb,
        [&](int y, float* const* p) {
          const float* dp = src.ptr<float>(y);
          const float* g = Lx.ptr<float>(y);
          const float yy = y - cy;
          for (int x = 0; x < W; ++x) {
            const bool ok = std::isfinite(dp[x]);
            const float wi = ok ? static_cast<float>(g[x] * g[x] * w_scale + 1e-3) : 0.0f;
            const float di = ok ? static_cast<float>(dp[x] - mean_d) : 0.0f;
            const float xx = x - cx;
            p[0][x] = wi;
            p[1][x] = wi * xx;
            p[2][x] = wi * yy;
            p[3][x] = wi * xx * xx;
            p[4][x] = wi * xx * yy;
            p[5][x] = wi * yy * yy;
            p[6][x] = wi * di;
            p[7][x] = wi * di * xx;
            p[8][x] = wi * di * yy;
            p[9][x] = wi * di * di;
          }
        },
        [&](int y, const float* const* p) {
          float* dp = d.ptr<float>(y);
          const uchar* sm = ws.smooth.ptr<uchar>(y);
          const double y0 = y - cy;
          for (int x = 0; x < W; ++x) {
            if (!sm[x] || !std::isfinite(dp[x])) continue;
            const double x0 = x - cx;
            // Weighted least squares of δ = a + b (X − x) + c (Y − y): moments about (x, y).
            const double s0 = p[0][x], wx = p[1][x], wy = p[2][x];
            const double sx = wx - x0 * s0, sy = wy - y0 * s0;
            const double sxx = p[3][x] - 2 * x0 * wx + x0 * x0 * s0;
            const double syy = p[5][x] - 2 * y0 * wy + y0 * y0 * s0;
            const double sxy = p[4][x] - x0 * wy - y0 * wx + x0 * y0 * s0;
            const double sd = p[6][x], sdx = p[7][x] - x0 * sd, sdy = p[8][x] - y0 * sd;
            // Symmetric 3×3 solve by cofactors.
            const double c00 = sxx * syy - sxy * sxy, c01 = sxy * sy - sx * syy,
                         c02 = sx * sxy - sxx * sy;
            const double det = s0 * c00 + sx * c01 + sy * c02;
            if (!(std::abs(det) > 1e-9 * s0 * s0 * s0)) continue;
            const double c11 = s0 * syy - sy * sy, c12 = sx * sy - s0 * sxy,
                         c22 = s0 * sxx - sx * sx;
            const double a = (c00 * sd + c01 * sdx + c02 * sdy) / det;
            const double b = (c01 * sd + c11 * sdx + c12 * sdy) / det;
            const double c = (c02 * sd + c12 * sdx + c22 * sdy) / det;
            const double fitted = a + mean_d;
            if (!std::isfinite(fitted) || std::abs(fitted - dp[x]) > smooth_range_px) continue;
            // Weighted mean squared residual: (Σw δ² − θᵀ(sd, sdx, sdy)) / Σw at the optimum θ.
            const double residual = (p[9][x] - (a * sd + b * sdx + c * sdy)) / s0;
            if (!(residual <= max_res2)) continue;
            dp[x] = static_cast<float>(fitted);
            ++ch;
          }
        });
    changed += ch;
  });
  return changed.load();
}

}  // namespace

int RefineDisparitySubpixel(const cv::Mat& left_gray, const cv::Mat& right_gray, cv::Mat* disparity,
                            int window_px, int iterations, double max_step_px,
                            double smooth_range_px) {
  DRAPELAB_CHECK(disparity && disparity->type() == CV_32F && disparity->size() == left_gray.size(),
                 "disparity must be CV_32F of the image size");
  RidgeWorkspace& ws = Workspace();
  BandPass(ToGray(left_gray), ws.L, ws);
  BandPass(ToGray(right_gray), ws.R, ws);
  HorizontalGradient(ws.R, ws.Rx);
  return RefineOnBandPassed(ws.L, ws.R, ws.Rx, disparity, window_px, iterations, max_step_px,
                            smooth_range_px, ws);
}

int SmoothDisparityLocalPlanes(const cv::Mat& left_gray, cv::Mat* disparity, int window_px,
                               double smooth_range_px, double max_residual_px) {
  DRAPELAB_CHECK(disparity && disparity->type() == CV_32F && disparity->size() == left_gray.size(),
                 "disparity must be CV_32F of the image size");
  RidgeWorkspace& ws = Workspace();
  BandPass(ToGray(left_gray), ws.L, ws);
  HorizontalGradient(ws.L, ws.Lx);
  return PlanesOnGradient(ws.Lx, disparity, window_px, smooth_range_px, max_residual_px, ws);
}

cv::Mat ComputeDisparityRectified(const cv::Mat& left, const cv::Mat& right,
                                  const StereoMatcherOptions& options, StereoSummary* summary) {
  const std::string problem = options.Check();
  DRAPELAB_CHECK_INPUT(problem.empty(), "stereo options: " << problem);
  DRAPELAB_CHECK_INPUT(!left.empty() && !right.empty(), "stereo: empty input image");
  DRAPELAB_CHECK_INPUT(left.cols >= 16 && left.rows >= 16,
                       "stereo: images of " << left.cols << "×" << left.rows
                                            << " px are too small to match (at least 16×16)");
  DRAPELAB_CHECK_INPUT(left.size() == right.size(),
                       "stereo: left image is " << left.cols << "×" << left.rows << ", right "
                                                << right.cols << "×" << right.rows);
  DRAPELAB_CHECK_INPUT(left.depth() == CV_8U && right.depth() == CV_8U &&
                           left.channels() == right.channels() &&
                           (left.channels() == 1 || left.channels() == 3),
                       "stereo: images must be 8-bit grey or BGR, both the same");
  // A search range wholly beyond the image width matches no pixel (it used to give an empty
  // capture and exit 0).
  DRAPELAB_CHECK_INPUT(options.min_disparity < left.cols &&
                           options.min_disparity + options.num_disparities > -left.cols,
                       "stereo: the disparity search range "
                           << options.min_disparity << ".."
                           << options.min_disparity + options.num_disparities - 1
                           << " px lies beyond the " << left.cols
                           << " px wide image, so no pixel can match (check the depth or "
                              "disparity range)");
  if (options.check_pair_order)
    CheckPairOrder(left, right, options.min_disparity, RoundUp16(options.num_disparities));
  const auto t0 = std::chrono::steady_clock::now();
  StereoSummary local;
  StereoSummary& s = summary ? *summary : local;
  s.preset = options.preset;
  s.min_disparity = options.min_disparity;
  s.num_disparities = RoundUp16(options.num_disparities);
  s.num_pixels = left.rows * left.cols;
  s.num_rejected_left_right = s.num_rejected_texture = s.num_rejected_refinement = 0;

  cv::Mat disparity;
  if (options.preset == MatcherPreset::kOpenCvSgbm) {
    disparity = MatchOpenCvSgbm(left, right, options);
    s.num_matched = CountFinite(disparity);
  } else if (options.preset == MatcherPreset::kTriclops) {
    disparity = MatchTriclops(left, right, options);
    s.num_matched = CountFinite(disparity);
  } else {
    const cv::Mat l = ToGray(left), r = ToGray(right);
    const int speckle_range_16 = static_cast<int>(std::lround(options.speckle_range_px));
    const int disp12 =
        options.left_right_check == LeftRightCheck::kCostVolume
            ? std::max(0, static_cast<int>(std::lround(options.left_right_max_diff_px)))
            : -1;
    const bool color = options.match_color && left.channels() == 3;
    auto sgbm = MakeSgbm(options, options.block_size, color ? 3 : 1, options.speckle_window_px,
                         speckle_range_16, disp12);
    const bool refine = options.refine_subpixel && options.refine_iterations > 0;
    const bool ridge = refine || options.plane_fit_window_px > 0;
    RidgeWorkspace& ws = Workspace();
    // cv::StereoSGBM (MODE_SGBM) runs on one thread: prepare the band-passed images of the
    // ridge suppression on a second one meanwhile (they do not depend on the disparity).
    // SGBM's output buffer, reused (a reference: the lambda below may run on another thread).
    thread_local cv::Mat fixed_buffer;
    cv::Mat& padded_fixed = fixed_buffer;
    cv::Mat fixed;
    cv::parallel_for_(
        cv::Range(0, 2),
        [&](const cv::Range& task) {
          for (int k = task.start; k < task.end; ++k) {
            if (k == 0) {
              ComputePadded(*sgbm, color ? left : l, color ? right : r, options, padded_fixed,
                            &fixed);
            } else if (ridge) {
              BandPass(l, ws.L, ws);
              if (options.plane_fit_window_px > 0) HorizontalGradient(ws.L, ws.Lx);
              if (refine) {
                BandPass(r, ws.R, ws);
                HorizontalGradient(ws.R, ws.Rx);
              }
            }
          }
        },
        2);
    if (options.median_filter_px >= 3) {
      disparity =
          MedianOfValid(fixed, options.median_filter_px, options.min_disparity, &s.num_matched);
    } else {
      disparity = FixedToFloat(fixed, options.min_disparity);
      s.num_matched = CountFinite(disparity);
    }
    if (options.left_right_check == LeftRightCheck::kRightMatcher) {
      // Right disparity: match the mirrored pair with the roles swapped.
      cv::Mat lf, rf, padded_r, fixed_r;
      cv::flip(color ? right : r, lf, 1);
      cv::flip(color ? left : l, rf, 1);
      ComputePadded(*sgbm, lf, rf, options, padded_r, &fixed_r);
      cv::flip(fixed_r, fixed_r, 1);
      const cv::Mat disp_r = FixedToFloat(fixed_r, options.min_disparity);
      for (int y = 0; y < disparity.rows; ++y) {
        float* dl = disparity.ptr<float>(y);
        const float* dr = disp_r.ptr<float>(y);
        for (int x = 0; x < disparity.cols; ++x) {
          if (!std::isfinite(dl[x])) continue;
          const int xr = static_cast<int>(std::lround(x - dl[x]));
          if (xr < 0 || xr >= disparity.cols ||
              !(std::abs(dr[xr] - dl[x]) <= options.left_right_max_diff_px)) {
            dl[x] = kNaN;
            ++s.num_rejected_left_right;
          }
        }
      }
    }
    if (options.texture_threshold > 0) {
      // Mean |∂I/∂x| over the block (grey levels / px); Sobel 3×3 = 8 × the slope.
      cv::Mat gx, texture;
      cv::Sobel(l, gx, CV_16S, 1, 0, 3);
      gx = cv::abs(gx);
      gx.convertTo(gx, CV_32F, 1.0 / 8.0);
      cv::boxFilter(gx, texture, CV_32F, cv::Size(options.block_size, options.block_size));
      for (int y = 0; y < disparity.rows; ++y) {
        float* d = disparity.ptr<float>(y);
        const float* t = texture.ptr<float>(y);
        for (int x = 0; x < disparity.cols; ++x) {
          if (std::isfinite(d[x]) && t[x] < options.texture_threshold) {
            d[x] = kNaN;
            ++s.num_rejected_texture;
          }
        }
      }
    }
    if (ridge) {
      if (refine) {
        s.num_rejected_refinement = RefineOnBandPassed(
            ws.L, ws.R, ws.Rx, &disparity, options.refine_window_px, options.refine_iterations,
            options.refine_max_step_px, options.refine_smooth_range_px, ws);
      }
      if (options.plane_fit_window_px > 0) {
        PlanesOnGradient(ws.Lx, &disparity, options.plane_fit_window_px,
                         options.plane_fit_smooth_range_px, options.plane_fit_max_residual_px, ws);
      }
    }
  }
  s.num_valid = CountFinite(disparity);
  s.valid_fraction = s.num_pixels > 0 ? static_cast<double>(s.num_valid) / s.num_pixels : 0;
  s.match_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return disparity;
}

void RegisterDisparityToLeft(const Rectification& r, const cv::Mat& disp, cv::Mat* depth_m,
                             cv::Mat* points_m) {
  DRAPELAB_CHECK(disp.type() == CV_32F && disp.size() == r.size,
                 "disparity must be CV_32F of the rectified size");
  DRAPELAB_CHECK(depth_m, "depth output required");
  const int H = r.size.height, W = r.size.width;
  depth_m->create(H, W, CV_32F);
  depth_m->setTo(cv::Scalar(kNaN));
  if (points_m) {
    points_m->create(H, W, CV_32FC3);
    points_m->setTo(cv::Scalar(kNaN, kNaN, kNaN));
  }
  cv::Matx44d Q;
  r.Q.convertTo(cv::Mat(4, 4, CV_64F, Q.val), CV_64F);
  cv::Matx33d R1t;
  cv::Mat(r.R1.t()).convertTo(cv::Mat(3, 3, CV_64F, R1t.val), CV_64F);
  auto at = [&](int x, int y) { return disp.at<float>(y, x); };
  for (int y = 0; y < H; ++y) {
    const float* ix = r.left_inverse_x.ptr<float>(y);
    const float* iy = r.left_inverse_y.ptr<float>(y);
    float* z_out = depth_m->ptr<float>(y);
    cv::Vec3f* p_out = points_m ? points_m->ptr<cv::Vec3f>(y) : nullptr;
    for (int x = 0; x < W; ++x) {
      const float xr = ix[x], yr = iy[x];
      if (!(xr >= 0 && yr >= 0 && xr <= W - 1 && yr <= H - 1)) continue;
      const int x0 = std::min(static_cast<int>(xr), W - 2),
                y0 = std::min(static_cast<int>(yr), H - 2);
      const float fx = xr - x0, fy = yr - y0;
      const float d00 = at(x0, y0), d10 = at(x0 + 1, y0), d01 = at(x0, y0 + 1),
                  d11 = at(x0 + 1, y0 + 1);
      float d = kNaN;
      if (std::isfinite(d00) && std::isfinite(d10) && std::isfinite(d01) && std::isfinite(d11) &&
          std::max({d00, d10, d01, d11}) - std::min({d00, d10, d01, d11}) <= 1.0f) {
        d = (1 - fy) * ((1 - fx) * d00 + fx * d10) + fy * ((1 - fx) * d01 + fx * d11);
      } else {
        d = at(static_cast<int>(std::lround(xr)), static_cast<int>(std::lround(yr)));
      }
      // In front of the rig: d beyond the principal points' offset (d = f·B/Z + offset).
      if (!std::isfinite(d) || !(d > r.disparity_offset_px)) continue;
      const cv::Vec4d h = Q * cv::Vec4d(xr, yr, d, 1.0);
      if (!(h[3] != 0)) continue;
      const cv::Vec3d p_rect(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
      const cv::Vec3d p = R1t * p_rect;
      if (!(p[2] > 0)) continue;
      z_out[x] = static_cast<float>(p[2]);
      if (p_out)
        p_out[x] =
            cv::Vec3f(static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2]));
    }
  }
}

namespace {

bool SameIntrinsics(const CameraIntrinsics& a, const CameraIntrinsics& b) {
  return a.K == b.K && a.distortion.size() == b.distortion.size() && a.distortion == b.distortion;
}

/// capture->color = the left image as BGR; capture->mask = the manual mask when one is given
/// (8-bit, the left image's size; InputError otherwise), else SegmentCloth on `depth_or_disparity`.
void SetColorAndMask(const cv::Mat& left, const cv::Mat& depth_or_disparity,
                     const cv::Mat& manual_mask, const SegmentationOptions& segmentation,
                     Capture* capture) {
  if (left.channels() == 3)
    capture->color = left.clone();
  else
    cv::cvtColor(left, capture->color, cv::COLOR_GRAY2BGR);
  if (!manual_mask.empty()) {
    DRAPELAB_CHECK_INPUT(
        manual_mask.size() == left.size() && manual_mask.type() == CV_8UC1,
        "manual mask must be 8-bit single-channel " << left.cols << "×" << left.rows);
    capture->mask = (manual_mask != 0) / 255;
  } else {
    capture->mask = SegmentCloth(left, depth_or_disparity, segmentation);
  }
}

/// ComputeRectification, cached per thread for the last calibration and alpha seen: a
/// sequence (or repeated captures with one rig) reuses the maps, which cost about as much as
/// a tenth of the matching (the inverse map is an undistortPoints of every pixel).
const Rectification& CachedRectification(const StereoCalibration& c, double alpha) {
  struct Cache {
    bool valid = false;
    StereoCalibration calibration;
    double alpha = 0;
    Rectification rectification;
  };
  thread_local Cache cache;
  const bool same = cache.valid && cache.alpha == alpha &&
                    cache.calibration.image_width == c.image_width &&
                    cache.calibration.image_height == c.image_height &&
                    SameIntrinsics(cache.calibration.left, c.left) &&
                    SameIntrinsics(cache.calibration.right, c.right) &&
                    cache.calibration.R == c.R && cache.calibration.T == c.T;
  if (!same) {
    cache.valid = false;
    cache.rectification = ComputeRectification(c, alpha);
    cache.calibration = c;
    cache.alpha = alpha;
    cache.valid = true;
  }
  return cache.rectification;
}

}  // namespace

Capture ComputeCapture(const cv::Mat& left, const cv::Mat& right,
                       const StereoCalibration& calibration, const StereoMatcherOptions& options,
                       StereoSummary* summary, const cv::Mat& manual_mask) {
  calibration.Validate("calibration");
  DRAPELAB_CHECK_INPUT(
      left.cols == calibration.image_width && left.rows == calibration.image_height,
      "left image is " << left.cols << "×" << left.rows << " but the calibration is for "
                       << calibration.image_width << "×" << calibration.image_height);
  DRAPELAB_CHECK_INPUT(right.size() == left.size(),
                       "right image is " << right.cols << "×" << right.rows << ", left "
                                         << left.cols << "×" << left.rows);
  // The same picture twice matches itself at disparity 0 (29 % "valid" depth, exit 0).
  DRAPELAB_CHECK_INPUT(left.type() != right.type() || cv::norm(left, right, cv::NORM_INF) > 0,
                       "the left and right images are identical (the same file given twice?)");
  const Rectification& rect = CachedRectification(calibration, options.rectify_alpha);
  StereoMatcherOptions o = options;
  if (o.min_depth_m > 0 && o.max_depth_m > 0) {
    const double fb = rect.focal_px * rect.baseline_m;
    const double offset = rect.disparity_offset_px;
    // In doubles first: a calibration with T in millimetres, or a wild distortion, asks for a
    // disparity range no matcher searches (it overflowed int: "min_disparity out of range:
    // -2147483648").
    const double d_lo = fb / o.max_depth_m + offset, d_hi = fb / o.min_depth_m + offset;
    DRAPELAB_CHECK_INPUT(
        std::isfinite(d_lo) && std::isfinite(d_hi) && std::abs(d_lo) <= 8192 &&
            std::abs(d_hi) <= 8192 && d_hi - d_lo <= 1024,
        "calibration: the depth range "
            << o.min_depth_m << "–" << o.max_depth_m << " m needs disparities from " << d_lo
            << " to " << d_hi << " px with this calibration (rectified focal length "
            << rect.focal_px << " px, baseline " << rect.baseline_m
            << " m), more than the matcher's 1024: is T in metres "
               "(|T| = "
            << calibration.T.norm() << "), and are the intrinsics and distortion right?");
    o.min_disparity = static_cast<int>(std::floor(fb / o.max_depth_m + offset));
    o.num_disparities =
        RoundUp16(static_cast<int>(std::ceil(fb / o.min_depth_m + offset)) - o.min_disparity + 1);
  }
  const cv::Mat left_rect = RectifyImage(rect, left, false),
                right_rect = RectifyImage(rect, right, true);
  if (o.check_pair_order) {
    // Checked here, where the pair can also be rectified the other way round (a converging rig),
    // and not again by ComputeDisparityRectified.
    CheckPairOrder(left_rect, right_rect, o.min_disparity, RoundUp16(o.num_disparities), [&] {
      return std::pair{RectifyImage(rect, right, false), RectifyImage(rect, left, true)};
    });
    o.check_pair_order = false;
  }
  StereoSummary local;
  StereoSummary& s = summary ? *summary : local;
  const cv::Mat disparity = ComputeDisparityRectified(left_rect, right_rect, o, &s);
  Capture capture;
  RegisterDisparityToLeft(rect, disparity, &capture.depth, &capture.points);
  s.depth_valid_fraction =
      static_cast<double>(CountFinite(capture.depth)) / (left.rows * left.cols);
  SetColorAndMask(left, capture.depth, manual_mask, o.segmentation, &capture);
  return capture;
}

Capture ComputeCaptureRectified(const cv::Mat& left, const cv::Mat& right,
                                const StereoMatcherOptions& options, StereoSummary* summary,
                                const cv::Mat& manual_mask) {
  Capture capture;
  capture.disparity = ComputeDisparityRectified(left, right, options, summary);
  SetColorAndMask(left, capture.disparity, manual_mask, options.segmentation, &capture);
  return capture;
}

}  // namespace drapelab::capture
