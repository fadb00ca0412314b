// Converging (toed-in) rigs: the bundled datasets/scenes/rotated.json (cloth turned 35° about the
// vertical, 20 cm baseline, cameras toed in 11.4°) used to lose the left ~35 % of the cloth. Two
// causes, both in capture/stereo.cpp: cv::stereoRectify with CALIB_ZERO_DISPARITY shifted the
// rectified images by the convergence disparity and alpha 0 then zoomed 1.37× into them,
// cropping the original image's top, bottom and right; and OpenCV's SGBM leaves the leftmost
// min_disparity + num_disparities columns of the rectified left image invalid, which with
// disparities of 171..586 px covered the cloth's left part. Targets are the synthetic depth
// budget of docs/capture.md (≥ 95 % of the cloth with depth, median |Δz| ≤ 1.5 mm, mask IoU
// ≥ 0.95 as for the tea towel); before the fix: 57 %, 0.27 mm, IoU 0.54.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "capture/stereo.h"
#include "core/error.h"
#include "datasets/synth.h"
#include "sim/scene.h"
#include "testing/test_utils.h"

namespace drapelab::capture {
namespace {

TEST(ConvergingRig, LargeMinDisparityLeavesNoInvalidBandBesideTheLeftBorder) {
  // A rectified pair with constant disparity 150 px searched over 100..227: OpenCV's SGBM alone
  // matches only columns x ≥ 228 (min + num disparities); every x ≥ 150 has its match in the
  // right image and must get it.
  constexpr int kW = 480, kH = 96, kD = 150;
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> grey(0, 255);
  cv::Mat wide(kH, kW + kD, CV_8U);
  for (int y = 0; y < wide.rows; ++y)
    for (int x = 0; x < wide.cols; ++x) wide.at<uchar>(y, x) = static_cast<uchar>(grey(rng));
  cv::GaussianBlur(wide, wide, cv::Size(3, 3), 0.8);  // texture a few px across
  const cv::Mat left = wide(cv::Rect(0, 0, kW, kH)).clone();
  const cv::Mat right = wide(cv::Rect(kD, 0, kW, kH)).clone();  // right(x − 150) = left(x)
  StereoMatcherOptions o;
  o.min_disparity = 100;
  o.num_disparities = 128;
  StereoSummary summary;
  const cv::Mat d = ComputeDisparityRectified(left, right, o, &summary);
  std::printf("%s\n", summary.BriefReport().c_str());
  int inside = 0, correct = 0, into_border = 0;
  for (int y = 8; y < kH - 8; ++y)
    for (int x = 0; x < kW; ++x) {
      const float v = d.at<float>(y, x);
      // A match left of the right image (its first pixel covers x ≥ −0.5).
      if (std::isfinite(v) && x - v < -0.5f) {
        ++into_border;
        ADD_FAILURE() << "x " << x << " y " << y << " d " << v;
      }
      if (x < kD + 3 || x >= kW - 3) continue;
      ++inside;
      correct += std::isfinite(v) && std::abs(v - kD) <= 0.5f;
    }
  const double share = static_cast<double>(correct) / inside;
  std::printf(
      "columns %d..%d: %.2f%% within 0.5 px of the true disparity; %d matches off the "
      "right image\n",
      kD + 3, kW - 4, 100 * share, into_border);
  EXPECT_GE(share, 0.95);
  EXPECT_EQ(into_border, 0);
}

TEST(ConvergingRig, RotatedSceneHasDepthOnTheWholeCloth) {
  const sim::Scene scene =
      sim::LoadScene((drapelab::testing::SourceDir() / "datasets/scenes/rotated.json").string());
  const datasets::SynthResult synth = datasets::SynthesizeDrape(scene);
  const datasets::StereoRender& r = synth.render;
  StereoMatcherOptions o;  // the capture command's defaults: sgbm, --depth-range 0.6,2.0
  o.min_depth_m = 0.6;
  o.max_depth_m = 2.0;
  StereoSummary summary;
  const Capture cap = ComputeCapture(r.left, r.right, r.calibration, o, &summary);
  std::printf("%s\n", summary.BriefReport().c_str());

  // Cloth pixels: the truth mask 3 px inside the outline (as in synthetic_accuracy_test).
  cv::Mat cloth;
  cv::erode(r.mask_left, cloth, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(7, 7)));
  int x_min = cloth.cols, x_max = -1;
  for (int y = 0; y < cloth.rows; ++y)
    for (int x = 0; x < cloth.cols; ++x)
      if (cloth.at<uchar>(y, x)) {
        x_min = std::min(x_min, x);
        x_max = std::max(x_max, x);
      }
  ASSERT_GT(x_max, x_min);
  // Coverage per third of the cloth's column span (the left third was the one lost).
  std::vector<double> errors;
  int num_cloth = 0, third_cloth[3] = {}, third_valid[3] = {};
  for (int y = 0; y < cloth.rows; ++y)
    for (int x = 0; x < cloth.cols; ++x) {
      if (!cloth.at<uchar>(y, x)) continue;
      const int third = std::min(2, 3 * (x - x_min) / (x_max - x_min + 1));
      ++num_cloth;
      ++third_cloth[third];
      const float z = cap.depth.at<float>(y, x), zt = r.depth_left.at<float>(y, x);
      if (!std::isfinite(z) || !std::isfinite(zt)) continue;
      ++third_valid[third];
      errors.push_back(std::abs(z - zt) * 1e3);
    }
  const double valid = static_cast<double>(errors.size()) / num_cloth;
  ASSERT_FALSE(errors.empty());
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
  const double median_mm = errors[errors.size() / 2];
  long both = 0, either = 0;
  for (int y = 0; y < cap.mask.rows; ++y)
    for (int x = 0; x < cap.mask.cols; ++x) {
      const bool a = cap.mask.at<uchar>(y, x), b = r.mask_left.at<uchar>(y, x);
      both += a && b;
      either += a || b;
    }
  const double iou = static_cast<double>(both) / std::max(1L, either);
  std::printf(
      "rotated: %.2f%% of %d cloth pixels with depth (thirds left to right %.2f / %.2f / "
      "%.2f %%), median |dz| %.3f mm, mask IoU %.4f\n",
      100 * valid, num_cloth, 100.0 * third_valid[0] / third_cloth[0],
      100.0 * third_valid[1] / third_cloth[1], 100.0 * third_valid[2] / third_cloth[2], median_mm,
      iou);
  EXPECT_GE(valid, 0.95);
  for (int t = 0; t < 3; ++t)
    EXPECT_GE(static_cast<double>(third_valid[t]) / third_cloth[t], 0.95) << "third " << t;
  EXPECT_LE(median_mm, 1.5);
  EXPECT_GE(iou, 0.95);
  // The mask's hysteresis takes the fold in its own shade (SegmentationOptions::hysteresis_ratio):
  // measured 0.9969, and 0.9686 without it (a 16 px strip along the fold seen edge-on).
  auto iou_of = [&](const cv::Mat& mask) {
    long b = 0, e = 0;
    for (int y = 0; y < mask.rows; ++y)
      for (int x = 0; x < mask.cols; ++x) {
        const bool m = mask.at<uchar>(y, x), t = r.mask_left.at<uchar>(y, x);
        b += m && t;
        e += m || t;
      }
    return static_cast<double>(b) / std::max(1L, e);
  };
  EXPECT_GE(iou, 0.99);
  StereoMatcherOptions no_hysteresis = o;
  no_hysteresis.segmentation.hysteresis_ratio = 0;
  const double iou_without =
      iou_of(ComputeCapture(r.left, r.right, r.calibration, no_hysteresis).mask);
  std::printf("mask IoU without the hysteresis: %.4f\n", iou_without);
  EXPECT_LT(iou_without, iou - 0.01);
  // Given the wrong way round it is refused. The search range spans zero here, so the sign of the
  // dominant disparity cannot tell (−27 px in order, −44 px swapped); rectified the other way
  // round the pair lines up (correlation peak 0.24 against 0.12). It used to be matched, with a
  // cloth mask of 17.6 % of the image instead of 28 %.
  EXPECT_THAT(
      testing::InputErrorMessage([&] { ComputeCapture(r.right, r.left, r.calibration, o); }),
      ::testing::HasSubstr("look swapped"));
}

}  // namespace
}  // namespace drapelab::capture
