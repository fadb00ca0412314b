// Ground truth of the stereo renderer, checked against independent references: OpenCV's
// projectPoints for the corner pixels, the rendered depth, corner localisation in the image by
// cv::cornerSubPix, and OpenCV's StereoSGBM on the rectified pair.
#include <algorithm>
#include <cmath>
#include <iostream>
#include <vector>

#include <Eigen/Core>
#include <Eigen/LU>
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "datasets/render.h"
#include "datasets/test_scene.h"

namespace drapelab::datasets {
namespace {

/// The shared scene of most tests: gentle bend plus soft folds, yawed, with lens distortion.
const TestStereoScene& DistortedScene() {
  static const TestStereoScene scene = [] {
    TestSceneOptions o;
    o.fold_angle_deg = 12.0;
    o.yaw_deg = 12.0;
    o.rig.distortion << -0.12, 0.05, 0.0005, -0.0004, 0.0;
    o.render.seed = 3;
    return MakeTestStereoScene(o);
  }();
  return scene;
}

/// Max |stored − cv::projectPoints| over the visible corners of one view.
double MaxProjectionError(const CornerTruth& c, const CameraIntrinsics& intr, const Matrix3d& R,
                          const Vector3d& T, const MatrixX2d& px, const VectorXu8& visible,
                          int* num_visible) {
  cv::Mat K, D, Rm, rvec, tvec;
  cv::eigen2cv(intr.K, K);
  Eigen::MatrixXd d = intr.distortion.transpose();
  cv::eigen2cv(d, D);
  cv::eigen2cv(R, Rm);
  cv::Rodrigues(Rm, rvec);
  cv::eigen2cv(T, tvec);
  std::vector<cv::Point3d> points;
  std::vector<int> index;
  for (int k = 0; k < c.size(); ++k) {
    if (!visible[k]) continue;
    points.emplace_back(c.xyz(k, 0), c.xyz(k, 1), c.xyz(k, 2));
    index.push_back(k);
  }
  *num_visible = static_cast<int>(points.size());
  if (points.empty()) return 0.0;
  std::vector<cv::Point2d> projected;
  cv::projectPoints(points, rvec, tvec, K, D, projected);
  double worst = 0.0;
  for (size_t n = 0; n < points.size(); ++n) {
    worst = std::max(
        worst, std::hypot(projected[n].x - px(index[n], 0), projected[n].y - px(index[n], 1)));
  }
  return worst;
}

/// Bilinear interpolation of a CV_32F image; NaN when any neighbour is NaN or outside.
double Bilinear(const cv::Mat& image, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= image.cols || y0 + 1 >= image.rows) return NAN;
  const double tx = x - x0, ty = y - y0;
  const double a = image.at<float>(y0, x0), b = image.at<float>(y0, x0 + 1);
  const double c = image.at<float>(y0 + 1, x0), d = image.at<float>(y0 + 1, x0 + 1);
  return (1 - ty) * ((1 - tx) * a + tx * b) + ty * ((1 - tx) * c + tx * d);
}

TEST(RenderTruth, VisibleCornersProjectToTheirStoredPixelsInBothViews) {
  const TestStereoScene& scene = DistortedScene();
  const CornerTruth& c = scene.render.corners;
  const StereoCalibration& calib = scene.render.calibration;
  ASSERT_EQ(c.size(), 21 * 25);
  int n_left = 0, n_right = 0;
  const double err_left = MaxProjectionError(c, calib.left, Matrix3d::Identity(), Vector3d::Zero(),
                                             c.px_left, c.visible_left, &n_left);
  const double err_right =
      MaxProjectionError(c, calib.right, calib.R, calib.T, c.px_right, c.visible_right, &n_right);
  std::cout << "projection error vs cv::projectPoints: left " << err_left << " px (" << n_left
            << " visible), right " << err_right << " px (" << n_right << " visible)\n";
  EXPECT_GT(n_left, 500);
  EXPECT_GT(n_right, 500);
  EXPECT_LE(err_left, 0.01);
  EXPECT_LE(err_right, 0.01);
}

TEST(RenderTruth, CornerPositionsLieOnTheMeshAtTheirRestUv) {
  const TestStereoScene& scene = DistortedScene();
  const CornerTruth& c = scene.render.corners;
  // The test sheet is a generalised cylinder in arc length: the (u, v) → 3D map is known, and
  // neighbouring intersections along v are exactly one pitch apart in 3D.
  double worst = 0.0;
  for (int k = 0; k < c.size(); ++k) {
    if (c.ij(k, 1) + 1 >= 25) continue;
    const int up = k + 21;
    worst = std::max(worst, std::abs((c.xyz.row(up) - c.xyz.row(k)).norm() - 0.02));
    EXPECT_EQ(c.ij(up, 0), c.ij(k, 0));
  }
  EXPECT_LT(worst, 1e-9);
}

TEST(RenderTruth, ForeshorteningMatchesTheSpacingOfNeighbouringCornerPixels) {
  // Independent reference: the uv → pixel Jacobian by central differences of the stored pixels of
  // the four neighbouring intersections (one pitch, 0.02 m, away), J = [∂px/∂u ∂px/∂v]; the image
  // width across the line of constant u is |det J| / |∂px/∂v| per metre (constant v: / |∂px/∂u|).
  const TestStereoScene& scene = DistortedScene();
  const CornerTruth& c = scene.render.corners;
  const int nu = 21, nv = 25;
  ASSERT_EQ(c.across_px_per_m_left.rows(), c.size());
  ASSERT_EQ(c.across_px_per_m_right.rows(), c.size());
  std::vector<double> rel;
  for (const auto* side : {&c.px_left, &c.px_right}) {
    const MatrixX2d& px = *side;
    const MatrixX2d& across = side == &c.px_left ? c.across_px_per_m_left : c.across_px_per_m_right;
    for (int j = 1; j + 1 < nv; ++j)
      for (int i = 1; i + 1 < nu; ++i) {
        const int k = i + nu * j;
        Matrix2d J;
        J.col(0) = (px.row(k + 1) - px.row(k - 1)).transpose() / (2 * 0.02);
        J.col(1) = (px.row(k + nu) - px.row(k - nu)).transpose() / (2 * 0.02);
        if (!J.allFinite()) continue;
        const double det = std::abs(J.determinant());
        rel.push_back(std::abs(across(k, 0) - det / J.col(1).norm()) / (det / J.col(1).norm()));
        rel.push_back(std::abs(across(k, 1) - det / J.col(0).norm()) / (det / J.col(0).norm()));
      }
  }
  ASSERT_GT(rel.size(), 1500u);
  std::sort(rel.begin(), rel.end());
  const double median = rel[rel.size() / 2], worst = rel.back();
  std::cout << "foreshortening vs central differences of the corner pixels: median relative "
               "difference "
            << median << ", max " << worst << " over " << rel.size() << "\n";
  // The central difference over ±1 pitch carries the surface's curvature (second order in the
  // pitch): small, not zero, on this gently bent sheet.
  EXPECT_LT(median, 0.01);
  EXPECT_LT(worst, 0.05);
}

TEST(RenderTruth, DepthAtCornerPixelsMatchesTheCornerDepth) {
  const TestStereoScene& scene = DistortedScene();
  const CornerTruth& c = scene.render.corners;
  double worst = 0.0;
  int checked = 0;
  for (int k = 0; k < c.size(); ++k) {
    if (!c.visible_left[k]) continue;
    const double z = Bilinear(scene.render.depth_left, c.px_left(k, 0), c.px_left(k, 1));
    ASSERT_TRUE(std::isfinite(z)) << "corner " << k << " has no depth around its pixel";
    worst = std::max(worst, std::abs(z - c.xyz(k, 2)));
    ++checked;
  }
  std::cout << "depth at corner pixels: max |dZ| " << worst * 1e3 << " mm over " << checked << "\n";
  EXPECT_GT(checked, 500);
  EXPECT_LE(worst, 0.5e-3);
}

TEST(RenderTruth, MaskAndDepthAgreeAndTheBackgroundIsDark) {
  const StereoRender& r = DistortedScene().render;
  int cloth = 0, disagree = 0;
  double background_sum = 0.0;
  int background_count = 0;
  for (int y = 0; y < r.mask_left.rows; ++y) {
    for (int x = 0; x < r.mask_left.cols; ++x) {
      const bool m = r.mask_left.at<uint8_t>(y, x) != 0;
      const bool d = std::isfinite(r.depth_left.at<float>(y, x));
      cloth += m;
      disagree += (m != d);
      if (!m && x < 150) {
        const cv::Vec3b p = r.left.at<cv::Vec3b>(y, x);
        background_sum += (p[0] + p[1] + p[2]) / 3.0;
        ++background_count;
      }
    }
  }
  EXPECT_EQ(disagree, 0);
  EXPECT_GT(cloth, 150000);  // the 0.42 × 0.50 m cloth at 1 m covers ~ 330k px²
  ASSERT_GT(background_count, 0);
  EXPECT_LT(background_sum / background_count, 25.0);
}

TEST(RenderTruth, CheckerboardCornersFoundByCornerSubPixAtTheTruePixels) {
  // Independent check of projection + perspective-correct texture mapping: OpenCV's saddle-point
  // refinement, started 1.5 px away, must land on the stored pixel. cornerSubPix itself is not
  // exact: on a perfectly anti-aliased frontal checkerboard (where the render is trivially
  // right) it pulls corners towards pixel centres by up to 0.05 px at 1 px blur (measured), so
  // the bounds are twice that; a texture-mapping or pixel-convention error shows up as ≥ 0.3 px.
  TestSceneOptions o;
  o.pattern = MakeCheckerboard(0.42, 0.50, 17, 21, 0.02);
  o.fold_angle_deg = 8.0;
  o.yaw_deg = -15.0;
  o.rig.distortion << -0.1, 0.02, 0.0, 0.0, 0.0;
  o.pattern.fluff.amplitude = 0.0;
  o.render.noise_sigma_dn = 0.0;
  o.render.blur_sigma_px = 1.0;
  const TestStereoScene scene = MakeTestStereoScene(o);
  for (int view = 0; view < 2; ++view) {
    const cv::Mat& image = view == 0 ? scene.render.left : scene.render.right;
    const MatrixX2d& px = view == 0 ? scene.render.corners.px_left : scene.render.corners.px_right;
    const VectorXu8& vis =
        view == 0 ? scene.render.corners.visible_left : scene.render.corners.visible_right;
    cv::Mat gray;
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
    std::vector<cv::Point2f> start, truth;
    for (int k = 0; k < px.rows(); ++k) {
      if (!vis[k]) continue;
      truth.emplace_back(px(k, 0), px(k, 1));
      start.emplace_back(px(k, 0) + 1.5, px(k, 1) - 1.0);
    }
    ASSERT_GT(truth.size(), 300u);
    cv::cornerSubPix(gray, start, cv::Size(5, 5), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 100, 1e-4));
    std::vector<double> err;
    cv::Point2d mean(0, 0);
    for (size_t n = 0; n < truth.size(); ++n) {
      err.push_back(cv::norm(start[n] - truth[n]));
      mean += cv::Point2d(start[n] - truth[n]) / static_cast<double>(truth.size());
    }
    std::sort(err.begin(), err.end());
    std::cout << "view " << view << ": cornerSubPix vs truth median " << err[err.size() / 2]
              << " px, max " << err.back() << " px, mean offset (" << mean.x << ", " << mean.y
              << ")\n";
    EXPECT_LT(err[err.size() / 2], 0.1) << "view " << view;
    EXPECT_LT(err.back(), 0.2) << "view " << view;
    EXPECT_LT(std::abs(mean.x), 0.02) << "view " << view;
    EXPECT_LT(std::abs(mean.y), 0.02) << "view " << view;
  }
}

