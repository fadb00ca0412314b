// 3D corners, mesh, dense uv and `drapelab measure` on the stand-alone synthetic stereo grid.
#include "measure/measure_capture.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/calibration_io.h"
#include "core/error.h"
#include "datasets/h5_store.h"
#include "measure/synthetic_grid.h"
#include "testing/test_utils.h"

namespace drapelab::measure {
namespace {

const testing::SyntheticGrid& Scene() {
  static const testing::SyntheticGrid scene = testing::RenderSyntheticGrid();
  return scene;
}

// A capture of the scene, with its own copies of the images: a test that changes them (an
// empty mask, say) must not change the scene the other tests share.
capture::Capture CaptureOf(const testing::SyntheticGrid& s, bool with_depth = true) {
  capture::Capture c;
  c.color = s.left.clone();
  c.mask = s.mask.clone();
  if (with_depth) c.depth = s.depth.clone();
  return c;
}

double Rms3d(const std::vector<Corner3d>& corners, const testing::SyntheticGrid& s,
             CornerSource source, int* n) {
  double sum2 = 0;
  *n = 0;
  for (const auto& c : corners) {
    if (c.source != source) continue;
    sum2 += (c.xyz_m - s.xyz[c.i + s.grid.num_u * c.j]).squaredNorm();
    ++*n;
  }
  return *n ? std::sqrt(sum2 / *n) : 1e9;
}

TEST(MeasureCapture, TriangulatesMatchedCornersWithinAMillimetre) {
  const auto& s = Scene();
  const MeasureResult r = MeasureCapture(CaptureOf(s), s.grid, s.right, &s.calib);
  ASSERT_TRUE(r.right.has_value()) << r.right_failure;
  int n = 0;
  const double rms = Rms3d(r.corners, s, CornerSource::kStereo, &n);
  std::cout << r.BriefReport() << "\nstereo 3D rms " << rms * 1e3 << " mm over " << n << "\n";
  EXPECT_GE(n, 0.98 * s.xyz.size());
  EXPECT_LE(rms, 1.5e-3);
  int right_within_1px = 0;
  for (const auto& c : r.corners) {
    if (c.source == CornerSource::kStereo) {
      EXPECT_LE(c.reprojection_error_px, 1.0);
      if ((c.px_right - s.px_right[c.i + s.grid.num_u * c.j]).norm() <= 1.0) ++right_within_1px;
    }
  }
  EXPECT_GE(right_within_1px, 0.995 * n);
  // The mesh: every measured corner valid at its grid vertex, uv from the grid.
  EXPECT_EQ(r.mesh.num_vertices(), s.grid.num_intersections());
  int valid = 0;
  for (int k = 0; k < r.mesh.num_vertices(); ++k) {
    valid += r.mesh.valid(k);
    EXPECT_NEAR(r.mesh.uv(k, 0), s.grid.RestUv(r.mesh.ij(k, 0), r.mesh.ij(k, 1)).x(), 1e-12);
  }
  EXPECT_EQ(valid, static_cast<int>(r.corners.size()));
}

// Stereo matching that fails on a steep fold leaves steps in the depth map that no occluder
// made; the occlusion test then drops the corners beside them. With the right image they are kept
// where they triangulate and their triangulated neighbours confirm the depth
// (MeasureOptions::occlusion_edge_kept_if_triangulated); without it, or with the option off,
// they are dropped.
TEST(MeasureCapture, CornersBesideAFalseDepthStepAreKeptWhereTriangulated) {
  const auto& s = Scene();
  capture::Capture cap = CaptureOf(s);
  // A strip 3 px wide, 3 cm nearer, through the crossings of column 10 in rows 5–15.
  const int u = s.grid.num_u;
  std::set<std::pair<int, int>> beside;
  for (int j = 5; j <= 15; ++j) {
    const Vector2d p = s.px_left[10 + u * j];
    const int x = static_cast<int>(std::lround(p.x())) + 2,
              y = static_cast<int>(std::lround(p.y()));
    cv::Mat strip = cap.depth(cv::Rect(x, y - 3, 3, 7));
    strip -= 0.03;
    beside.insert({10, j});
  }
  auto count_beside = [&](const MeasureResult& r, double* rms_m) {
    int n = 0;
    double sum2 = 0;
    for (const auto& c : r.corners)
      if (beside.count({c.i, c.j})) {
        ++n;
        sum2 += (c.xyz_m - s.xyz[c.i + u * c.j]).squaredNorm();
      }
    if (rms_m) *rms_m = n ? std::sqrt(sum2 / n) : 0;
    return n;
  };
  MeasureOptions off;
  off.occlusion_edge_kept_if_triangulated = false;
  const int dropped_off =
      11 - count_beside(MeasureCapture(cap, s.grid, s.right, &s.calib, off), nullptr);
  const int dropped_depth_only =
      11 - count_beside(MeasureCapture(cap, s.grid, cv::Mat(), &s.calib), nullptr);
  double rms_m = 0;
  const int kept = count_beside(MeasureCapture(cap, s.grid, s.right, &s.calib), &rms_m);
  std::cout << "beside the false step: dropped " << dropped_off << " of 11 with the option off, "
            << dropped_depth_only << " without the right image; kept " << kept
            << " with it, 3D rms " << rms_m * 1e3 << " mm\n";
  EXPECT_GE(dropped_off, 8);  // the step is there: the occlusion test drops them
  EXPECT_EQ(dropped_depth_only, dropped_off);
  EXPECT_EQ(kept, 11);
  EXPECT_LE(rms_m, 1.5e-3);
}

TEST(MeasureCapture, FallsBackToTheDepthMapWithoutARightImage) {
  const auto& s = Scene();
  const MeasureResult r = MeasureCapture(CaptureOf(s), s.grid, cv::Mat(), &s.calib);
  int n = 0;
  const double rms = Rms3d(r.corners, s, CornerSource::kDepth, &n);
  std::cout << "depth-lookup 3D rms " << rms * 1e3 << " mm over " << n << "\n";
  EXPECT_EQ(n, static_cast<int>(r.corners.size()));
  // The lookup's error is the corner's pixel error times the depth slope plus the window
  // median's bias on the curved sheet: a few mm at most.
  EXPECT_LE(rms, 3e-3);
}

// Corners at the true pixels of the synthetic sheet (left and right), for ComputeCorners3d.
std::vector<Corner> TrueCorners(const testing::SyntheticGrid& s, bool right) {
  std::vector<Corner> out;
  for (int j = 0; j < s.grid.num_v; ++j)
    for (int i = 0; i < s.grid.num_u; ++i) {
      Corner c;
      c.i = i;
      c.j = j;
      c.px = (right ? s.px_right : s.px_left)[i + s.grid.num_u * j];
      const bool border = i == 0 || j == 0 || i == s.grid.num_u - 1 || j == s.grid.num_v - 1;
      if (!border) c.px_gradient = c.px;
      c.line_fit = border;
      out.push_back(c);
    }
  return out;
}

TEST(MeasureCapture, TriangulatesWithTheSameEstimatorInBothImages) {
  // (10,12): the line fit in the left image (true position), the gradient estimate in both
  // images biased alike by 1.5 px (a fold's shading): the left line fit with the right gradient
  // estimate is 1.5 px off in disparity (≈ 1 cm at 1 m), the two gradient estimates are not.
  const auto& s = Scene();
  std::vector<Corner> left = TrueCorners(s, false), right = TrueCorners(s, true);
  const int k = 10 + s.grid.num_u * 12;
  const Vector2d bias(1.5, 0.0);
  left[k].px_gradient += bias;
  left[k].line_fit = true;
  right[k].px += bias;
  right[k].px_gradient = right[k].px;
  const capture::Capture cap = CaptureOf(s);
  for (bool joint : {true, false}) {
    Corner3dOptions o;
    o.same_estimator_in_both = joint;
    o.max_depth_roughness_m = 0;
    const std::vector<Corner3d> c3 = ComputeCorners3d(left, &right, cap, &s.calib, o);
    ASSERT_EQ(c3[k].source, CornerSource::kStereo);
    const double err = (c3[k].xyz_m - s.xyz[k]).norm();
    std::cout << "same_estimator_in_both " << joint << ": 3D error " << err * 1e3 << " mm\n";
    if (joint) {
      EXPECT_LE(err, 2e-3);
      EXPECT_EQ(c3[k].px_left, left[k].px);  // the reported left pixel stays the best one
    } else {
      EXPECT_GE(err, 5e-3);
    }
  }
}

TEST(MeasureCapture, StereoDepthOffItsNeighboursFallsBackToTheDepthMap) {
  // The right corner at (0,12) 2.6 px off along x (the epipolar direction: the reprojection
  // check cannot see it; seed_top_edge had such an 18 mm outlier).
  const auto& s = Scene();
  const std::vector<Corner> left = TrueCorners(s, false);
  std::vector<Corner> right = TrueCorners(s, true);
  const int k = 0 + s.grid.num_u * 12;
  right[k].px.x() += 2.6;
  const capture::Capture cap = CaptureOf(s);
  Corner3dOptions off;
  off.max_depth_roughness_m = 0;
  Corner3dSummary sum_off, sum_on;
  const auto c_off = ComputeCorners3d(left, &right, cap, &s.calib, off, &sum_off);
  const auto c_on = ComputeCorners3d(left, &right, cap, &s.calib, {}, &sum_on);
  EXPECT_EQ(c_off[k].source, CornerSource::kStereo);
  EXPECT_GE((c_off[k].xyz_m - s.xyz[k]).norm(), 1e-2);
  EXPECT_EQ(c_on[k].source, CornerSource::kDepth);
  EXPECT_LE((c_on[k].xyz_m - s.xyz[k]).norm(), 3e-3);
  // Only that corner: every other one stays triangulated.
  EXPECT_EQ(sum_on.num_stereo, sum_off.num_stereo - 1);
  EXPECT_EQ(sum_on.num_stereo_rejected, sum_off.num_stereo_rejected + 1);
}

TEST(MeasureCapture, PlacesAnIntersectionOnlyTheRightImageShows) {
  // Intersection (10,12) rubbed out of the left image (a patch of plain cloth over the crossing
  // and its four arms), intact in the right one.
  const auto& s = Scene();
  capture::Capture cap = CaptureOf(s);
  cap.color = s.left.clone();
  const int k = 10 + s.grid.num_u * 12;
  const cv::Point centre(static_cast<int>(std::lround(s.px_left[k].x())),
                         static_cast<int>(std::lround(s.px_left[k].y())));
  const cv::Vec3b cloth = s.left.at<cv::Vec3b>(centre + cv::Point(6, 6));  // inside a square
  cv::circle(cap.color, centre, 7, cv::Scalar(cloth[0], cloth[1], cloth[2]), cv::FILLED);
  auto find = [](const MeasureResult& r) -> const Corner3d* {
    for (const auto& c : r.corners)
      if (c.i == 10 && c.j == 12) return &c;
    return nullptr;
  };
  MeasureOptions left_only;
  left_only.transfer_right_only = false;
  const MeasureResult without = MeasureCapture(cap, s.grid, s.right, &s.calib, left_only);
  ASSERT_EQ(find(without), nullptr) << "the rubbed-out intersection is still found in the left";
  EXPECT_EQ(without.corners_3d_summary.num_right_only, 0);
  const MeasureResult with = MeasureCapture(cap, s.grid, s.right, &s.calib);
  const Corner3d* c = find(with);
  ASSERT_NE(c, nullptr);
  EXPECT_EQ(c->source, CornerSource::kRightDepth);
  EXPECT_EQ(with.corners_3d_summary.num_right_only, 1);
  EXPECT_EQ(with.corners.size(), without.corners.size() + 1);
  const double px_error = (c->px_left - s.px_left[k]).norm();
  const double xyz_error_mm = (c->xyz_m - s.xyz[k]).norm() * 1e3;
  std::cout << "(10,12) placed from the right image: " << px_error << " px, " << xyz_error_mm
            << " mm from the truth\n";
  // The right corner's own error (about 0.1–0.2 px on this render) carried through the depth map.
  EXPECT_LT(px_error, 0.5);
  EXPECT_LT(xyz_error_mm, 1.0);
  // The mesh and the dense (u,v) include it.
  EXPECT_TRUE(with.mesh.valid(k));
  EXPECT_FALSE(without.mesh.valid(k));
  const cv::Point in_cell = centre + cv::Point(6, 6);  // the cell below-right of (10,12)
  EXPECT_TRUE(std::isfinite(with.uv.at<cv::Vec2f>(in_cell)[0]));
  EXPECT_FALSE(std::isfinite(without.uv.at<cv::Vec2f>(in_cell)[0]));
}

TEST(MeasureCapture, DenseUvMatchesTheTrueRestCoordinates) {
  const auto& s = Scene();
  const MeasureResult r = MeasureCapture(CaptureOf(s), s.grid, cv::Mat(), &s.calib);
  std::vector<double> err;
  int inside_grid = 0;
  for (int y = 0; y < s.mask.rows; y += 3)
    for (int x = 0; x < s.mask.cols; x += 3) {
      const cv::Vec2d t = s.uv.at<cv::Vec2d>(y, x);
      const bool in_grid = t[0] > 0.0105 && t[0] < 0.4095 && t[1] > 0.0105 && t[1] < 0.4895;
      if (!in_grid) continue;
      ++inside_grid;
      const cv::Vec2f e = r.uv.at<cv::Vec2f>(y, x);
      if (!std::isfinite(e[0])) continue;
      err.push_back(std::hypot(e[0] - t[0], e[1] - t[1]));
    }
  std::sort(err.begin(), err.end());
  ASSERT_FALSE(err.empty());
  const double p99 = err[err.size() * 99 / 100];
  std::cout << "dense uv: " << err.size() << "/" << inside_grid << " pixels, p99 error "
            << p99 * 1e3 << " mm\n";
  EXPECT_GE(err.size(), 0.99 * inside_grid);
  EXPECT_LE(p99, 0.5e-3);  // a quarter of a pixel's footprint is ≈ 0.2 mm at 1 m
}

TEST(MeasureCapture, ClothAxesGiveTheTurnedSpecimenItsOwnLabels) {
  // The same cloth seen turned 90° clockwise in the image: its +u now runs image-down and its +v
  // image-right. With --cloth-axes down,right every corner must carry its own (i,j) and lie at the
  // true pixel (rotated), and the dense uv must be the cloth's own.
  const auto& s = Scene();
  capture::Capture turned;
  cv::rotate(s.left, turned.color, cv::ROTATE_90_CLOCKWISE);
  cv::rotate(s.mask, turned.mask, cv::ROTATE_90_CLOCKWISE);
  const int H = s.left.rows;  // source (x, y) → turned (H − 1 − y, x)
  auto turn = [&](const Vector2d& p) { return Vector2d(H - 1 - p.y(), p.x()); };
  MeasureOptions options;
  options.cloth_axes = ClothAxes::Parse("down,right", "test");
  const MeasureResult r = MeasureCapture(turned, s.grid, cv::Mat(), nullptr, options);
  ASSERT_GE(r.left.corners.size(), 0.98 * s.grid.num_intersections()) << r.BriefReport();
  int within_1px = 0;
  for (const Corner& c : r.left.corners) {
    ASSERT_TRUE(c.i >= 0 && c.i < s.grid.num_u && c.j >= 0 && c.j < s.grid.num_v);
    within_1px += (c.px - turn(s.px_left[c.i + s.grid.num_u * c.j])).norm() <= 1.0;
  }
  EXPECT_EQ(within_1px, static_cast<int>(r.left.corners.size()))
      << "corners whose (i,j) is not the cloth's own";
  EXPECT_EQ(r.mesh.num_vertices(), s.grid.num_intersections());
  // Dense uv at the grid's cells, against the truth at the corresponding source pixel.
  std::vector<double> err;
  for (int y = 0; y < s.mask.rows; y += 7)
    for (int x = 0; x < s.mask.cols; x += 7) {
      const cv::Vec2d t = s.uv.at<cv::Vec2d>(y, x);
      if (!(t[0] > 0.0105 && t[0] < 0.4095 && t[1] > 0.0105 && t[1] < 0.4895)) continue;
      const cv::Vec2f e = r.uv.at<cv::Vec2f>(x, H - 1 - y);
      if (std::isfinite(e[0])) err.push_back(std::hypot(e[0] - t[0], e[1] - t[1]));
    }
  ASSERT_GT(err.size(), 1000u);
  std::sort(err.begin(), err.end());
  EXPECT_LE(err[err.size() * 99 / 100], 0.5e-3);
  // The image-frame default on the turned image labels a transposed grid: the wrong grid size.
  EXPECT_THROW(MeasureCapture(turned, s.grid, cv::Mat(), nullptr), FailureError);
}

TEST(MeasureCapture, TheIntersectionsNotPlacedCarryTheClothsLabels) {
  // The turned specimen of the test above with the right third of the image off the mask: the
  // intersections there get no corner. Reported in the cloth's labels, with the corners every
  // intersection once, and those found before they were dropped nearest their own truth.
  const auto& s = Scene();
  capture::Capture turned;
  cv::rotate(s.left, turned.color, cv::ROTATE_90_CLOCKWISE);
  cv::rotate(s.mask, turned.mask, cv::ROTATE_90_CLOCKWISE);
  turned.mask.colRange(turned.mask.cols * 2 / 3, turned.mask.cols).setTo(0);
  const int H = s.left.rows;
  auto turn = [&](const Vector2d& p) { return Vector2d(H - 1 - p.y(), p.x()); };
  MeasureOptions options;
  options.cloth_axes = ClothAxes::Parse("down,right", "test");
  const MeasureResult r = MeasureCapture(turned, s.grid, cv::Mat(), nullptr, options);
  std::cout << r.left.NotPlacedReport() << "\n";
  std::map<std::pair<int, int>, int> seen;
  for (const Corner& c : r.left.corners) ++seen[{c.i, c.j}];
  int near = 0, with_px = 0;
  for (const CornerNotPlaced& n : r.left.not_placed) {
    ++seen[{n.i, n.j}];
    ASSERT_TRUE(n.i >= 0 && n.i < s.grid.num_u && n.j >= 0 && n.j < s.grid.num_v);
    if (!n.px.allFinite()) continue;
    ++with_px;
    // Its own truth is the nearest (the label is the cloth's), within half a pitch.
    int nearest = -1;
    double best = 1e9;
    for (int k = 0; k < s.grid.num_intersections(); ++k) {
      const double d = (n.px - turn(s.px_left[k])).norm();
      if (d < best) {
        best = d;
        nearest = k;
      }
    }
    near += nearest == n.i + s.grid.num_u * n.j && best <= 12.0;
  }
  EXPECT_EQ(static_cast<int>(seen.size()), s.grid.num_intersections());
  for (const auto& [ij, num] : seen) EXPECT_EQ(num, 1) << ij.first << "," << ij.second;
  EXPECT_GE(r.left.not_placed.size(), 100u);
  EXPECT_GE(with_px, 5);
  EXPECT_EQ(near, with_px);
}

TEST(MeasureCapture, CornersTheOverridesRejectAreNotPlacedWhereTheyWere) {
  const auto& s = Scene();
  MeasureOptions options;
  LabelOverrides overrides;
  overrides.reject = {Eigen::Vector2i(5, 5), Eigen::Vector2i(12, 20)};
  options.overrides = overrides;
  const MeasureResult r = MeasureCapture(CaptureOf(s), s.grid, cv::Mat(), nullptr, options);
  int overridden = 0;
  for (const CornerNotPlaced& n : r.left.not_placed) {
    if (n.why != CornerDrop::kOverridden) continue;
    ++overridden;
    EXPECT_TRUE((n.i == 5 && n.j == 5) || (n.i == 12 && n.j == 20)) << n.i << "," << n.j;
    ASSERT_TRUE(n.px.allFinite());
    EXPECT_LE((n.px - s.px_left[n.i + s.grid.num_u * n.j]).norm(), 1.0);
  }
  EXPECT_EQ(overridden, 2) << r.left.NotPlacedReport();
  EXPECT_EQ(r.left.corners.size() + r.left.not_placed.size(),
            static_cast<size_t>(s.grid.num_intersections()));
}

// A capture whose mask shows no printed border (a disc specimen's edge, an image that cuts the
// cloth): the labels cannot be anchored on a border, the failure says how to give an anchor, and
// with the override file's anchor every corner lands at its own label's truth.
TEST(MeasureCapture, AnAnchorLabelsAGridThatShowsNoBorder) {
  const auto& s = Scene();
  capture::Capture cap = CaptureOf(s);
  // The cloth within 6 pitches of intersection (10, 12), in the image: no border line in it
  // (the mask's area gives a pitch estimate of 0.45 × the pitch here; DetectSquares detects again
  // at the squares' spacing).
  const Vector2d centre = s.px_left[10 + s.grid.num_u * 12];
  const double pitch_px = (s.px_left[11 + s.grid.num_u * 12] - centre).norm();
  cv::Mat disc = cv::Mat::zeros(cap.mask.size(), CV_8U);
  cv::circle(disc, cv::Point(static_cast<int>(centre.x()), static_cast<int>(centre.y())),
             static_cast<int>(6 * pitch_px), cv::Scalar(1), cv::FILLED);
  cap.mask &= disc;
  MeasureOptions options;
  try {
    MeasureCapture(cap, s.grid, s.right, &s.calib, options);
    ADD_FAILURE() << "anchored without a border";
  } catch (const FailureError& e) {
    EXPECT_NE(std::string(e.what()).find("\"anchor\""), std::string::npos) << e.what();
  }
  // The anchor a user reads off the image: (13, 9)'s pixel, rounded.
  const Vector2d at = s.px_left[13 + s.grid.num_u * 9];
  LabelOverrides overrides;
  overrides.anchor = LabelOverrides::Anchor{Vector2d(std::round(at.x()), std::round(at.y())),
                                            Eigen::Vector2i(13, 9)};
  options.overrides = overrides;
  const MeasureResult r = MeasureCapture(cap, s.grid, s.right, &s.calib, options);
  EXPECT_NE(r.left.lattice.anchoring.find("anchored by the override file"), std::string::npos)
      << r.left.lattice.anchoring;
  // Every label right: each corner lies at its own label's true pixel, within a third of a cell
  // (a label one off lands a cell away).
  int within = 0, stereo = 0;
  for (const auto& c : r.corners) {
    const double e = (c.px_left - s.px_left[c.i + s.grid.num_u * c.j]).norm();
    within += e <= 1.0;
    stereo += c.source == CornerSource::kStereo;
    EXPECT_LE(e, pitch_px / 3) << "(" << c.i << ", " << c.j << ") " << e << " px from its truth";
  }
  std::printf("%zu corners within a 6-pitch disc, %d within 1 px, %d triangulated\n",
              r.corners.size(), within, stereo);
  // The disc of 6 pitches holds about π 6² ≈ 113 squares.
  EXPECT_GE(r.corners.size(), 100u);
  // The right image is anchored too, through the depth at the anchor's pixel: the corners are
  // triangulated.
  EXPECT_GT(stereo, 0.9 * r.corners.size());

  // An anchor off every intersection (a square's middle) or off the grid is refused.
  overrides.anchor->px =
      0.5 * (s.px_left[13 + s.grid.num_u * 9] + s.px_left[14 + s.grid.num_u * 10]);
  options.overrides = overrides;
  try {
    MeasureCapture(cap, s.grid, s.right, &s.calib, options);
    ADD_FAILURE() << "an anchor in a square's middle was taken";
  } catch (const FailureError& e) {
    EXPECT_NE(std::string(e.what()).find("from the nearest detected intersection"),
              std::string::npos)
        << e.what();
  }
  overrides.anchor->px = Vector2d(std::round(at.x()), std::round(at.y()));
  overrides.anchor->ij = Eigen::Vector2i(19, 9);  // puts the part beyond the grid's i 0..19
  options.overrides = overrides;
  try {
    MeasureCapture(cap, s.grid, s.right, &s.calib, options);
    ADD_FAILURE() << "an anchor putting the grid beyond its border was taken";
  } catch (const FailureError& e) {
    EXPECT_NE(std::string(e.what()).find("outside the grid"), std::string::npos) << e.what();
  }
}

TEST(MeasureCapture, ClothAxesParseAndRejectBadText) {
  EXPECT_EQ(ClothAxes::Parse("up,left").ToString(), "up,left");
  EXPECT_TRUE(ClothAxes::Parse("Right,Up").IsImageFrame());
  EXPECT_EQ(ClothAxes::Parse("down,right").SeenGrid(Scene().grid).num_u, Scene().grid.num_v);
  EXPECT_THROW(ClothAxes::Parse("up,down"), InputError);     // both vertical
  EXPECT_THROW(ClothAxes::Parse("right,left"), InputError);  // both horizontal
  EXPECT_THROW(ClothAxes::Parse("up"), InputError);
  EXPECT_THROW(ClothAxes::Parse("up,sideways"), InputError);
}

class MeasureCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::TempDir();
    const auto& s = Scene();
    WriteCap(dir_ / "cap.h5", CaptureOf(s));
    capture::WriteCalibrationYaml(dir_ / "calib.yaml", s.calib);
    cv::imwrite((dir_ / "right.png").string(), s.right);
  }
  static void WriteCap(const std::filesystem::path& path, const capture::Capture& c) {
    auto file = datasets::H5File::Create(path);
    datasets::WriteCapture(file, c);
    file.Commit();
  }
  std::filesystem::path dir_;
};

