// Accuracy on the real Middlebury pairs in datasets/real/ (Scharstein & Szeliski IJCV 2002,
// CVPR 2003): share of non-occluded pixels with |disparity error| > 2 px ("bad 2.0"), an
// invalid (NaN) pixel counted as bad, compared with plain OpenCV SGBM run in the same test.
#include <cmath>
#include <cstdio>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/stereo.h"
#include "core/error.h"
#include "testing/test_utils.h"

namespace drapelab::capture {
namespace {

struct Pair {
  std::string name;
  cv::Mat left, right;
  cv::Mat truth;   ///< CV_32F px, NaN unknown
  cv::Mat nonocc;  ///< CV_8U, nonzero = evaluate
  int num_disparities = 64;
};

cv::Mat ReadImage(const std::filesystem::path& p, int flags) {
  cv::Mat m = cv::imread(p.string(), flags);
  EXPECT_FALSE(m.empty()) << p;
  return m;
}

cv::Mat TruthFrom(const cv::Mat& raw, double scale) {
  cv::Mat gt;
  cv::Mat c0 = raw.channels() == 1 ? raw : cv::Mat();
  if (c0.empty()) cv::extractChannel(raw, c0, 0);
  c0.convertTo(gt, CV_32F, 1.0 / scale);
  gt.setTo(std::numeric_limits<float>::quiet_NaN(), c0 == 0);
  return gt;
}

/// Non-occluded pixels from the left ground truth alone: a left pixel is occluded in the
/// right view when another left pixel with a larger disparity lands on the same right pixel.
cv::Mat NonOccludedFromTruth(const cv::Mat& gt) {
  cv::Mat keep(gt.size(), CV_8U, cv::Scalar(0));
  for (int y = 0; y < gt.rows; ++y) {
    std::vector<float> zbuf(gt.cols, -1.0f);
    for (int x = 0; x < gt.cols; ++x) {
      const float d = gt.at<float>(y, x);
      if (!std::isfinite(d)) continue;
      const int xr = static_cast<int>(std::lround(x - d));
      if (xr >= 0 && xr < gt.cols) zbuf[xr] = std::max(zbuf[xr], d);
    }
    for (int x = 0; x < gt.cols; ++x) {
      const float d = gt.at<float>(y, x);
      if (!std::isfinite(d)) continue;
      const int xr = static_cast<int>(std::lround(x - d));
      keep.at<uchar>(y, x) = xr >= 0 && xr < gt.cols && d >= zbuf[xr] - 1.0f;
    }
  }
  return keep;
}

Pair Load(const std::string& name) {
  const auto dir = testing::SourceDir() / "datasets/real";
  Pair p;
  p.name = name;
  if (name == "tsukuba") {
    p.left = ReadImage(dir / "middlebury2001_tsukuba/left.png", cv::IMREAD_COLOR);
    p.right = ReadImage(dir / "middlebury2001_tsukuba/right.png", cv::IMREAD_COLOR);
    p.truth = TruthFrom(
        ReadImage(dir / "middlebury2001_tsukuba/groundtruth.png", cv::IMREAD_UNCHANGED), 16.0);
    p.nonocc = NonOccludedFromTruth(p.truth);
    p.num_disparities = 32;
  } else if (name == "teddy") {
    p.left = ReadImage(dir / "middlebury2003_teddy/im2.ppm", cv::IMREAD_COLOR);
    p.right = ReadImage(dir / "middlebury2003_teddy/im6.ppm", cv::IMREAD_COLOR);
    p.truth =
        TruthFrom(ReadImage(dir / "middlebury2003_teddy/disp2.pgm", cv::IMREAD_UNCHANGED), 4.0);
    p.nonocc = NonOccludedFromTruth(p.truth);
  } else if (name == "cones") {
    p.left = ReadImage(dir / "middlebury2003_cones/im2.png", cv::IMREAD_COLOR);
    p.right = ReadImage(dir / "middlebury2003_cones/im6.png", cv::IMREAD_COLOR);
    p.truth =
        TruthFrom(ReadImage(dir / "middlebury2003_cones/disp2.png", cv::IMREAD_UNCHANGED), 4.0);
    cv::Mat mask =
        ReadImage(dir / "middlebury2003_cones/nonocc_mask_2b-t.png", cv::IMREAD_GRAYSCALE);
    p.nonocc = mask > 127;
  }
  return p;
}

struct Score {
  double bad2_all = 0;    ///< invalid counted as bad
  double bad2_valid = 0;  ///< among valid estimates only
  double density = 0;
};

Score Evaluate(const cv::Mat& disp, const Pair& p) {
  long n = 0, bad = 0, valid = 0, bad_valid = 0;
  for (int y = 0; y < disp.rows; ++y) {
    for (int x = 0; x < disp.cols; ++x) {
      const float gt = p.truth.at<float>(y, x);
      if (!std::isfinite(gt) || !p.nonocc.at<uchar>(y, x)) continue;
      ++n;
      const float d = disp.at<float>(y, x);
      if (!std::isfinite(d)) {
        ++bad;
        continue;
      }
      ++valid;
      if (std::abs(d - gt) > 2.0f) {
        ++bad;
        ++bad_valid;
      }
    }
  }
  Score s;
  s.bad2_all = static_cast<double>(bad) / n;
  s.bad2_valid = valid ? static_cast<double>(bad_valid) / valid : 1.0;
  s.density = static_cast<double>(valid) / n;
  return s;
}

class MiddleburyTest : public ::testing::TestWithParam<std::string> {};

TEST_P(MiddleburyTest, DefaultMatcherIsNoWorseThanPlainOpenCvSgbm) {
  const Pair p = Load(GetParam());
  ASSERT_FALSE(p.left.empty());
  StereoMatcherOptions plain = StereoMatcherOptions::FromPreset(MatcherPreset::kOpenCvSgbm);
  plain.num_disparities = p.num_disparities;
  StereoMatcherOptions ours = StereoMatcherOptions::FromPreset(MatcherPreset::kSgbm);
  ours.num_disparities = p.num_disparities;
  StereoMatcherOptions triclops = StereoMatcherOptions::FromPreset(MatcherPreset::kTriclops);
  triclops.num_disparities = p.num_disparities;
  const Score s_plain = Evaluate(ComputeDisparityRectified(p.left, p.right, plain), p);
  const Score s_ours = Evaluate(ComputeDisparityRectified(p.left, p.right, ours), p);
  const Score s_tri = Evaluate(ComputeDisparityRectified(p.left, p.right, triclops), p);
  std::printf("%-8s bad2 (invalid=bad) / bad2 valid-only / density:\n", p.name.c_str());
  std::printf("  opencv-sgbm %6.2f%% %6.2f%% %6.2f%%\n", 100 * s_plain.bad2_all,
              100 * s_plain.bad2_valid, 100 * s_plain.density);
  std::printf("  sgbm        %6.2f%% %6.2f%% %6.2f%%\n", 100 * s_ours.bad2_all,
              100 * s_ours.bad2_valid, 100 * s_ours.density);
  std::printf("  triclops    %6.2f%% %6.2f%% %6.2f%%\n", 100 * s_tri.bad2_all,
              100 * s_tri.bad2_valid, 100 * s_tri.density);
  EXPECT_LE(s_ours.bad2_all, s_plain.bad2_all);
  EXPECT_LE(s_ours.bad2_valid, s_plain.bad2_valid);
}

// The pair given the wrong way round is refused (StereoMatcherOptions::check_pair_order) by
// drapelab's presets; the right way round it is matched (above). The plain OpenCV reference
// matches whatever it is given.
TEST_P(MiddleburyTest, SwappedPairIsRefused) {
  const Pair p = Load(GetParam());
  ASSERT_FALSE(p.left.empty());
  EXPECT_FALSE(StereoMatcherOptions::FromPreset(MatcherPreset::kOpenCvSgbm).check_pair_order);
  for (MatcherPreset preset : {MatcherPreset::kSgbm, MatcherPreset::kTriclops}) {
    StereoMatcherOptions o = StereoMatcherOptions::FromPreset(preset);
    o.num_disparities = p.num_disparities;
    EXPECT_THAT(testing::InputErrorMessage([&] { ComputeDisparityRectified(p.right, p.left, o); }),
                ::testing::HasSubstr("look swapped"))
        << ToString(preset);
    o.check_pair_order = false;
    EXPECT_NO_THROW(ComputeDisparityRectified(p.right, p.left, o));
  }
}

INSTANTIATE_TEST_SUITE_P(Pairs, MiddleburyTest, ::testing::Values("tsukuba", "teddy", "cones"));

}  // namespace
}  // namespace drapelab::capture
