#pragma once
// Issue 6 targets on a bundled scene (datasets/scenes/*.json): SynthesizeDrape (static solve +
// stereo render of the default tea towel, stripes in the margins), then MeasureCapture on the
// rendered left image with the renderer's true mask/depth, compared with the renderer's exact
// corner truth: ≥ 98 % of visible intersections found, ≥ 99.5 % of corners within 1 px, every
// label right, pixel RMS ≤ 0.3 px, 3D RMS ≤ 1.5 mm. A specimen hung turned (its u axis vertical in
// the image, seed_top_edge_weft) is measured as the grid it shows (num_v × num_u, apps/cmd_demo's
// TurnedSpecimen) and compared in that seen frame: the truth's cloth (i,j) are mapped to it.
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "datasets/synth.h"
#include "measure/measure_capture.h"
#include "sim/scene.h"
#include "testing/test_utils.h"
#include "truth_match.h"

namespace drapelab::measure::testing_scenes {

inline void ExpectIssueTargetsOnScene(const std::string& scene_name) {
  const sim::Scene scene = sim::LoadScene(
      (drapelab::testing::SourceDir() / "datasets" / "scenes" / (scene_name + ".json")).string());
  datasets::SynthOptions o;
  o.seed = 1;
  const datasets::SynthResult synth = datasets::SynthesizeDrape(scene, o);
  const auto& r = synth.render;
  const GridSpec cloth_grid = synth.pattern.grid;
  // Turned specimen: cloth u within 45° of image-up/down. Seen i runs along ±v, seen j along ±u.
  const Matrix3d& R = synth.rig.left_from_world.R;  // camera x right, y down
  const Vector3d image_right = R.transpose() * Vector3d::UnitX();
  const Vector3d image_up = -(R.transpose() * Vector3d::UnitY());
  const Vector3d u_axis = scene.placement.u_axis.normalized();
  const Vector3d v_axis = scene.placement.v_axis.normalized();
  const bool turned = std::abs(u_axis.dot(image_right)) < std::abs(v_axis.dot(image_right));
  const int sign_v = v_axis.dot(image_right) >= 0 ? 1 : -1;
  const int sign_u = u_axis.dot(image_up) >= 0 ? 1 : -1;
  GridSpec grid = cloth_grid;
  if (turned) {
    std::swap(grid.num_u, grid.num_v);
    std::swap(grid.pitch_u_m, grid.pitch_v_m);
    grid.origin_uv_m = Vector2d::Zero();
  }
  // Truth label (cloth frame) → the label the detector gives it (seen frame).
  auto seen_ij = [&](int i, int j) -> std::pair<int, int> {
    if (!turned) return {i, j};
    const int j_seen = sign_u > 0 ? i : cloth_grid.num_u - 1 - i;
    const int i_seen = sign_v > 0 ? j : cloth_grid.num_v - 1 - j;
    return {i_seen, j_seen};
  };

  capture::Capture cap;
  cap.color = r.left;
  cap.mask = r.mask_left;
  cap.depth = r.depth_left;
  // MEASURE_NO_TEMPLATE=1: without the template fit (CornerOptions::template_fit), to see what it
  // adds and what it moves.
  MeasureOptions measure_options;
  if (std::getenv("MEASURE_NO_TEMPLATE")) {
    measure_options.detection.corners.template_fit.enabled = false;
    measure_options.detection.corners.template_fit.refine_border = false;
  }
  const MeasureResult m = MeasureCapture(cap, grid, r.right, &r.calibration, measure_options);

  if (std::getenv("MEASURE_VERBOSE")) {
    std::cout << "left " << m.left.NotPlacedReport(60) << "\n";
    if (m.right) std::cout << "right " << m.right->NotPlacedReport(60) << "\n";
  }
  const auto& t = r.corners;
  int visible = 0;
  std::map<std::pair<int, int>, int> truth_of;
  for (int k = 0; k < t.size(); ++k) {
    visible += t.visible_left(k);
    truth_of[seen_ij(t.ij(k, 0), t.ij(k, 1))] = k;
  }
  int found_visible = 0, within_1px = 0, wrong_label = 0, n3d = 0;
  double sum2_px = 0, sum2_3d = 0, max_px = 0;
  for (const auto& c : m.corners) {
    double best_d = 0;
    const int best = testing_truth::NearestVisibleLeft(t, c.px_left, &best_d);
    if (best_d <= 1.0)
      ++within_1px;
    else if (std::getenv("MEASURE_VERBOSE"))
      std::cout << "  off: (" << c.i << "," << c.j << ") " << best_d << " px ("
                << ToString(c.source) << ")\n";
    if (c.source == CornerSource::kRightDepth && std::getenv("MEASURE_VERBOSE"))
      std::cout << "  seen only in the right image: (" << c.i << "," << c.j << "), " << best_d
                << " px from the nearest truth\n";
    const auto it = truth_of.find({c.i, c.j});
    ASSERT_TRUE(it != truth_of.end()) << "corner labelled outside the grid: " << c.i << "," << c.j;
    const int labelled = it->second;
    if (best != labelled) {
      ++wrong_label;
      if (std::getenv("MEASURE_VERBOSE"))
        std::cout << "  wrong label: (" << c.i << "," << c.j << ") at " << c.px_left.transpose()
                  << " is nearest to (" << t.ij(best, 0) << "," << t.ij(best, 1)
                  << ") (cloth frame), " << best_d << " px\n";
    }
    if (t.visible_left(labelled)) ++found_visible;
    const double e = (t.px_left.row(labelled).transpose() - c.px_left).norm();
    sum2_px += e * e;
    max_px = std::max(max_px, e);
    if (c.source != CornerSource::kNone) {
      sum2_3d += (t.xyz.row(labelled).transpose() - c.xyz_m).squaredNorm();
      ++n3d;
    }
  }
  // Visible intersections without a corner of their label, and the printed pitch's image width
  // across each grid line there (CornerTruth::across_px_per_m_left; axis 0: the line of constant
  // u).
  std::vector<char> missed(t.size(), 0);
  {
    std::set<std::pair<int, int>> found;
    for (const auto& c : m.corners) found.insert({c.i, c.j});
    for (int k = 0; k < t.size(); ++k)
      missed[k] = t.visible_left(k) && !found.count(seen_ij(t.ij(k, 0), t.ij(k, 1)));
  }
  auto pitch_across_px = [&](int k, int axis) {
    return t.across_px_per_m_left(k, axis) *
           (axis == 0 ? cloth_grid.pitch_u_m : cloth_grid.pitch_v_m);
  };
  if (std::getenv("MEASURE_VERBOSE")) {
    const double w_m = synth.pattern.line_width_m;
    for (int k = 0; k < t.size(); ++k)
      if (missed[k])
        std::cout << "  missing: (" << t.ij(k, 0) << "," << t.ij(k, 1) << ") (cloth frame) at "
                  << t.px_left.row(k) << " px; pitch across its lines " << pitch_across_px(k, 0)
                  << " / " << pitch_across_px(k, 1) << " px, line width "
                  << t.across_px_per_m_left(k, 0) * w_m << " / "
                  << t.across_px_per_m_left(k, 1) * w_m << " px; in the right image "
                  << t.across_px_per_m_right(k, 0) * cloth_grid.pitch_u_m << " / "
                  << t.across_px_per_m_right(k, 1) * cloth_grid.pitch_v_m << " px"
                  << (t.visible_right(k) ? "" : " (hidden there)") << [&]() -> std::string {
          if (!m.right) return "";
          for (const auto& rc : m.right->corners)
            if (std::make_pair(rc.i, rc.j) == seen_ij(t.ij(k, 0), t.ij(k, 1)))
              return "; found there, " +
                     std::to_string((rc.px - t.px_right.row(k).transpose()).norm()) +
                     " px from its truth";
          return "; not found there";
        }() << [&]() -> std::string {
          for (const auto& np : m.left.not_placed)
            if (std::make_pair(np.i, np.j) == seen_ij(t.ij(k, 0), t.ij(k, 1)))
              return std::string("; not placed: ") + ToCode(np.why) +
                     (np.px.allFinite()
                          ? ", " + std::to_string((np.px - t.px_left.row(k).transpose()).norm()) +
                                " px from its truth when dropped"
                          : "");
          return "";
        }() << "\n";
  }
  if (const char* dir = std::getenv("MEASURE_OVERLAY_DIR")) {
    // The measure overlay with every missed visible intersection ringed in magenta.
    cv::Mat overlay = DrawOverlay(cap.color, m);
    for (int k = 0; k < t.size(); ++k)
      if (missed[k])
        cv::circle(overlay, cv::Point2d(t.px_left(k, 0), t.px_left(k, 1)), 5,
                   cv::Scalar(255, 0, 255), 1, cv::LINE_AA);
    cv::imwrite((std::filesystem::path(dir) / (scene_name + "_overlay.png")).string(), overlay);
    cv::imwrite((std::filesystem::path(dir) / (scene_name + "_left.png")).string(), cap.color);
    cv::imwrite((std::filesystem::path(dir) / (scene_name + "_response.png")).string(),
                m.left.squares.response);
  }
  if (std::getenv("MEASURE_VERBOSE") && m.right) {
    // 3D error by which estimator each image used (Corner::line_fit), with the joint choice
    // (Corner3dOptions::same_estimator_in_both) and without it.
    std::map<std::pair<int, int>, const Corner*> right_of;
    for (const auto& c : m.right->corners) right_of[{c.i, c.j}] = &c;
    for (int variant : {0, 1, 2}) {
      const bool joint = variant >= 1;
      Corner3dOptions o3;
      o3.same_estimator_in_both = joint;
      if (variant < 2) o3.max_depth_roughness_m = 0;
      Corner3dSummary s3;
      const std::vector<Corner3d> c3 =
          ComputeCorners3d(m.left.corners, &m.right->corners, cap, &r.calibration, o3, &s3);
      std::map<std::string, std::pair<double, int>> by;  // sum of squares, count
      for (size_t q = 0; q < c3.size(); ++q) {
        const Corner& lc = m.left.corners[q];
        const auto rt = right_of.find({lc.i, lc.j});
        if (c3[q].source == CornerSource::kNone || rt == right_of.end()) continue;
        const bool border = !lc.px_gradient.allFinite();
        const std::string k = border ? "border"
                                     : std::string(lc.line_fit ? "L" : "G") + "/" +
                                           (rt->second->line_fit ? "L" : "G");
        const double e2 =
            (t.xyz.row(truth_of.at({lc.i, lc.j})).transpose() - c3[q].xyz_m).squaredNorm();
        if (variant == 2 && e2 > 4e-6 && std::getenv("MEASURE_VERBOSE_3D")) {
          const int tk = truth_of.at({lc.i, lc.j});
          const Vector2d el = lc.px - t.px_left.row(tk).transpose();
          const Vector2d er = rt->second->px - t.px_right.row(tk).transpose();
          std::cout << "  3D " << std::sqrt(e2) * 1e3 << " mm at (" << lc.i << "," << lc.j << ") "
                    << k << ": left err " << el.transpose() << ", right err " << er.transpose()
                    << ", disparity-x err " << (el - er).x() << "\n";
        }
        by[k].first += e2;
        by[k].second += 1;
        by["all"].first += e2;
        by["all"].second += 1;
      }
      std::cout << "  3D by estimator (left/right), same_estimator_in_both=" << joint
                << ", max_depth_roughness_m=" << o3.max_depth_roughness_m << " (stereo rejected "
                << s3.num_stereo_rejected << "):";
      for (const auto& [k, v] : by)
        std::cout << " " << k << " " << std::sqrt(v.first / v.second) * 1e3 << " mm (" << v.second
                  << ")";
      std::cout << "\n";
    }
  }
  {
    // Found / visible by foreshortening: the printed pitch's image width across the more
    // foreshortened of the two grid lines at the intersection (informational; the target counts
    // every visible intersection).
    const double edges_px[] = {0, 3, 6, 10, 1e300};
    int bin_visible[4] = {0, 0, 0, 0}, bin_found[4] = {0, 0, 0, 0};
    for (int k = 0; k < t.size(); ++k) {
      if (!t.visible_left(k)) continue;
      const double across_px = std::min(pitch_across_px(k, 0), pitch_across_px(k, 1));
      for (int b = 0; b < 4; ++b)
        if (across_px >= edges_px[b] && across_px < edges_px[b + 1]) {
          ++bin_visible[b];
          bin_found[b] += missed[k] ? 0 : 1;
        }
    }
    std::cout << scene_name
              << ": found/visible by the pitch's image width across the more "
                 "foreshortened line: < 3 px "
              << bin_found[0] << "/" << bin_visible[0] << ", 3-6 px " << bin_found[1] << "/"
              << bin_visible[1] << ", 6-10 px " << bin_found[2] << "/" << bin_visible[2]
              << ", >= 10 px " << bin_found[3] << "/" << bin_visible[3] << "\n";
  }
  const int n = static_cast<int>(m.corners.size());
  const double rms_px = std::sqrt(sum2_px / std::max(1, n));
  const double rms_3d = std::sqrt(sum2_3d / std::max(1, n3d));
  std::cout << scene_name << ": found " << found_visible << "/" << visible
            << " visible, within 1 px " << within_1px << "/" << n << ", wrong labels "
            << wrong_label << ", pixel rms " << rms_px << " (max " << max_px << "), 3D rms "
            << rms_3d * 1e3 << " mm over " << n3d << "; " << m.corners_3d_summary.num_right_only
            << " seen only in the right image\n";
  EXPECT_GT(visible, 0);
  EXPECT_GE(found_visible, 0.98 * visible);
  EXPECT_GE(within_1px, 0.995 * n);
  EXPECT_EQ(wrong_label, 0);
  EXPECT_LE(rms_px, 0.3);
  EXPECT_LE(rms_3d, 1.5e-3);
}

}  // namespace drapelab::measure::testing_scenes