TEST_F(MeasureCli, WritesMeshCsvOverlayAndHeightfield) {
  const auto& s = Scene();
  const auto res = testing::RunDrapelab(
      "measure --capture " + (dir_ / "cap.h5").string() +
      " --grid 21x25 --pitch-mm 20 --grid-origin-mm 10,10 --out " + (dir_ / "mesh.h5").string() +
      " --csv " + (dir_ / "corners.csv").string() + " --overlay " +
      (dir_ / "overlay.png").string() + " --right " + (dir_ / "right.png").string() + " --calib " +
      (dir_ / "calib.yaml").string() + " --heightfield " + (dir_ / "heightfield.ply").string() +
      " --store-uv --debug-dir " + (dir_ / "debug").string());
  ASSERT_EQ(res.exit_code, 0) << res.output;
  const ClothMesh mesh = datasets::ReadMeshFile(dir_ / "mesh.h5");
  EXPECT_EQ(mesh.num_vertices(), 21 * 25);
  double sum2 = 0;
  int n = 0;
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    if (!mesh.valid(k)) continue;
    sum2 += (mesh.xyz.row(k).transpose() - s.xyz[k]).squaredNorm();
    ++n;
    EXPECT_NEAR(mesh.uv(k, 0), 0.01 + 0.02 * mesh.ij(k, 0), 1e-9);
  }
  EXPECT_GE(n, 0.98 * 525);
  EXPECT_LE(std::sqrt(sum2 / n), 1.5e-3);
  std::ifstream csv(dir_ / "corners.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header, "i,j,u_m,v_m,px,py,x_m,y_m,z_m");
  int rows = 0;
  for (std::string line; std::getline(csv, line);) ++rows;
  EXPECT_EQ(rows, n);
  EXPECT_FALSE(cv::imread((dir_ / "overlay.png").string()).empty());
  EXPECT_GT(std::filesystem::file_size(dir_ / "heightfield.ply"), 100000u);
  // The debug folder: each stage's image, and the intersections without a corner, each once,
  // none of them a corner of the CSV.
  EXPECT_FALSE(cv::imread((dir_ / "debug" / "corners.png").string()).empty());
  std::ifstream not_placed(dir_ / "debug" / "not_placed.csv");
  std::getline(not_placed, header);
  EXPECT_EQ(header, "i,j,px,py,reason,description");
  int missing = 0;
  for (std::string line; std::getline(not_placed, line);) {
    ++missing;
    EXPECT_NE(line.find(",\""), std::string::npos) << line;
  }
  const size_t reported = res.output.find("left not placed: ");
  if (missing > 0) {
    EXPECT_NE(reported, std::string::npos) << res.output;
  } else {
    EXPECT_EQ(reported, std::string::npos) << res.output;
  }
  const size_t left = res.output.find("left: ");
  ASSERT_NE(left, std::string::npos) << res.output;
  EXPECT_EQ(std::stoi(res.output.substr(left + 6)) + missing, 21 * 25) << res.output;
  const auto cap = datasets::H5File::OpenRead(dir_ / "cap.h5");
  EXPECT_TRUE(cap.Exists("/capture/uv/u"));
  EXPECT_TRUE(cap.Exists("/capture/color"));
}

