// Options that add the corners at corner_fold's crease, whose folded corner rolls over there:
// - CornerOptions::template_fit: the flap's border T junctions beside the crease, and a crossing
//   beside it with a square missing, placed by fitting the grid's picture (grid_template.h);
// - CornerOptions::trace_rim_lines: the L junctions on the roll's rim (both lines end at the
//   silhouette) are found only when their lines are traced from inside;
// - CornerOptions::rim_offset_only_fallback: such a junction whose fit with the lines' slopes
//   fails is fitted with the traced directions and only the lines' offsets free;
// - CornerOptions::flap_border_max_rms_px: a T junction on the flap's border beside the crease
//   (one of its two squares missing) is kept where both its lines fit cleanly.
// - MeasureOptions::rough_rim_kept_if_triangulated: a rim junction dropped for its lines' rough
//   samples is kept where the right image confirms it in 3D.
// Each corner an option adds lies within 0.5 px of the renderer's truth (the template fit's within
// issue 6's 1 px), with the right label, and every other corner is the same with the option on or
// off.
#include <functional>
#include <iostream>
#include <map>
#include <utility>

#include <gtest/gtest.h>

#include "datasets/synth.h"
#include "measure/grid_detection.h"
#include "measure/measure_capture.h"
#include "sim/scene.h"
#include "testing/test_utils.h"

