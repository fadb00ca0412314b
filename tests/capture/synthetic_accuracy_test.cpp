// Depth accuracy on synthetic renders with exact truth (datasets::MakeTestStereoScene):
// the tea towel at ~1 m (f = 1250 px, 12 cm baseline, 1024×768), and the seed report's open
// problem — ridges in subpixel depth along high-contrast stripes — measured on a striped
// cloth and suppressed by the Gauss–Newton subpixel refinement.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/stereo.h"
#include "datasets/test_scene.h"

namespace drapelab::capture {
namespace {

constexpr double kOutlierMm = 10.0;

struct DepthStats {
  double median_abs_error_mm = 0;
  double valid_fraction = 0;  ///< of the truth cloth pixels
  /// Ridge amplitude: RMS depth error within the stripe-edge band, gross outliers
  /// (|error| > kOutlierMm, counted in outliers_edge) excluded.
  double rms_edge_mm = 0;
  double rms_flat_mm = 0;    ///< the same away from strong edges
  double outliers_edge = 0;  ///< share of the edge band with |error| > kOutlierMm
  double outliers_flat = 0;
  int num_cloth = 0;
};

/// `edge_band`: CV_8U, nonzero = near a high-contrast edge (may be empty).
DepthStats Compare(const cv::Mat& depth, const datasets::StereoRender& truth,
                   const cv::Mat& edge_band) {
  std::vector<double> errors;
  double se_edge = 0, se_flat = 0;
  long n_edge = 0, n_flat = 0;
  double o_edge = 0, o_flat = 0;
  DepthStats s;
  // Cloth pixels: the truth mask, 3 px away from the cloth outline (the outline's mixed
  // pixels have no single true depth).
  cv::Mat cloth;
  cv::erode(truth.mask_left, cloth, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(7, 7)));
  for (int y = 0; y < depth.rows; ++y) {
    for (int x = 0; x < depth.cols; ++x) {
      if (!cloth.at<uchar>(y, x)) continue;
      ++s.num_cloth;
      const float z = depth.at<float>(y, x), zt = truth.depth_left.at<float>(y, x);
      if (!std::isfinite(z) || !std::isfinite(zt)) continue;
      const double e = (z - zt) * 1e3;
      errors.push_back(std::abs(e));
      const bool edge = !edge_band.empty() && edge_band.at<uchar>(y, x);
      if (std::abs(e) > kOutlierMm) {
        (edge ? o_edge : o_flat) += 1;
      } else if (edge) {
        se_edge += e * e;
        ++n_edge;
      } else {
        se_flat += e * e;
        ++n_flat;
      }
    }
  }
  s.valid_fraction = static_cast<double>(errors.size()) / std::max(1, s.num_cloth);
  if (!errors.empty()) {
    std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
    s.median_abs_error_mm = errors[errors.size() / 2];
  }
  s.rms_edge_mm = n_edge ? std::sqrt(se_edge / n_edge) : 0;
  s.rms_flat_mm = n_flat ? std::sqrt(se_flat / n_flat) : 0;
  s.outliers_edge = o_edge / std::max(1.0, n_edge + o_edge);
  s.outliers_flat = o_flat / std::max(1.0, n_flat + o_flat);
  return s;
}

/// Ridge amplitude for image-vertical stripes: the depth residual averaged along each image
/// column over the cloth (which keeps the stripe-locked, systematic part and averages the
/// random part away), then the RMS of that profile over the columns, mm. Columns with fewer
/// than 50 valid cloth pixels are skipped; |residual| > kOutlierMm is excluded.
double StripeRidgeAmplitudeMm(const cv::Mat& depth, const datasets::StereoRender& truth) {
  cv::Mat cloth;
  cv::erode(truth.mask_left, cloth, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(7, 7)));
  double sum_sq = 0;
  int columns = 0;
  for (int x = 0; x < depth.cols; ++x) {
    double sum = 0;
    int n = 0;
    for (int y = 0; y < depth.rows; ++y) {
      if (!cloth.at<uchar>(y, x)) continue;
      const double e = (depth.at<float>(y, x) - truth.depth_left.at<float>(y, x)) * 1e3;
      if (std::isfinite(e) && std::abs(e) <= kOutlierMm) {
        sum += e;
        ++n;
      }
    }
    if (n < 50) continue;
    sum_sq += (sum / n) * (sum / n);
    ++columns;
  }
  return columns ? std::sqrt(sum_sq / columns) : 0;
}