// --no-template-fit: the same corners, with the border corners where the line fits put them (the
// template fit moves them by at most 0.5 px) and those inside where they were.
TEST_F(MeasureCli, NoTemplateFitLeavesTheBorderCornersToTheLineFits) {
  auto run = [&](const std::string& name, const std::string& extra) {
    const auto res = testing::RunDrapelab(
        "measure --capture " + (dir_ / "cap.h5").string() + " --grid 21x25 --pitch-mm 20 --calib " +
        (dir_ / "calib.yaml").string() + " --out " + (dir_ / (name + ".h5")).string() + " --csv " +
        (dir_ / (name + ".csv")).string() + extra);
    EXPECT_EQ(res.exit_code, 0) << res.output;
    std::map<std::pair<int, int>, Vector2d> px;
    std::ifstream csv(dir_ / (name + ".csv"));
    std::string line;
    std::getline(csv, line);
    while (std::getline(csv, line)) {
      std::vector<std::string> f;
      std::stringstream ss(line);
      for (std::string cell; std::getline(ss, cell, ',');) f.push_back(cell);
      px[{std::stoi(f[0]), std::stoi(f[1])}] = Vector2d(std::stod(f[4]), std::stod(f[5]));
    }
    return px;
  };
  const auto with = run("with", "");
  const auto without = run("without", " --no-template-fit");
  ASSERT_EQ(with.size(), without.size());
  int moved = 0;
  for (const auto& [ij, p] : with) {
    const auto it = without.find(ij);
    ASSERT_NE(it, without.end()) << ij.first << "," << ij.second;
    const double shift = (it->second - p).norm();
    const bool border = ij.first == 0 || ij.second == 0 || ij.first == 20 || ij.second == 24;
    if (!border) {
      EXPECT_LT(shift, 1e-6) << ij.first << "," << ij.second;
    }
    EXPECT_LE(shift, 0.5 + 1e-6) << ij.first << "," << ij.second;
    moved += border && shift > 1e-6;
  }
  EXPECT_GT(moved, 0);
}