TEST(RenderTruth, SgbmOnTheRectifiedPairRecoversTheTrueDepth) {
  const TestStereoScene& scene = DistortedScene();
  const StereoRender& r = scene.render;
  const StereoCalibration& c = r.calibration;
  cv::Mat K1, D1, K2, D2, R, T;
  cv::eigen2cv(c.left.K, K1);
  cv::eigen2cv(c.right.K, K2);
  Eigen::MatrixXd d1 = c.left.distortion.transpose(), d2 = c.right.distortion.transpose();
  cv::eigen2cv(d1, D1);
  cv::eigen2cv(d2, D2);
  cv::eigen2cv(c.R, R);
  cv::eigen2cv(c.T, T);
  const cv::Size size(c.image_width, c.image_height);
  cv::Mat R1, R2, P1, P2, Q;
  cv::stereoRectify(K1, D1, K2, D2, size, R, T, R1, R2, P1, P2, Q, cv::CALIB_ZERO_DISPARITY, 0);
  cv::Mat m1x, m1y, m2x, m2y, left_rect, right_rect;
  cv::initUndistortRectifyMap(K1, D1, R1, P1, size, CV_32FC1, m1x, m1y);
  cv::initUndistortRectifyMap(K2, D2, R2, P2, size, CV_32FC1, m2x, m2y);
  cv::remap(r.left, left_rect, m1x, m1y, cv::INTER_LINEAR);
  cv::remap(r.right, right_rect, m2x, m2y, cv::INTER_LINEAR);
  cv::Mat gl, gr;
  cv::cvtColor(left_rect, gl, cv::COLOR_BGR2GRAY);
  cv::cvtColor(right_rect, gr, cv::COLOR_BGR2GRAY);
  const int block = 5;
  cv::Ptr<cv::StereoSGBM> sgbm =
      cv::StereoSGBM::create(64, 192, block, 8 * block * block, 32 * block * block, 1, 0, 10, 0, 0,
                             cv::StereoSGBM::MODE_SGBM);
  cv::Mat disparity16;
  sgbm->compute(gl, gr, disparity16);
  cv::Mat disparity;
  disparity16.convertTo(disparity, CV_32F, 1.0 / 16);
  cv::Mat points;
  cv::reprojectImageTo3D(disparity, points, Q, true);
  // Compare along each rectified pixel: the SGBM point, rotated back into the original left
  // frame (x_left = R1ᵀ x_rect), against the true depth at the pixel it projects to.
  Matrix3d r1;
  cv::cv2eigen(R1, r1);
  std::vector<double> err;
  for (int y = 0; y < points.rows; y += 2) {
    for (int x = 0; x < points.cols; x += 2) {
      if (!(disparity.at<float>(y, x) > 64)) continue;
      const cv::Vec3f p = points.at<cv::Vec3f>(y, x);
      const Vector3d q = r1.transpose() * Vector3d(p[0], p[1], p[2]);
      Vector2d px;
      if (!ProjectPoint(c.left, q, &px)) continue;
      const double z = Bilinear(r.depth_left, px.x(), px.y());
      if (!std::isfinite(z)) continue;
      // Stay off the cloth's silhouette, where SGBM fattens foreground edges.
      const int ix = static_cast<int>(std::lround(px.x())),
                iy = static_cast<int>(std::lround(px.y()));
      bool interior = true;
      for (int dy = -4; dy <= 4 && interior; dy += 4)
        for (int dx = -4; dx <= 4 && interior; dx += 4)
          interior = iy + dy >= 0 && iy + dy < r.mask_left.rows && ix + dx >= 0 &&
                     ix + dx < r.mask_left.cols && r.mask_left.at<uint8_t>(iy + dy, ix + dx);
      if (!interior) continue;
      err.push_back(std::abs(q.z() - z));
    }
  }
  ASSERT_GT(err.size(), 40000u);  // ~ half the cloth's pixels at a 2-px stride
  std::nth_element(err.begin(), err.begin() + err.size() / 2, err.end());
  const double median = err[err.size() / 2];
  std::cout << "SGBM vs truth: median |dZ| " << median * 1e3 << " mm over " << err.size()
            << " px\n";
  EXPECT_LE(median, 3e-3);
}

