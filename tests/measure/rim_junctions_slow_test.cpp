// CornerOptions::trace_rim_lines on corner_fold, whose folded corner rolls over at its crease: the
// L junctions on the roll's rim (both lines end at the silhouette) are found only when their lines
// are traced from inside, and each one it adds lies within 0.5 px of the renderer's truth, with
// the right label. Every other corner is the same with the option on or off.
#include <iostream>
#include <map>
#include <utility>

#include <gtest/gtest.h>

#include "datasets/synth.h"
#include "measure/grid_detection.h"
#include "sim/scene.h"
#include "testing/test_utils.h"

namespace drapelab::measure {
namespace {

TEST(MeasureRimJunctions, TracedLinesAddTheRimCornersWithinHalfAPixel) {
  const sim::Scene scene = sim::LoadScene(
      (drapelab::testing::SourceDir() / "datasets" / "scenes" / "corner_fold.json").string());
  datasets::SynthOptions o;
  o.seed = 1;
  const datasets::SynthResult synth = datasets::SynthesizeDrape(scene, o);
  const auto& r = synth.render;
  GridDetectionOptions on, off;
  off.corners.trace_rim_lines = false;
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
    ASSERT_EQ(t.ij(k, 0), c.i);
    ASSERT_EQ(t.ij(k, 1), c.j);
    EXPECT_TRUE(t.visible_left(k)) << "(" << c.i << "," << c.j << ")";
    const double e = (t.px_left.row(k).transpose() - c.px).norm();
    EXPECT_LE(e, 0.5) << "(" << c.i << "," << c.j << ") at " << c.px.transpose();
    std::cout << "added (" << c.i << "," << c.j << "): " << e << " px from its truth\n";
  }
  // Measured: (14,3), (15,4), (16,5), 0.03–0.34 px from their truth.
  EXPECT_GE(added, 3);
  EXPECT_EQ(changed, 0);
  EXPECT_TRUE(before.empty()) << before.size() << " corners lost with the option on";
}

}  // namespace
}  // namespace drapelab::measure