// A mistyped later output used to be found only after the measurement, with mesh.h5 and
// corners.csv already written: every output is now checked before the work.
TEST_F(MeasureCli, AnUnwritableOutputStopsItBeforeAnythingIsWritten) {
  const std::string common =
      "measure --capture " + (dir_ / "cap.h5").string() + " --grid 21x25 --pitch-mm 20 --calib " +
      (dir_ / "calib.yaml").string() + " --out " + (dir_ / "mesh.h5").string() + " --csv " +
      (dir_ / "corners.csv").string();
  auto res = testing::RunDrapelab(common + " --overlay " + (dir_ / "no_such" / "o.png").string());
  EXPECT_EQ(res.exit_code, 2) << res.output;
  EXPECT_NE(res.output.find("--overlay output folder"), std::string::npos) << res.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "mesh.h5"));
  EXPECT_FALSE(std::filesystem::exists(dir_ / "corners.csv"));
  // A debug folder under a file: an input error naming it (was an internal error, exit 1).
  std::ofstream(dir_ / "a_file") << "x";
  res = testing::RunDrapelab(common + " --debug-dir " + (dir_ / "a_file" / "debug").string());
  EXPECT_EQ(res.exit_code, 2) << res.output;
  EXPECT_NE(res.output.find("--debug-dir cannot be created"), std::string::npos) << res.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "mesh.h5"));
  // A heightfield format it cannot write: known from the name, before the work.
  res = testing::RunDrapelab(common + " --heightfield " + (dir_ / "h.xyz").string());
  EXPECT_EQ(res.exit_code, 2) << res.output;
  EXPECT_NE(res.output.find("must end in .ply or .obj"), std::string::npos) << res.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "mesh.h5"));
  // A heightfield step below one pixel: it used to be found writing the heightfield, after
  // mesh.h5 and corners.csv, and without naming the option.
  res = testing::RunDrapelab(common + " --heightfield " + (dir_ / "h.ply").string() +
                             " --heightfield-step-px 0");
  EXPECT_EQ(res.exit_code, 2) << res.output;
  EXPECT_NE(res.output.find("--heightfield-step-px"), std::string::npos) << res.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "mesh.h5"));
  EXPECT_FALSE(std::filesystem::exists(dir_ / "corners.csv"));
  EXPECT_FALSE(std::filesystem::exists(dir_ / "h.ply"));
  // A step as large as the image: it wrote a heightfield of no vertex and exited 0.
  res = testing::RunDrapelab(common + " --heightfield " + (dir_ / "h.ply").string() +
                             " --heightfield-step-px 100000");
  EXPECT_EQ(res.exit_code, 2) << res.output;
  EXPECT_NE(res.output.find("--heightfield-step-px: 100000 px leaves no mesh"), std::string::npos)
      << res.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "mesh.h5"));
  EXPECT_FALSE(std::filesystem::exists(dir_ / "h.ply"));
  // A folder where no file can be created though access() allows it (/proc, for root): the
  // overlay used to fail after mesh.h5 and corners.csv were written.
  if (std::filesystem::exists("/proc/self")) {
    res = testing::RunDrapelab(common + " --overlay /proc/o.png");
    EXPECT_EQ(res.exit_code, 2) << res.output;
    EXPECT_NE(res.output.find("--overlay output folder '/proc' is not writable"), std::string::npos)
        << res.output;
    EXPECT_FALSE(std::filesystem::exists(dir_ / "mesh.h5"));
    EXPECT_FALSE(std::filesystem::exists(dir_ / "corners.csv"));
  }
}

