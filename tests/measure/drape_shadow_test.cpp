// The Cusick drape coefficient measured from a capture (measure/drape_shadow.h), against the
// simulated drape it was rendered from: the bundled Cusick experiment (datasets/experiments/
// cusick.json, a 30 cm disc on an 18 cm disk) seen from above at 1 m, from the renderer's own
// depth and mask and through SGBM; and from 2 m, where the camera sees more of what hangs below
// the outline. The truth is the drape's shadow rasterised from its mesh (sim::
// CusickDrapeCoefficient), with the flat specimen's area π r² as the measurement takes it.
#include "measure/drape_shadow.h"

#include <cmath>
#include <cstdio>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "capture/stereo.h"
#include "core/error.h"
#include "datasets/synth.h"
#include "datasets/test_scene.h"
#include "sim/drape_coefficient.h"
#include "sim/scene.h"
#include "testing/test_utils.h"

namespace drapelab::measure {
namespace {

struct Truth {
  double coefficient;  // with A_D = π r², as measured
  int nodes;
  Vector3d disk_centre_left_m, disk_normal_left;
};

struct Rendered {
  datasets::SynthResult synth;
  Truth truth;
};

// cusick.json with its cameras `distance_m` above the disk and the focal length scaled with it
// (the specimen keeps its size in the image).
Rendered Render(double distance_m) {
  sim::Scene scene = sim::LoadScene(
      (drapelab::testing::SourceDir() / "datasets/experiments/cusick.json").string());
  if (distance_m != 1.0) {
    scene.cameras_json = "{\"distance_m\": " + std::to_string(distance_m) +
                         ", \"focal_px\": " + std::to_string(1250 * distance_m) + "}";
  }
  Rendered r{datasets::SynthesizeDrape(scene), {}};
  const sim::Obstacle& disk = scene.obstacles.at(0);
  const sim::DrapeCoefficient dc = sim::CusickDrapeCoefficient(r.synth.drape_world, disk);
  const double specimen = M_PI * 0.15 * 0.15;
  r.truth.coefficient = (dc.shadow_area_m2 - dc.disk_area_m2) / (specimen - dc.disk_area_m2);
  r.truth.nodes = dc.nodes;
  const datasets::RigidTransform& left_from_world = r.synth.rig.left_from_world;
  // The disk's top face, where the specimen lies, passes through its centre.
  r.truth.disk_centre_left_m = left_from_world * disk.center_m;
  r.truth.disk_normal_left = left_from_world.R * disk.normal;
  return r;
}

capture::Capture TrueCapture(const datasets::StereoRender& render) {
  capture::Capture c;
  c.color = render.left;
  c.depth = render.depth_left;
  c.mask = render.mask_left;
  return c;
}

void Print(const std::string& what, const CaptureDrape& d, const Truth& t) {
  std::printf(
      "%s: DC %.4f in [%.4f, %.4f] (truth %.4f, error %+.4f), %d nodes (truth %d); shadow %.5f m², "
      "outline %.3f m ± %.5f m², hidden ≤ %.5f m²; silhouette %lld px (%lld from colour, %lld off "
      "the specimen's space)\n",
      what.c_str(), d.coefficient, d.coefficient_lower, d.coefficient_upper, t.coefficient,
      d.coefficient - t.coefficient, d.nodes, t.nodes, d.shadow_area_m2, d.outline_length_m,
      d.outline_uncertainty_m2, d.hidden_area_bound_m2, static_cast<long long>(d.cloth_pixels),
      static_cast<long long>(d.pixels_from_colour), static_cast<long long>(d.pixels_off_specimen));
}

// The measured interval holds the true DC, the nodes are the drape's, and the flat top is the
// disk's face.
void ExpectMatchesTruth(const CaptureDrape& d, const Truth& t) {
  EXPECT_LE(d.coefficient_lower, t.coefficient);
  EXPECT_GE(d.coefficient_upper, t.coefficient);
  EXPECT_EQ(d.nodes, t.nodes);
  EXPECT_LT(std::acos(std::min(1.0, d.plane_normal.dot(t.disk_normal_left))) * 180 / M_PI, 0.5)
      << "the flat top's normal";
  // Within the capture's depth budget (docs/capture.md: median |Δz| ≤ 1.5 mm).
  EXPECT_LT(std::abs((d.plane_point_m - t.disk_centre_left_m).dot(t.disk_normal_left)), 0.0015)
      << "the flat top's plane lies on the disk's face";
}

double Iou(const cv::Mat& a, const cv::Mat& b) {
  const cv::Mat A = a != 0, B = b != 0;
  return static_cast<double>(cv::countNonZero(A & B)) / cv::countNonZero(A | B);
}

TEST(DrapeShadow, TheBundledCusickDrapeFromAboveHoldsItsTrueCoefficient) {
  const Rendered one_m = Render(1.0);
  ASSERT_EQ(one_m.truth.nodes, 8);  // the drape falls into eight nodes
  const datasets::StereoRender& r = one_m.synth.render;

  // From the renderer's depth and mask: only what the camera cannot see below the outline.
  const CaptureDrape exact = CusickDrapeFromCapture(TrueCapture(r), &r.calibration);
  Print("1 m, true depth", exact, one_m.truth);
  ExpectMatchesTruth(exact, one_m.truth);
  EXPECT_LE(exact.coefficient, one_m.truth.coefficient) << "the camera sees less than the shadow";
  EXPECT_TRUE(exact.warning.empty()) << exact.warning;
  // A pixel along the outline, in DC (the interval's `lower` margin).
  const double pixel_dc =
      exact.outline_uncertainty_m2 / (exact.specimen_area_m2 - exact.disk_area_m2);
  // The outline's pixels cast their whole footprint (CaptureDrapeOptions::outline_pixel_footprint),
  // so the shadow is not half a pixel short all round: within half a pixel of the truth, with
  // what hangs out of sight (−0.0017 measured; −0.011 from the pixel centres' triangles alone).
  EXPECT_LT(one_m.truth.coefficient - exact.coefficient, 0.5 * pixel_dc);

  // Through SGBM (the capture command's defaults).
  capture::StereoMatcherOptions o;
  o.min_depth_m = 0.6;
  o.max_depth_m = 2.0;
  const capture::Capture cap = capture::ComputeCapture(r.left, r.right, r.calibration, o);
  const CaptureDrape sgbm = CusickDrapeFromCapture(cap, &r.calibration);
  Print("1 m, SGBM", sgbm, one_m.truth);
  ExpectMatchesTruth(sgbm, one_m.truth);
  // What stereo matching and segmentation change: less than a pixel along the outline.
  EXPECT_LT(std::abs(sgbm.shadow_area_m2 - exact.shadow_area_m2), exact.outline_uncertainty_m2);
  // So through SGBM too the DC is within a pixel of the truth (−0.0096 measured; −0.022 from the
  // pixel centres' triangles alone).
  EXPECT_LT(std::abs(sgbm.coefficient - one_m.truth.coefficient), pixel_dc);
  // The drape profile: 360 sectors; the star-shaped shadow's area is ½ Σ r² Δθ, to 2 %: the
  // largest radius in each 1° sector overstates a ragged outline (by 1.1 % here).
  ASSERT_EQ(sgbm.radius_profile_m.size(), 360u);
  double half_r2 = 0;
  for (double r2 : sgbm.radius_profile_m) half_r2 += 0.5 * r2 * r2 * (2 * M_PI / 360);
  std::printf("profile: radius %.1f–%.1f mm, mean %.1f mm; ½ Σ r² Δθ %.5f m² against %.5f m²\n",
              1e3 * sgbm.radius_min_m, 1e3 * sgbm.radius_max_m, 1e3 * sgbm.radius_mean_m, half_r2,
              sgbm.shadow_area_m2);
  EXPECT_NEAR(half_r2, sgbm.shadow_area_m2, 0.02 * sgbm.shadow_area_m2);
  EXPECT_LE(sgbm.radius_max_m, 0.15 + 0.01);
  EXPECT_GE(sgbm.radius_min_m, 0.08);

  // The silhouette from the colour image, at half intensity, is closer to the truth than the
  // capture's mask (which keeps only pixels with depth).
  const double iou_silhouette = Iou(sgbm.silhouette, r.mask_left);
  const double iou_mask = Iou(cap.mask, r.mask_left);
  std::printf("silhouette IoU %.4f, the capture's mask %.4f\n", iou_silhouette, iou_mask);
  EXPECT_GT(iou_silhouette, iou_mask);

  // Without the colour silhouette the capture's mask alone is measured, and the interval need
  // not hold the truth: it is smaller.
  CaptureDrapeOptions mask_only;
  mask_only.silhouette_from_colour = false;
  const CaptureDrape from_mask = CusickDrapeFromCapture(cap, &r.calibration, mask_only);
  Print("1 m, SGBM, the capture's mask", from_mask, one_m.truth);
  EXPECT_LT(from_mask.shadow_area_m2, sgbm.shadow_area_m2);

  // Stereo outliers on the cloth (40 pixels at 3 m, far below the tester): left out, as lying
  // outside the space the specimen can take. Their triangles, reaching 2 m down, used to cast
  // shadows of any size.
  capture::Capture outliers = cap;
  outliers.depth = cap.depth.clone();
  {
    int put = 0;
    for (int y = 0; y < cap.mask.rows && put < 40; y += 7)
      for (int x = 0; x < cap.mask.cols && put < 40; x += 7)
        if (cap.mask.at<uint8_t>(y, x) && std::isfinite(cap.depth.at<float>(y, x))) {
          outliers.depth.at<float>(y, x) = 3.0f;
          ++put;
        }
  }
  const CaptureDrape with_outliers = CusickDrapeFromCapture(outliers, &r.calibration);
  Print("1 m, SGBM, 40 outliers at 3 m", with_outliers, one_m.truth);
  EXPECT_GE(with_outliers.pixels_off_specimen, sgbm.pixels_off_specimen + 40);
  EXPECT_LT(std::abs(with_outliers.shadow_area_m2 - sgbm.shadow_area_m2),
            0.1 * sgbm.outline_uncertainty_m2);

  // Something bright apart from the drape, larger than it (the colour segmentation's largest
  // part then): it does not enter the silhouette, which keeps to the capture's cloth.
  capture::Capture with_board = cap;
  with_board.color = cap.color.clone();
  with_board.color(cv::Rect(0, 0, 330, 330)).setTo(cv::Scalar::all(200));
  const CaptureDrape beside = CusickDrapeFromCapture(with_board, &r.calibration);
  Print("1 m, SGBM, a bright board beside it", beside, one_m.truth);
  EXPECT_EQ(cv::countNonZero(beside.silhouette(cv::Rect(0, 0, 330, 330))), 0);
  EXPECT_LE(beside.shadow_area_m2, sgbm.shadow_area_m2);
  EXPECT_GE(beside.shadow_area_m2, from_mask.shadow_area_m2);

  // From 2 m (the same image scale), less hangs out of sight: the error and the bound shrink.
  const Rendered two_m = Render(2.0);
  const CaptureDrape far =
      CusickDrapeFromCapture(TrueCapture(two_m.synth.render), &two_m.synth.render.calibration);
  Print("2 m, true depth", far, two_m.truth);
  ExpectMatchesTruth(far, two_m.truth);
  EXPECT_LT(std::abs(far.coefficient - two_m.truth.coefficient),
            std::abs(exact.coefficient - one_m.truth.coefficient));
  EXPECT_LT(far.hidden_area_bound_m2, exact.hidden_area_bound_m2);
}

TEST(DrapeShadow, ACaptureWithoutDepthOrClothIsRefused) {
  const Rendered one_m = Render(1.0);
  const datasets::StereoRender& r = one_m.synth.render;
  capture::Capture c = TrueCapture(r);
  c.depth = cv::Mat();
  EXPECT_NE(drapelab::testing::InputErrorMessage([&] {
              CusickDrapeFromCapture(c, &r.calibration);
            }).find("no depth"),
            std::string::npos);
  c = TrueCapture(r);
  c.mask = cv::Mat();
  EXPECT_NE(drapelab::testing::InputErrorMessage([&] {
              CusickDrapeFromCapture(c, &r.calibration);
            }).find("no cloth mask"),
            std::string::npos);
  // Depth without the calibration or points to back-project it.
  c = TrueCapture(r);
  EXPECT_NE(drapelab::testing::InputErrorMessage([&] {
              CusickDrapeFromCapture(c, nullptr);
            }).find("calibration"),
            std::string::npos);
  // An empty mask on an image of the backdrop alone (its noise): nothing to measure.
  c = TrueCapture(r);
  c.mask = cv::Mat::zeros(r.mask_left.size(), CV_8U);
  c.color = cv::Mat(r.left.size(), CV_8UC3);
  cv::randu(c.color, cv::Scalar::all(11), cv::Scalar::all(17));
  try {
    CusickDrapeFromCapture(c, &r.calibration);
    ADD_FAILURE() << "no failure on an empty mask";
  } catch (const FailureError& e) {
    EXPECT_NE(std::string(e.what()).find("cloth"), std::string::npos) << e.what();
  }
  // A hanging sheet seen from the front (the demo's tea towel, 0.42 × 0.50 m) is no drape
  // tester: its "shadow" is larger than the flat specimen.
  const datasets::TestStereoScene sheet = datasets::MakeTestStereoScene();
  try {
    CusickDrapeFromCapture(TrueCapture(sheet.render), &sheet.render.calibration);
    ADD_FAILURE() << "a hanging sheet was measured as a drape";
  } catch (const FailureError& e) {
    EXPECT_NE(std::string(e.what()).find("larger than the flat specimen"), std::string::npos)
        << e.what();
  }
  // The whole frame as the mask: the plane found is the backdrop's, and most of the "silhouette"
  // lies outside the space the specimen can take (this gave DC −0.074 with exit 0).
  c = TrueCapture(r);
  c.mask = cv::Mat(r.mask_left.size(), CV_8U, cv::Scalar(255));
  try {
    CusickDrapeFromCapture(c, &r.calibration);
    ADD_FAILURE() << "a mask of the whole frame was measured as a drape";
  } catch (const FailureError& e) {
    EXPECT_NE(std::string(e.what()).find("outside the space the specimen can take"),
              std::string::npos)
        << e.what();
  }
  // Depths half what they are (a calibration off by 2 in scale): the shadow is a quarter of the
  // drape's, smaller than the disk it lies on.
  c = TrueCapture(r);
  c.depth = 0.5 * c.depth;
  try {
    CusickDrapeFromCapture(c, &r.calibration);
    ADD_FAILURE() << "a shadow smaller than the disk was measured";
  } catch (const FailureError& e) {
    EXPECT_NE(std::string(e.what()).find("smaller than the disk"), std::string::npos) << e.what();
  }
  // A specimen no larger than its disk, a NaN diameter, a raster coarser than the disk allows
  // (--resolution-mm 1000 gave DC −0.562 with exit 0).
  CaptureDrapeOptions o;
  o.resolution_m = 1.0;
  EXPECT_NE(drapelab::testing::InputErrorMessage([&] {
              o.Check();
            }).find("at most the disk's diameter / 50"),
            std::string::npos);
  o = CaptureDrapeOptions();
  o.specimen_diameter_m = 0.18;
  EXPECT_NE(drapelab::testing::InputErrorMessage([&] { o.Check(); }).find("larger than the disk"),
            std::string::npos);
  o = CaptureDrapeOptions();
  o.disk_diameter_m = std::nan("");
  EXPECT_NE(drapelab::testing::InputErrorMessage([&] { o.Check(); }).find("disk's diameter"),
            std::string::npos);
}

}  // namespace
}  // namespace drapelab::measure