TEST(RenderTruth, OccludedCornersAreNotVisible) {
  // A strongly yawed, deeply folded sheet hides intersections behind folds in at least one view;
  // each hidden one must have cloth in front of it along its ray: the rendered depth at its pixel
  // is clearly smaller than its own depth.
  TestSceneOptions o;
  o.fold_angle_deg = 60.0;
  o.fold_wavelength_m = 0.08;
  o.yaw_deg = 50.0;
  o.bend_radius_m = 0.0;
  o.render.supersampling = 1;
  const TestStereoScene scene = MakeTestStereoScene(o);
  const CornerTruth& c = scene.render.corners;
  int hidden = 0, visible = 0;
  for (int k = 0; k < c.size(); ++k) {
    const double x = c.px_left(k, 0), y = c.px_left(k, 1);
    if (!(x >= 1 && y >= 1 && x < 1022 && y < 766)) continue;
    const double z = scene.render.depth_left.at<float>(static_cast<int>(std::lround(y)),
                                                       static_cast<int>(std::lround(x)));
    if (c.visible_left[k]) {
      ++visible;
    } else {
      ++hidden;
      EXPECT_LT(z, c.xyz(k, 2) - 2e-3) << "hidden corner " << k << " has nothing in front of it";
    }
  }
  EXPECT_GT(hidden, 20);
  EXPECT_GT(visible, 100);
}