namespace drapelab::measure {
namespace {

// Detects corner_fold's grid in the left image with the default options and with `switch_off`
// applied (both without the template fit, which places some of the same corners, unless
// `with_template`); returns how many corners the default adds, each checked against its truth.
int CornersAddedOnCornerFold(const std::function<void(CornerOptions*)>& switch_off,
                             bool with_template = false, double max_error_px = 0.5) {
  const sim::Scene scene = sim::LoadScene(
      (drapelab::testing::SourceDir() / "datasets" / "scenes" / "corner_fold.json").string());
  datasets::SynthOptions o;
  o.seed = 1;
  const datasets::SynthResult synth = datasets::SynthesizeDrape(scene, o);
  const auto& r = synth.render;
  GridDetectionOptions on, off;
  on.corners.template_fit.enabled = off.corners.template_fit.enabled = with_template;
  // The refinement of the border corners is off in both: it would move the neighbours of what an
  // option adds.
  on.corners.template_fit.refine_border = off.corners.template_fit.refine_border = false;
  switch_off(&off.corners);
  const GridDetection with = DetectGrid(r.left, r.mask_left, synth.pattern.grid, on);
  const GridDetection without = DetectGrid(r.left, r.mask_left, synth.pattern.grid, off);

  std::map<std::pair<int, int>, Vector2d> before;
  for (const Corner& c : without.corners) before[{c.i, c.j}] = c.px;
  const auto& t = r.corners;
  int added = 0, changed = 0;
  for (const Corner& c : with.corners) {
    const auto it = before.find({c.i, c.j});
    if (it != before.end()) {
      if ((it->second - c.px).norm() > 1e-9) ++changed;
      before.erase(it);
      continue;
    }
    ++added;
    const int k = c.i + synth.pattern.grid.num_u * c.j;  // truth rows: k = i + num_u·j
    EXPECT_EQ(t.ij(k, 0), c.i);
    EXPECT_EQ(t.ij(k, 1), c.j);
    EXPECT_TRUE(t.visible_left(k)) << "(" << c.i << "," << c.j << ")";
    const double e = (t.px_left.row(k).transpose() - c.px).norm();
    EXPECT_LE(e, max_error_px) << "(" << c.i << "," << c.j << ") at " << c.px.transpose();
    std::cout << "added (" << c.i << "," << c.j << "): " << e << " px from its truth\n";
  }
  EXPECT_EQ(changed, 0);
  EXPECT_TRUE(before.empty()) << before.size() << " corners lost with the option on";
  return added;
}

TEST(MeasureRimJunctions, TracedLinesAddTheRimCornersWithinHalfAPixel) {
  // Measured: (14,3), (15,4), (16,5), 0.03–0.34 px from their truth.
  EXPECT_GE(CornersAddedOnCornerFold([](CornerOptions* c) { c->trace_rim_lines = false; }), 3);
}

TEST(MeasureRimJunctions, OffsetsOnlyPlaceARimJunctionWhoseSlopedFitFails) {
  // Measured: (12,2), 0.30 px from its truth (its fit with slopes landed 5.9 px off).
  EXPECT_GE(CornersAddedOnCornerFold([](CornerOptions* c) { c->rim_offset_only_fallback = false; }),
            1);
}

TEST(MeasureRimJunctions, CleanFitsKeepTheFlapsBorderJunctionsBesideItsCrease) {
  // Measured: (20,7), 0.42 px from its truth.
  EXPECT_GE(CornersAddedOnCornerFold([](CornerOptions* c) { c->flap_border_max_rms_px = 0; }), 1);
}

TEST(MeasureRimJunctions, TheTemplateFitAddsTheFlapsBorderCornersWithinOnePixel) {
  // Measured: (12,0) 0.06, (13,0) 0.10, (12,1) 0.56, (20,10) 0.82 px from their truth.
  EXPECT_GE(CornersAddedOnCornerFold([](CornerOptions* c) { c->template_fit.enabled = false; },
                                     true, 1.0),
            4);
}

// MeasureCapture on corner_fold rendered with noise seed `seed`, with and without
// MeasureOptions::rough_rim_kept_if_triangulated: how many corners the option adds, each checked
// against its truth (0.5 px, and issue 6's 3D RMS target of 1.5 mm as a bound per corner).
int RoughRimsConfirmedOnCornerFold(int seed) {
  const sim::Scene scene = sim::LoadScene(
      (drapelab::testing::SourceDir() / "datasets" / "scenes" / "corner_fold.json").string());
  datasets::SynthOptions o;
  o.seed = seed;
  const datasets::SynthResult synth = datasets::SynthesizeDrape(scene, o);
  const auto& r = synth.render;
  capture::Capture cap;
  cap.color = r.left;
  cap.mask = r.mask_left;
  cap.depth = r.depth_left;
  MeasureOptions on, off;
  off.rough_rim_kept_if_triangulated = false;
  const MeasureResult with = MeasureCapture(cap, synth.pattern.grid, r.right, &r.calibration, on);
  const MeasureResult without =
      MeasureCapture(cap, synth.pattern.grid, r.right, &r.calibration, off);
  std::map<std::pair<int, int>, Vector3d> before;
  for (const Corner3d& c : without.corners) before[{c.i, c.j}] = c.xyz_m;
  const auto& t = r.corners;
  int added = 0;
  for (const Corner3d& c : with.corners) {
    if (before.erase({c.i, c.j})) continue;
    ++added;
    const int k = c.i + synth.pattern.grid.num_u * c.j;
    EXPECT_TRUE(t.visible_left(k)) << "(" << c.i << "," << c.j << ")";
    const double e_px = (t.px_left.row(k).transpose() - c.px_left).norm();
    const double e_mm = (t.xyz.row(k).transpose() - c.xyz_m).norm() * 1e3;
    EXPECT_LE(e_px, 0.5) << "(" << c.i << "," << c.j << "), seed " << seed;
    EXPECT_LE(e_mm, 1.5) << "(" << c.i << "," << c.j << "), seed " << seed;
    EXPECT_EQ(c.source, CornerSource::kStereo);
    std::cout << "seed " << seed << ": added (" << c.i << "," << c.j << "): " << e_px << " px, "
              << e_mm << " mm from its truth\n";
  }
  EXPECT_TRUE(before.empty()) << before.size() << " corners lost with the option on";
  return added;
}

TEST(MeasureRimJunctions, TheRightImageConfirmsARoughRimJunction) {
  // Measured: (17,6), 0.10 px and 0.26 mm from its truth.
  EXPECT_GE(RoughRimsConfirmedOnCornerFold(1), 1);
  // With noise seed 5 its rough fit lands 1.2 px off along the epipolar line: it triangulates
  // with the right corner (0.02 px reprojected) and agrees with its neighbours, 7.4 mm off its
  // truth; the depth map at its left pixel does not agree, and it is left out.
  RoughRimsConfirmedOnCornerFold(5);
}

}  // namespace
}  // namespace drapelab::measure