StereoMatcherOptions Options(MatcherPreset preset) {
  StereoMatcherOptions o = StereoMatcherOptions::FromPreset(preset);
  o.min_depth_m = 0.75;  // the sheet spans ≈ 0.9–1.1 m
  o.max_depth_m = 1.4;
  return o;
}

TEST(SyntheticAccuracy, TeaTowelAtOneMetreMeetsDepthBudget) {
  datasets::TestSceneOptions scene_options;
  scene_options.render.seed = 11;
  scene_options.yaw_deg = 12.0;
  scene_options.fold_angle_deg = 8.0;
  const datasets::TestStereoScene scene = datasets::MakeTestStereoScene(scene_options);
  StereoSummary summary;
  const Capture cap =
      ComputeCapture(scene.render.left, scene.render.right, scene.render.calibration,
                     Options(MatcherPreset::kSgbm), &summary);
  const DepthStats s = Compare(cap.depth, scene.render, cv::Mat());
  std::printf("%s\n", summary.BriefReport().c_str());
  std::printf("tea towel: median |dz| = %.3f mm, %.2f%% of %d cloth pixels valid\n",
              s.median_abs_error_mm, 100 * s.valid_fraction, s.num_cloth);
  EXPECT_LE(s.median_abs_error_mm, 1.5);
  EXPECT_GE(s.valid_fraction, 0.95);
  // The mask: segmentation ∧ valid depth agrees with the truth mask.
  long both = 0, either = 0;
  for (int y = 0; y < cap.mask.rows; ++y)
    for (int x = 0; x < cap.mask.cols; ++x) {
      const bool a = cap.mask.at<uchar>(y, x), b = scene.render.mask_left.at<uchar>(y, x);
      both += a && b;
      either += a || b;
    }
  const double iou = static_cast<double>(both) / std::max(1L, either);
  std::printf("mask IoU vs truth: %.4f\n", iou);
  EXPECT_GE(iou, 0.95);
}

TEST(SyntheticAccuracy, DistortedConvergingRigIsRegisteredToTheOriginalLeftImage) {
  // Lens distortion and toe-in: rectification rotates and undistorts, so depth must be mapped
  // back through R1ᵀ and the distortion model to land on the right original pixels.
  datasets::TestSceneOptions scene_options;
  scene_options.render.seed = 21;
  scene_options.rig.converge = true;
  scene_options.rig.distortion = Eigen::VectorXd::Zero(5);
  scene_options.rig.distortion << -0.12, 0.03, 0.0, 0.0, 0.0;
  scene_options.yaw_deg = -15.0;
  const datasets::TestStereoScene scene = datasets::MakeTestStereoScene(scene_options);
  StereoSummary summary;
  const Capture cap =
      ComputeCapture(scene.render.left, scene.render.right, scene.render.calibration,
                     Options(MatcherPreset::kSgbm), &summary);
  const DepthStats s = Compare(cap.depth, scene.render, cv::Mat());
  std::printf("distorted converging rig: median |dz| = %.3f mm, %.2f%% valid\n",
              s.median_abs_error_mm, 100 * s.valid_fraction);
  EXPECT_LE(s.median_abs_error_mm, 1.5);
  EXPECT_GE(s.valid_fraction, 0.95);
  // Points are the depth back-projected through the left camera: x/z, y/z are the
  // undistorted normalised coordinates of each pixel.
  const Matrix3d& K = scene.render.calibration.left.K;
  int checked = 0;
  for (int y = 100; y < cap.points.rows; y += 97)
    for (int x = 100; x < cap.points.cols; x += 89) {
      const cv::Vec3f p = cap.points.at<cv::Vec3f>(y, x);
      if (!std::isfinite(p[2])) continue;
      EXPECT_FLOAT_EQ(p[2], cap.depth.at<float>(y, x));
      Vector2d px;
      ASSERT_TRUE(ProjectPoint(scene.render.calibration.left, Vector3d(p[0], p[1], p[2]), &px));
      EXPECT_NEAR(px.x(), x, 0.05) << K;
      EXPECT_NEAR(px.y(), y, 0.05);
      ++checked;
    }
  EXPECT_GT(checked, 10);
}