// A right image of another size than the calibration's: it found no grid, the mesh came from the
// depth map alone and the command exited 0.
TEST_F(MeasureCli, ARightImageOfAnotherSizeIsRefused) {
  const auto& s = Scene();
  cv::Mat small;
  cv::resize(s.right, small, cv::Size(s.right.cols / 2, s.right.rows / 2));
  cv::imwrite((dir_ / "small_right.png").string(), small);
  const auto res = testing::RunDrapelab(
      "measure --capture " + (dir_ / "cap.h5").string() + " --grid 21x25 --pitch-mm 20 --calib " +
      (dir_ / "calib.yaml").string() + " --right " + (dir_ / "small_right.png").string() +
      " --out " + (dir_ / "mesh.h5").string());
  EXPECT_EQ(res.exit_code, 2) << res.output;
  EXPECT_NE(res.output.find("small_right.png: --right image is"), std::string::npos) << res.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "mesh.h5"));
}

TEST_F(MeasureCli, ImplausiblePitchesAreRefused) {
  for (const std::string pitches : {"--pitch-mm 20 --pitch-v-mm -2", "--pitch-mm 2e6",
                                    "--pitch-mm 0", "--pitch-mm 20 --pitch-v-mm nan"}) {
    const auto res =
        testing::RunDrapelab("measure --capture " + (dir_ / "cap.h5").string() + " --grid 21x25 " +
                             pitches + " --out " + (dir_ / "p.h5").string());
    EXPECT_EQ(res.exit_code, 2) << pitches << ": " << res.output;
    EXPECT_NE(res.output.find("expected a grid pitch in (0, 1000] mm"), std::string::npos)
        << res.output;
  }
  EXPECT_FALSE(std::filesystem::exists(dir_ / "p.h5"));
}

// A pitch given in the wrong unit or for another print scales the whole mesh and the fit's
// stiffness with it; the 3D neighbour distances tell.
TEST_F(MeasureCli, APitchTheCornersDoNotShowIsWarnedAbout) {
  auto run = [&](const std::string& pitch) {
    return testing::RunDrapelab(
        "measure --capture " + (dir_ / "cap.h5").string() + " --grid 21x25 " + pitch + " --out " +
        (dir_ / "scaled.h5").string() + " --right " + (dir_ / "right.png").string() + " --calib " +
        (dir_ / "calib.yaml").string());
  };
  const auto right = run("--pitch-mm 20");
  ASSERT_EQ(right.exit_code, 0) << right.output;
  EXPECT_EQ(right.output.find("warning"), std::string::npos) << right.output;
  EXPECT_NE(right.output.find("scale: neighbours 1."), std::string::npos) << right.output;
  for (const std::string pitch : {"--pitch-mm 200", "--pitch-mm 25.4"}) {
    const auto wrong = run(pitch);
    EXPECT_EQ(wrong.exit_code, 0) << wrong.output;  // a warning: the mesh is still written
    EXPECT_NE(wrong.output.find("warning: the measured corners lie"), std::string::npos)
        << pitch << ": " << wrong.output;
    EXPECT_NE(wrong.output.find("--pitch-mm"), std::string::npos) << wrong.output;
  }
  // Ten times too small: every lattice step is cut in 3D and no grid is found; the message says
  // how far apart the squares are (it said only "no square has four neighbouring squares").
  std::filesystem::remove(dir_ / "scaled.h5");
  const auto tiny = run("--pitch-mm 2");
  EXPECT_EQ(tiny.exit_code, 1) << tiny.output;
  EXPECT_NE(tiny.output.find("the grid's pitch is 2 mm (check --pitch-mm"), std::string::npos)
      << tiny.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "scaled.h5"));
}

// A --grid larger than the print: both printed borders are seen along each axis it overstates,
// fewer squares apart than it has. Warned about, naming the axis and the counts (it used to
// label from the low side in silence); the right --grid is not.
TEST_F(MeasureCli, AGridLargerThanThePrintIsWarnedAbout) {
  auto run = [&](const std::string& grid) {
    return testing::RunDrapelab("measure --capture " + (dir_ / "cap.h5").string() + " --grid " +
                                grid + " --pitch-mm 20 --calib " + (dir_ / "calib.yaml").string() +
                                " --out " + (dir_ / "g.h5").string());
  };
  const auto right = run("21x25");
  ASSERT_EQ(right.exit_code, 0) << right.output;
  EXPECT_EQ(right.output.find("look like the grid's border"), std::string::npos) << right.output;
  const auto wider = run("23x25");
  ASSERT_EQ(wider.exit_code, 0) << wider.output;
  EXPECT_NE(wider.output.find("warning: the outer grid lines on the left and right of the image "
                              "both look like the grid's border, but they are 20 squares apart "
                              "and the grid has 22"),
            std::string::npos)
      << wider.output;
  EXPECT_EQ(wider.output.find("at the bottom and top"), std::string::npos) << wider.output;
  const auto taller = run("21x27");
  EXPECT_NE(taller.output.find("at the bottom and top of the image both look like the grid's "
                               "border, but they are 24 squares apart and the grid has 26"),
            std::string::npos)
      << taller.output;
}

// A capture whose depth range missed the cloth has depth far off (the printed grid matched one or
// more periods off) and a mask that misses most of the grid: measure cannot find the grid, and its
// message points at the capture's --depth-range.
TEST_F(MeasureCli, AGridLostToTheCapturesDepthOrMaskPointsAtItsDepthRange) {
  const auto& s = Scene();
  capture::Capture far = CaptureOf(s);
  far.depth *= 3.0;  // 3 m for 1 m: every 20 mm step is 60 mm long in 3D
  WriteCap(dir_ / "far.h5", far);
  const auto res_far = testing::RunDrapelab(
      "measure --capture " + (dir_ / "far.h5").string() + " --grid 21x25 --pitch-mm 20 --calib " +
      (dir_ / "calib.yaml").string() + " --out " + (dir_ / "far_mesh.h5").string());
  EXPECT_EQ(res_far.exit_code, 1) << res_far.output;
  EXPECT_NE(res_far.output.find("neighbour steps were cut"), std::string::npos) << res_far.output;
  EXPECT_NE(res_far.output.find("a --depth-range that misses the cloth"), std::string::npos)
      << res_far.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "far_mesh.h5"));
  // The mask keeps a band of two columns of squares only.
  capture::Capture narrow = CaptureOf(s);
  const int u = s.grid.num_u, mid = u * (s.grid.num_v / 2);
  const int x0 = static_cast<int>(s.px_left[mid + 9].x()),
            x1 = static_cast<int>(s.px_left[mid + 11].x());
  narrow.mask.colRange(0, x0).setTo(0);
  narrow.mask.colRange(x1, narrow.mask.cols).setTo(0);
  WriteCap(dir_ / "narrow.h5", narrow);
  const auto res_narrow =
      testing::RunDrapelab("measure --capture " + (dir_ / "narrow.h5").string() +
                           " --grid 21x25 --pitch-mm 20 --calib " + (dir_ / "calib.yaml").string() +
                           " --out " + (dir_ / "narrow_mesh.h5").string());
  EXPECT_EQ(res_narrow.exit_code, 1) << res_narrow.output;
  EXPECT_NE(res_narrow.output.find("most squares lie off the cloth mask (check the capture's "
                                   "--depth-range"),
            std::string::npos)
      << res_narrow.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "narrow_mesh.h5"));
}