TEST(RenderTruth, IdenticalSeedsGiveIdenticalImagesAndDifferentSeedsDiffer) {
  TestSceneOptions o;
  o.rig.image_width = 320;
  o.rig.image_height = 240;
  o.rig.focal_px = 400;
  o.render.seed = 11;
  o.render.num_threads = 1;
  const TestStereoScene a = MakeTestStereoScene(o);
  o.render.num_threads = 3;  // banding across threads must not change a byte
  const TestStereoScene b = MakeTestStereoScene(o);
  o.render.seed = 12;
  const TestStereoScene d = MakeTestStereoScene(o);
  EXPECT_EQ(cv::norm(a.render.left, b.render.left, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.render.right, b.render.right, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(a.render.left, d.render.left, cv::NORM_L1), 1000.0);
  EXPECT_GT(cv::norm(a.render.right, d.render.right, cv::NORM_L1), 1000.0);
  // The truth does not depend on the noise seed.
  EXPECT_EQ(cv::norm(a.render.depth_left, d.render.depth_left, cv::NORM_INF), 0.0);
}

TEST(RenderTruth, ThirdCameraIsRenderedAndProjected) {
  TestSceneOptions o;
  o.rig.image_width = 320;
  o.rig.image_height = 240;
  o.rig.focal_px = 400;
  o.rig.third_offset_m = Vector3d(0.0, -0.10, 0.0);
  const TestStereoScene s = MakeTestStereoScene(o);
  ASSERT_FALSE(s.render.third.empty());
  ASSERT_EQ(s.render.corners.px_third.rows(), s.render.corners.size());
  // 10 cm upwards at 1 m with f = 400 px: the third view sees the cloth ≈ 40 px lower.
  double mean_dy = 0.0;
  for (int k = 0; k < s.render.corners.size(); ++k)
    mean_dy += s.render.corners.px_third(k, 1) - s.render.corners.px_left(k, 1);
  mean_dy /= s.render.corners.size();
  EXPECT_NEAR(mean_dy, 40.0, 3.0);
}

TEST(RenderTruth, InvalidOptionsAreRejected) {
  RenderOptions o;
  o.supersampling = 4;
  std::string error;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("supersampling"), std::string::npos);
  EXPECT_THROW(o.Check(), InputError);
  RigOptions rig;
  rig.baseline_m = -1;
  EXPECT_THROW(MakeStereoRig(rig), InputError);
}

}  // namespace
}  // namespace drapelab::datasets
