// ChamferDistance3x3 against cv::distanceTransform(DIST_L2, DIST_MASK_3) on random crops.
#include "measure/chamfer.h"

#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

namespace drapelab::measure {
namespace {

TEST(Chamfer, EqualsOpenCvMask3OnRandomCrops) {
  std::mt19937 rng(7);
  ChamferDistance3x3 chamfer;
  double worst = 0;
  int compared = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const int w = 3 + static_cast<int>(rng() % 60), h = 3 + static_cast<int>(rng() % 60);
    // Blobs of source pixels (a square's pixels in a crop), density varying by trial.
    cv::Mat source(h, w, CV_8U, cv::Scalar(0));
    const int blobs = 1 + static_cast<int>(rng() % 4);
    for (int b = 0; b < blobs; ++b) {
      const int x = static_cast<int>(rng() % w), y = static_cast<int>(rng() % h);
      const int r = static_cast<int>(rng() % 12);
      cv::rectangle(source, cv::Rect(x - r, y - r, 2 * r + 1, r + 1), cv::Scalar(1), cv::FILLED);
    }
    if (cv::countNonZero(source) == 0) continue;
    cv::Mat expected;
    cv::distanceTransform(source == 0, expected, cv::DIST_L2, cv::DIST_MASK_3);
    cv::Mat got(h, w, CV_32F);
    chamfer.Compute(source.ptr<uint8_t>(), w, h, got.ptr<float>());
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        worst = std::max(worst, std::abs(double(got.at<float>(y, x)) - expected.at<float>(y, x)));
        ++compared;
      }
  }
  EXPECT_GT(compared, 100000);
  EXPECT_EQ(worst, 0.0) << "largest difference from cv::distanceTransform, px";
}

TEST(Chamfer, NoSourceIsFar) {
  ChamferDistance3x3 chamfer;
  const uint8_t none[12] = {};
  float out[12];
  chamfer.Compute(none, 4, 3, out);
  for (float d : out) EXPECT_GT(d, 3.2e4f);
}

}  // namespace
}  // namespace drapelab::measure