TEST_F(MeasureCli, BadInputExitsWithWhatWasFound) {
  const auto& s = Scene();
  // An image without a grid: exit 1, nothing written.
  testing::SyntheticGridOptions o;
  o.draw_grid = false;
  const auto blank = testing::RenderSyntheticGrid(o);
  WriteCap(dir_ / "blank.h5", CaptureOf(blank));
  auto res = testing::RunDrapelab(
      "measure --capture " + (dir_ / "blank.h5").string() + " --grid 21x25 --pitch-mm 20 --calib " +
      (dir_ / "calib.yaml").string() + " --out " + (dir_ / "m1.h5").string());
  EXPECT_EQ(res.exit_code, 1) << res.output;
  EXPECT_NE(res.output.find("squares"), std::string::npos) << res.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "m1.h5"));
  // The wrong grid size.
  res = testing::RunDrapelab(
      "measure --capture " + (dir_ / "cap.h5").string() + " --grid 11x13 --pitch-mm 20 --calib " +
      (dir_ / "calib.yaml").string() + " --out " + (dir_ / "m2.h5").string());
  EXPECT_EQ(res.exit_code, 1) << res.output;
  EXPECT_NE(res.output.find("wrong grid size"), std::string::npos) << res.output;
  // An empty mask.
  capture::Capture empty = CaptureOf(s);
  empty.mask = cv::Mat(s.mask.size(), CV_8U, cv::Scalar(0));
  WriteCap(dir_ / "empty.h5", empty);
  res = testing::RunDrapelab(
      "measure --capture " + (dir_ / "empty.h5").string() + " --grid 21x25 --pitch-mm 20 --calib " +
      (dir_ / "calib.yaml").string() + " --out " + (dir_ / "m3.h5").string());
  EXPECT_EQ(res.exit_code, 1) << res.output;
  EXPECT_NE(res.output.find("mask is empty"), std::string::npos) << res.output;
  // Missing file / bad grid text: exit 2.
  res = testing::RunDrapelab("measure --capture " + (dir_ / "nope.h5").string() +
                             " --grid 21x25 --pitch-mm 20 --out " + (dir_ / "m4.h5").string());
  EXPECT_EQ(res.exit_code, 2) << res.output;
  res = testing::RunDrapelab(
      "measure --capture " + (dir_ / "cap.h5").string() + " --grid 21by25 --pitch-mm 20 --calib " +
      (dir_ / "calib.yaml").string() + " --out " + (dir_ / "m5.h5").string());
  EXPECT_EQ(res.exit_code, 2) << res.output;
  res =
      testing::RunDrapelab("measure --capture " + (dir_ / "cap.h5").string() +
                           " --grid 21x25 --pitch-mm 20 --cloth-axes up,down --calib " +
                           (dir_ / "calib.yaml").string() + " --out " + (dir_ / "m6.h5").string());
  EXPECT_EQ(res.exit_code, 2) << res.output;
  EXPECT_NE(res.output.find("--cloth-axes"), std::string::npos) << res.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "m6.h5"));
}

}  // namespace
}  // namespace drapelab::measure

namespace drapelab::measure {
namespace {

// Depth maps (metres) around pixel (32, 32) for the occlusion test MeasureCapture drops corners by.
cv::Mat DepthMap(const std::function<double(int x, int y)>& z_m) {
  cv::Mat depth(64, 64, CV_32FC1);
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x) depth.at<float>(y, x) = static_cast<float>(z_m(x, y));
  return depth;
}

TEST(MeasureOverlay, RingsTheRejectedIntersectionsInMagenta) {
  // The mask cut midway between columns 6 and 7 in the middle row: the intersections of the
  // first column inside have squares on one side and are dropped, where they were found.
  const auto& s = Scene();
  const int u = s.grid.num_u, mid = u * (s.grid.num_v / 2);
  const int x_cut = static_cast<int>(0.5 * (s.px_left[mid + 6].x() + s.px_left[mid + 7].x()));
  cv::Mat mask = s.mask.clone();
  mask.colRange(0, x_cut).setTo(0);
  MeasureResult r;
  r.left = DetectGrid(s.left, mask, s.grid);
  const cv::Mat out = DrawOverlay(s.left, r);
  int rejected = 0, ringed = 0;
  for (const auto& n : r.left.not_placed) {
    if (!n.px.allFinite()) continue;
    ++rejected;
    // On the ring (radius 6 px) to the left of the intersection, away from its label.
    bool magenta = false;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int x = static_cast<int>(std::lround(n.px.x())) - 6 + dx;
        const int y = static_cast<int>(std::lround(n.px.y())) + dy;
        if (x < 0 || y < 0 || x >= out.cols || y >= out.rows) continue;
        const cv::Vec3b c = out.at<cv::Vec3b>(y, x);
        magenta = magenta || (c[0] > 180 && c[1] < 100 && c[2] > 180);
      }
    ringed += magenta;
  }
  std::cout << rejected << " rejected intersections, " << ringed << " ringed\n";
  EXPECT_GE(rejected, 10);
  EXPECT_EQ(ringed, rejected);
}

TEST(OcclusionEdge, AnOccludingStepIsAnEdgeASteepContinuousFoldIsNot) {
  const MeasureOptions o;
  const Vector2d px(32, 32);
  // A tilted plane: 1 mm per pixel.
  EXPECT_FALSE(AtOcclusionEdge(DepthMap([](int x, int) { return 1.0 + 0.001 * x; }), px, o));
  // Another part of the cloth 3 cm in front, from column 34 on.
  EXPECT_TRUE(AtOcclusionEdge(DepthMap([](int x, int) { return x < 34 ? 1.0 : 0.97; }), px, o));
  // A fold seen nearly edge-on: flat, then turning away at 6 mm per pixel (off any plane by more
  // than 4 mm, but continuous).
  EXPECT_FALSE(AtOcclusionEdge(
      DepthMap([](int x, int) { return 1.0 + 0.006 * std::max(0, x - 30); }), px, o));
  // ... and the same fold with its far part hidden behind a nearer layer 2 cm in front.
  EXPECT_TRUE(AtOcclusionEdge(
      DepthMap([](int x, int) { return x < 35 ? 1.0 + 0.006 * std::max(0, x - 30) : 0.98; }), px,
      o));
  // Holes (unknown depth) on a plane are not an edge.
  EXPECT_FALSE(AtOcclusionEdge(DepthMap([](int x, int y) {
                                 return (x + y) % 7 == 0 ? std::numeric_limits<double>::quiet_NaN()
                                                         : 1.0 + 0.001 * y;
                               }),
                               px, o));
  // Disabled.
  MeasureOptions off;
  off.occlusion_depth_step_m = 0;
  EXPECT_FALSE(AtOcclusionEdge(DepthMap([](int x, int) { return x < 34 ? 1.0 : 0.97; }), px, off));
  // Wrong type.
  EXPECT_THROW(AtOcclusionEdge(cv::Mat(8, 8, CV_8UC1, cv::Scalar(1)), px, o), InputError);
}