TEST(SyntheticAccuracy, StripeRidgesAreMeasuredAndSuppressed) {
  datasets::TestSceneOptions scene_options;
  scene_options.render.seed = 5;
  scene_options.bend_radius_m = 0.6;
  scene_options.yaw_deg = 20.0;  // slanted: disparity varies continuously (no pixel-locking luck)
  // High-contrast vertical stripes (bands of constant u), 10 mm wide every 30 mm, dark blue
  // on white: the seed report's striped cloth.
  datasets::Pattern& p = scene_options.pattern;
  p.stripe_direction = 'v';
  p.stripes.clear();
  for (double u = 0.015; u < scene_options.cloth_width_m; u += 0.030)
    p.stripes.push_back({u, 0.010});
  p.line_bgr = Vector3d(0.25, 0.06, 0.02);
  const datasets::TestStereoScene scene = datasets::MakeTestStereoScene(scene_options);

  // Edge band: within 3 px of a strong horizontal intensity step on the cloth.
  cv::Mat gray, gx, band;
  cv::cvtColor(scene.render.left, gray, cv::COLOR_BGR2GRAY);
  cv::Sobel(gray, gx, CV_32F, 1, 0, 3, 1.0 / 8.0);
  band = cv::abs(gx) > 20.0f;  // grey levels per pixel
  cv::dilate(band, band, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(7, 1)));

  StereoMatcherOptions before = Options(MatcherPreset::kSgbm);
  before.refine_subpixel = false;
  before.plane_fit_window_px = 0;
  StereoMatcherOptions after = Options(MatcherPreset::kSgbm);
  const auto& r = scene.render;
  const cv::Mat z_tri =
      ComputeCapture(r.left, r.right, r.calibration, Options(MatcherPreset::kTriclops)).depth;
  const cv::Mat z_before = ComputeCapture(r.left, r.right, r.calibration, before).depth;
  const cv::Mat z_after = ComputeCapture(r.left, r.right, r.calibration, after).depth;
  const double ridge_tri = StripeRidgeAmplitudeMm(z_tri, r);
  const double ridge_before = StripeRidgeAmplitudeMm(z_before, r);
  const double ridge_after = StripeRidgeAmplitudeMm(z_after, r);
  const DepthStats s_tri = Compare(z_tri, r, band), s_before = Compare(z_before, r, band),
                   s_after = Compare(z_after, r, band);
  std::printf(
      "stripe ridges: ridge amplitude (RMS of the column-mean depth residual), mm;\n"
      "  per-pixel RMS at edges / elsewhere, median |dz|, valid, outliers edge / elsewhere\n");
  auto print = [](const char* name, double ridge, const DepthStats& s) {
    std::printf(
        "  %-18s ridge %.3f mm | %.3f / %.3f mm | median %.3f mm | valid %.1f%% | %.2f%% / "
        "%.2f%%\n",
        name, ridge, s.rms_edge_mm, s.rms_flat_mm, s.median_abs_error_mm, 100 * s.valid_fraction,
        100 * s.outliers_edge, 100 * s.outliers_flat);
  };
  print("triclops", ridge_tri, s_tri);
  print("sgbm, no refine", ridge_before, s_before);
  print("sgbm + refinement", ridge_after, s_after);
  // The refinement must remove most of the stripe-locked error and not cost accuracy.
  EXPECT_LT(ridge_after, 0.5 * ridge_before);
  EXPECT_LT(ridge_after, 0.5 * ridge_tri);
  EXPECT_LE(s_after.median_abs_error_mm, s_before.median_abs_error_mm);
  EXPECT_GE(s_after.valid_fraction, 0.95);
}

}  // namespace
}  // namespace drapelab::capture