// MeasureOptions::max_link_to_median_ratio: a 9 × 9 grid at a 20 mm pitch, draped over a
// cylinder (links shortened by nothing: the chord of a 20 mm arc on a 5 cm radius is 0.9967 of
// it), with one corner placed on its neighbour's crossing, as a label one line off is.
TEST(NeighbourCheck, DropsTheCornerOneLineOffAndNothingElse) {
  const double pitch = 0.02, radius = 0.05;
  auto grid_corners = [&](double scale) {
    std::vector<Corner3d> c;
    for (int j = 0; j < 9; ++j)
      for (int i = 0; i < 9; ++i) {
        Corner3d p;
        p.i = i;
        p.j = j;
        const double a = scale * i * pitch / radius;
        p.xyz_m = Vector3d(radius * std::sin(a), scale * j * pitch, 1.0 - radius * std::cos(a));
        p.source = CornerSource::kStereo;
        c.push_back(p);
      }
    return c;
  };
  EXPECT_TRUE(CornersTooFarFromTheirNeighbours(grid_corners(1.0), pitch, pitch, 1.4).empty());
  // A wrong pitch (the cloth 30 % larger than stated) scales every link alike: nothing goes.
  EXPECT_TRUE(CornersTooFarFromTheirNeighbours(grid_corners(1.3), pitch, pitch, 1.4).empty());
  // (4,4) on (5,4)'s crossing: 2 pitches from (3,4), √2 from (4,3) and (4,5), 0 from (5,4).
  std::vector<Corner3d> shifted = grid_corners(1.0);
  shifted[4 + 9 * 4].xyz_m = shifted[5 + 9 * 4].xyz_m;
  const auto dropped = CornersTooFarFromTheirNeighbours(shifted, pitch, pitch, 1.4);
  ASSERT_EQ(dropped.size(), 1u);
  EXPECT_EQ(dropped[0], std::make_pair(4, 4));
  // A corner whose only link was to one dropped goes with it: (8,8), its neighbour (7,8) not
  // measured, is linked to (8,7) alone, and (8,7) lies on (6,7)'s crossing.
  std::vector<Corner3d> orphan = grid_corners(1.0);
  orphan.erase(orphan.begin() + (7 + 9 * 8));  // (7,8): (8,8) keeps (8,7) as its only link
  for (Corner3d& c : orphan)
    if (c.i == 8 && c.j == 7) c.xyz_m = orphan[6 + 9 * 7].xyz_m;  // (8,7) on (6,7)'s crossing
  const auto with_orphan = CornersTooFarFromTheirNeighbours(orphan, pitch, pitch, 1.4);
  EXPECT_NE(std::find(with_orphan.begin(), with_orphan.end(), std::make_pair(8, 7)),
            with_orphan.end());
  EXPECT_NE(std::find(with_orphan.begin(), with_orphan.end(), std::make_pair(8, 8)),
            with_orphan.end());
  EXPECT_EQ(with_orphan.size(), 2u);
  // A corner without 3D is not judged, and does not judge its neighbours.
  std::vector<Corner3d> no_3d = shifted;
  no_3d[4 + 9 * 4].source = CornerSource::kNone;
  EXPECT_TRUE(CornersTooFarFromTheirNeighbours(no_3d, pitch, pitch, 1.4).empty());
  // Off (≤ 0).
  EXPECT_TRUE(CornersTooFarFromTheirNeighbours(shifted, pitch, pitch, 0).empty());
  MeasureOptions bad;
  bad.max_link_to_median_ratio = 0.9;
  EXPECT_THROW(bad.Check(), InputError);
}

// A row of corners (i, 2) at x = 12, 22, 32 px; the last one, (2,2), placed one-sided by the
// template fit (its squares on the left only).
std::vector<Corner> RowEndingOneSided() {
  std::vector<Corner> corners(3);
  for (int k = 0; k < 3; ++k) {
    corners[k].i = k;
    corners[k].j = 2;
    corners[k].px = Vector2d(12 + 10 * k, 32);
  }
  corners[2].one_sided = true;
  return corners;
}

TEST(SurfaceTest, KeepsAOneSidedCornerOnlyWhereItsCrossingLiesOnItsOwnSurface) {
  // The row on a plane tilted 1 mm per pixel, an occluder 3 cm in front from column `x_occ` on.
  const MeasureOptions o;  // one_sided_clear_px 0, flap_edge_clear_px 2
  std::vector<Corner> corners = RowEndingOneSided();
  auto depth_with_occluder_from = [](int x_occ) {
    return DepthMap([=](int x, int) { return x < x_occ ? 1.0 + 0.001 * x : 0.97; });
  };
  auto kept = [&](const std::vector<Corner>& c, const cv::Mat& depth, const MeasureOptions& opt) {
    const std::vector<Corner> out = KeepMarkedCornersOnTheirSurface(c, depth, opt);
    return std::any_of(out.begin(), out.end(), [](const Corner& q) { return q.i == 2; });
  };
  // No occluder; and an occluder 2 px beyond the crossing (bundled corner_fold's (9,1): the flap's
  // edge 2 px to its side): kept.
  EXPECT_TRUE(kept(corners, depth_with_occluder_from(1000), o));
  EXPECT_TRUE(kept(corners, depth_with_occluder_from(34), o));
  // The crossing on the occluder's outline, as a hidden intersection's fit lands: dropped.
  EXPECT_FALSE(kept(corners, depth_with_occluder_from(32), o));
  // Asked clear for 2 px beyond the crossing, the edge 2 px away drops it.
  MeasureOptions wide = o;
  wide.one_sided_clear_px = 2;
  EXPECT_FALSE(kept(corners, depth_with_occluder_from(34), wide));
  // The same corner unmarked is not this test's business; without a depth map a marked one goes;
  // without its two inward neighbours there is no surface to hold it to.
  std::vector<Corner> plain = corners;
  plain[2].one_sided = false;
  EXPECT_TRUE(kept(plain, depth_with_occluder_from(32), o));
  EXPECT_FALSE(kept(corners, cv::Mat(), o));
  EXPECT_FALSE(kept({corners[1], corners[2]}, depth_with_occluder_from(1000), o));
  // Both kinds of marked corner are no reference for the others: (2,2) with a marked (1,2).
  std::vector<Corner> marked_in = corners;
  marked_in[1].beside_flap_edge = true;
  EXPECT_FALSE(kept(marked_in, depth_with_occluder_from(1000), o));
  MeasureOptions bad;
  bad.one_sided_clear_px = -1;
  EXPECT_THROW(bad.Check(), InputError);
}

TEST(SurfaceTest, KeepsAOneSidedCornerAtTheClothsOwnSilhouette) {
  // The row of the test above, on a sheet that bends away from the camera beyond x = 22 px (12 mm
  // behind the straight extrapolation at the crossing, x = 32) and ends at x = 33: the background
  // beyond has no depth. Nothing lies in front of the crossing, so it cannot be hidden.
  const MeasureOptions o;
  std::vector<Corner> corners = RowEndingOneSided();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto bent = [=](int x) { return 1.0 + 0.001 * x + (x > 22 ? 0.00012 * (x - 22) * (x - 22) : 0); };
  auto kept = [&](const cv::Mat& depth, const MeasureOptions& opt) {
    const std::vector<Corner> out = KeepMarkedCornersOnTheirSurface(corners, depth, opt);
    return std::any_of(out.begin(), out.end(), [](const Corner& q) { return q.i == 2; });
  };
  const cv::Mat silhouette = DepthMap([&](int x, int) { return x <= 32 ? bent(x) : nan; });
  EXPECT_TRUE(kept(silhouette, o));
  MeasureOptions off = o;
  off.silhouette_off_cloth_fraction = 0;
  EXPECT_FALSE(kept(silhouette, off));
  // The same bend with the sheet going on beyond (no background): the extrapolation decides.
  EXPECT_FALSE(kept(DepthMap([&](int x, int) { return bent(x); }), o));
  // Another part of the cloth 3 cm in front from 4 px before the crossing on, as a flap over a
  // hidden intersection at the sheet's edge (fold_over reach34cm's (4,0)): the depth steps on the
  // way from the neighbour, and it is dropped. Beside the crossing only (bundled corner_fold's
  // (9,0), the crease's roll 3 px to its side), it cannot hide it: kept.
  EXPECT_FALSE(kept(
      DepthMap([&](int x, int) { return x > 32    ? nan
                                        : x >= 28 ? bent(x) - 0.03
                                                  : bent(x); }), o));
  EXPECT_TRUE(kept(DepthMap([&](int x, int y) {
                     return x > 32 ? nan : y <= 29 && x >= 26 ? bent(x) - 0.03 : bent(x);
                   }),
                   o));
  MeasureOptions bad;
  bad.silhouette_off_cloth_fraction = 2;
  EXPECT_THROW(bad.Check(), InputError);
}

// A rig for the right-to-left transfer: 640×480, f = 1250 px, 12 cm baseline; toed in by 3° with
// some distortion, or rectified (R = I, no distortion) where the test reasons in disparities.
StereoCalibration TransferRig(bool rectified) {
  StereoCalibration c;
  c.image_width = 640;
  c.image_height = 480;
  c.left.K << 1250, 0, 320, 0, 1250, 240, 0, 0, 1;
  c.right.K = c.left.K;
  if (!rectified) {
    c.left.distortion << -0.05, 0.01, 0, 0, 0;
    c.right.distortion << -0.04, 0.01, 0, 0, 0;
    c.R = Eigen::AngleAxisd(-3.0 * M_PI / 180, Vector3d::UnitY()).toRotationMatrix();
  }
  c.T = Vector3d(-0.12, 0, 0);
  return c;
}

// The left depth map (metres along the optical axis) of a surface given as the depth along each
// left pixel's undistorted ray (x, y, 1).
cv::Mat LeftDepthOf(const StereoCalibration& c,
                    const std::function<double(const Vector3d& ray, int x, int y)>& z_of) {
  cv::Mat depth(c.image_height, c.image_width, CV_32FC1);
  std::vector<cv::Point2d> px, n;
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x) px.emplace_back(x, y);
  cv::Mat K(3, 3, CV_64F), D(1, 5, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int q = 0; q < 3; ++q) K.at<double>(r, q) = c.left.K(r, q);
  for (int k = 0; k < 5; ++k) D.at<double>(0, k) = c.left.distortion(k);
  cv::undistortPoints(px, n, K, D);
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x) {
      const cv::Point2d& q = n[size_t(y) * depth.cols + x];
      depth.at<float>(y, x) = static_cast<float>(z_of(Vector3d(q.x, q.y, 1), x, y));
    }
  return depth;
}

TEST(RightCornerTransfer, LandsWhereTheRightRayMeetsAnObliqueSurface) {
  // A plane the left camera sees at 70° from its normal (the right one at 63°): the cloth of a
  // fold turning away from the left camera.
  const StereoCalibration c = TransferRig(false);
  const double a = 70 * M_PI / 180;
  const Vector3d p0(0, 0, 1), normal(std::sin(a), 0, -std::cos(a));
  const Vector3d along(std::cos(a), 0, std::sin(a)), up = Vector3d::UnitY();
  const cv::Mat depth = LeftDepthOf(
      c, [&](const Vector3d& ray, int, int) { return normal.dot(p0) / normal.dot(ray); });
  double max_px = 0, max_mm = 0;
  int n = 0;
  for (double s = -0.04; s <= 0.04; s += 0.01)
    for (double r = -0.08; r <= 0.08; r += 0.04) {
      const Vector3d X = p0 + s * along + r * up;
      Vector2d pl, pr;
      ASSERT_TRUE(ProjectPoint(c.left, X, &pl));
      ASSERT_TRUE(ProjectPoint(c.right, c.R * X + c.T, &pr));
      if (pl.x() < 2 || pl.y() < 2 || pl.x() > 637 || pl.y() > 477) continue;
      Vector3d xyz;
      Vector2d q;
      ASSERT_TRUE(TransferRightCornerToLeft(depth, c, pr, MeasureOptions(), &xyz, &q))
          << "at s = " << s << ", r = " << r;
      max_px = std::max(max_px, (q - pl).norm());
      max_mm = std::max(max_mm, (xyz - X).norm() * 1e3);
      ++n;
    }
  // Only the depth map's bilinear interpolation (depth is not linear in pixels on a plane) and
  // its float precision stand between the transfer and the truth.
  std::cout << n << " points: max " << max_px << " px, " << max_mm << " mm\n";
  EXPECT_GE(n, 30);
  EXPECT_LT(max_px, 0.01);
  EXPECT_LT(max_mm, 0.05);
}

TEST(RightCornerTransfer, PassesBehindAnOccluderAndFindsNothingWhereTheLeftIsHidden) {
  // Rectified: a point at 1 m is 150 px of disparity; the right ray through it, seen from the
  // left, runs along the row from large disparities (near) to small ones (far).
  const StereoCalibration c = TransferRig(true);
  const Vector3d X = 1.0 * c.left.K.inverse() * Vector3d(250, 240, 1);
  Vector2d pr;
  ASSERT_TRUE(ProjectPoint(c.right, c.R * X + c.T, &pr));
  EXPECT_NEAR(pr.x(), 100, 1e-9);
  // A layer 0.8 m away covers left columns 262–278, where the ray is 0.84–0.93 m away: behind
  // the layer, so the ray "crosses" the depth map at the layer's edges, which are jumps.
  const cv::Mat strip =
      LeftDepthOf(c, [](const Vector3d&, int x, int) { return x >= 262 && x <= 278 ? 0.8 : 1.0; });
  Vector3d xyz;
  Vector2d q;
  ASSERT_TRUE(TransferRightCornerToLeft(strip, c, pr, MeasureOptions(), &xyz, &q));
  EXPECT_NEAR(q.x(), 250, 1e-3);
  EXPECT_NEAR(q.y(), 240, 1e-3);
  EXPECT_NEAR((xyz - X).norm(), 0, 1e-5);
  // Without the jump test (occlusion tests disabled) the layer's near edge is taken for the
  // surface.
  MeasureOptions no_jump_test;
  no_jump_test.occlusion_depth_step_m = 0;
  ASSERT_TRUE(TransferRightCornerToLeft(strip, c, pr, no_jump_test, &xyz, &q));
  EXPECT_NEAR(q.x(), 278.5, 0.5);
  // The same layer over columns 242–258 hides the point from the left camera: no surface there.
  const cv::Mat hidden =
      LeftDepthOf(c, [](const Vector3d&, int x, int) { return x >= 242 && x <= 258 ? 0.8 : 1.0; });
  EXPECT_FALSE(TransferRightCornerToLeft(hidden, c, pr, MeasureOptions(), &xyz, &q));
  // Nothing to meet: no depth map, or no valid depth.
  EXPECT_FALSE(TransferRightCornerToLeft(cv::Mat(), c, pr, MeasureOptions(), &xyz, &q));
  EXPECT_FALSE(TransferRightCornerToLeft(
      cv::Mat(480, 640, CV_32FC1, cv::Scalar(std::numeric_limits<float>::quiet_NaN())), c, pr,
      MeasureOptions(), &xyz, &q));
  EXPECT_THROW(TransferRightCornerToLeft(cv::Mat(480, 640, CV_8UC1, cv::Scalar(1)), c, pr,
                                         MeasureOptions(), &xyz, &q),
               InputError);
}

}  // namespace
}  // namespace drapelab::measure

namespace drapelab::measure {
namespace {

// The flap-edge options (CornerOptions::flap_edge_corners, MeasureOptions::flap_edge_*) are
// checked like the others: a bad value names itself.
TEST(FlapEdgeOptions, BadValuesAreRejectedByName) {
  auto message = [](const auto& options) {
    try {
      options.Check();
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  MeasureOptions m;
  EXPECT_EQ(message(m), "");
  m.flap_edge_clear_px = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(message(m).find("flap_edge_clear_px"), std::string::npos);
  m = MeasureOptions();
  m.flap_edge_occlusion_radius_px = 0;
  EXPECT_NE(message(m).find("flap_edge_occlusion_radius_px"), std::string::npos);
  CornerOptions c;
  EXPECT_EQ(message(c), "");
  c.flap_edge_max_disagreement_fraction = 0;
  EXPECT_NE(message(c).find("flap_edge_max_disagreement_fraction"), std::string::npos);
  c = CornerOptions();
  c.flap_edge_min_stub_darkness = 1.5;
  EXPECT_NE(message(c).find("flap_edge_min_stub_darkness"), std::string::npos);
  c = CornerOptions();
  c.flap_edge_stub_from_px = -1;
  EXPECT_NE(message(c).find("flap_edge_stub_from_px"), std::string::npos);
  c = CornerOptions();
  c.flap_edge_stub_length_px = 0;
  EXPECT_NE(message(c).find("flap_edge_stub_length_px"), std::string::npos);
}

}  // namespace
}  // namespace drapelab::measure
