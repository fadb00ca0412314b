// A corner folded over the front, built exactly: the flat sheet is rolled over a half cylinder
// along the fold line and laid back on itself, an isometry (no stretch, no interpenetration),
// so the flap shows its back — the grid mirrored — over the part of the sheet it hides. The
// renderer prints the pattern on both sides. Every reported label must be right; the flap is
// labelled mirrored where its free edges lie on the sheet. This is what corner_fold.json's static
// solve, without self-collision, cannot produce (docs/synth.md).
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <map>
#include <set>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "capture/stereo.h"
#include "core/error.h"
#include "datasets/test_scene.h"
#include "measure/measure_capture.h"
#include "sim/scene.h"
#include "testing/test_utils.h"
#include "truth_match.h"

namespace drapelab::measure {
namespace {

// The flat default sheet (world x = u, y = v, z = 0) with `fold` applied towards +z, the
// cameras' side (sim::PlacedPosition, as a scene's placement.fold).
ClothMesh MakeFoldedSheet(const datasets::TestSceneOptions& o, const sim::FoldSpec& fold) {
  ClothMesh mesh = datasets::MakeTestSheet(o);
  sim::Placement placement;  // origin 0, u along x, v along y: the flat test sheet
  placement.fold = fold;
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    EXPECT_NEAR((mesh.xyz.row(k).head<2>() - mesh.uv.row(k)).norm(), 0.0, 1e-12);
    mesh.xyz.row(k) = sim::PlacedPosition(placement, mesh.uv.row(k).transpose()).transpose();
  }
  return mesh;
}

// A corner of the sheet (rest uv, m) laid at a point on it. `reach`: how far up and in the
// bottom-right corner is laid along the diagonal (corner_fold.json: 0.22 m); from about 0.34 m
// the flap covers the image's middle.
struct FoldCase {
  const char* name;
  Vector2d corner_uv_m, target_uv_m;
  bool flap_labelled;  ///< expected: the flap's free edges lie on the sheet
};

void PrintTo(const FoldCase& f, std::ostream* os) {
  *os << f.name;
}

// `stereo`: measured on the capture stage's output (SGBM depth and its mask, the CLI's depth
// range) instead of the renderer's true depth and mask.
class MeasureFoldOver : public ::testing::TestWithParam<std::tuple<FoldCase, bool>> {};

TEST_P(MeasureFoldOver, LabelsEveryCornerItReportsRight) {
  const FoldCase fc = std::get<0>(GetParam());
  const bool stereo = std::get<1>(GetParam());
  datasets::TestSceneOptions o;
  o.bend_radius_m = 0;
  o.spacing_m = 0.0025;
  const datasets::StereoRig rig = datasets::MakeStereoRig(o.rig);
  // The fold goes to +z (u × v): the cameras' side.
  const datasets::RigidTransform& T = rig.left_from_world;
  ASSERT_GT((-(T.R.transpose() * T.t)).z(), 0.0);
  const sim::FoldSpec fold{fc.corner_uv_m, fc.target_uv_m, 0.004};
  const ClothMesh mesh = MakeFoldedSheet(o, fold);
  const datasets::StereoRender r = datasets::RenderStereo(mesh, o.pattern, rig, o.render);
  const GridSpec grid = o.pattern.grid;

  capture::Capture cap;
  cap.color = r.left;
  cap.mask = r.mask_left;
  cap.depth = r.depth_left;
  if (stereo) {
    capture::StereoMatcherOptions mo;
    mo.min_depth_m = 0.6;
    mo.max_depth_m = 2.0;
    cap = capture::ComputeCapture(r.left, r.right, r.calibration, mo);
  }
  const MeasureResult m = MeasureCapture(cap, grid, r.right, &r.calibration);
  cv::imwrite((testing::TempDir() /
               ("fold_over_" + std::string(fc.name) + (stereo ? "_sgbm" : "") + "_overlay.png"))
                  .string(),
              DrawOverlay(r.left, m));

  const auto& t = r.corners;
  std::map<std::pair<int, int>, int> truth_of;
  int visible = 0, visible_flap = 0;
  auto on_flap = [&](int k) {
    const Vector2d uv = t.uv.row(k).transpose();
    return (uv - 0.5 * (fold.corner_uv_m + fold.target_uv_m))
               .dot(fold.corner_uv_m - fold.target_uv_m) > 0;
  };
  for (int k = 0; k < t.size(); ++k) {
    truth_of[{t.ij(k, 0), t.ij(k, 1)}] = k;
    visible += t.visible_left(k);
    if (t.visible_left(k) && on_flap(k)) ++visible_flap;
  }
  // The sheet's visible intersections beside the flap's free edge: a 4-neighbour on the sheet
  // is hidden under the flap (CornerOptions::flap_edge_corners).
  std::set<std::pair<int, int>> beside_edge;
  for (int k = 0; k < t.size(); ++k) {
    if (!t.visible_left(k) || on_flap(k)) continue;
    for (const auto& [di, dj] :
         {std::pair{1, 0}, std::pair{-1, 0}, std::pair{0, 1}, std::pair{0, -1}}) {
      const auto it = truth_of.find({t.ij(k, 0) + di, t.ij(k, 1) + dj});
      if (it != truth_of.end() && !on_flap(it->second) && !t.visible_left(it->second) &&
          t.xyz.row(it->second).allFinite())
        beside_edge.insert({t.ij(k, 0), t.ij(k, 1)});
    }
  }
  int found = 0, found_flap = 0, found_beside_edge = 0, wrong = 0, within_1px = 0;
  for (const auto& c : m.corners) {
    double best_d = 0;
    const int best = testing_truth::NearestVisibleLeft(t, c.px_left, &best_d);
    const int labelled = truth_of.at({c.i, c.j});
    if (best != labelled) {
      ++wrong;
      std::cout << "  wrong label: (" << c.i << "," << c.j << ") is nearest to (" << t.ij(best, 0)
                << "," << t.ij(best, 1) << "), " << best_d << " px; "
                << (t.px_left.row(labelled).transpose() - c.px_left).norm()
                << " px from its own intersection, visible " << int(t.visible_left(labelled))
                << ", " << ToString(c.source) << "\n";
    }
    if (best_d <= 1.0)
      ++within_1px;
    else
      std::cout << "  off: (" << c.i << "," << c.j << ") " << best_d << " px"
                << (on_flap(labelled) ? " (flap)" : "") << ", " << ToString(c.source) << "\n";
    if (t.visible_left(labelled)) {
      ++found;
      if (on_flap(labelled)) ++found_flap;
      if (beside_edge.count({c.i, c.j})) ++found_beside_edge;
    }
  }
  std::cout << fc.name << (stereo ? " (SGBM capture)" : "") << ": " << m.left.lattice.anchoring
            << "\n";
  std::cout << "fold over: found " << found << "/" << visible << " visible (flap " << found_flap
            << "/" << visible_flap << "; beside its free edge " << found_beside_edge << "/"
            << beside_edge.size() << "), within 1 px " << within_1px << "/" << m.corners.size()
            << ", wrong labels " << wrong << "\n";
  // Before the lattice's silhouette rules (LabelSquares) the flap was labelled as if unfolded:
  // 28, 91 and 188 wrong labels at a reach of 0.22, 0.34 and 0.40 m.
  EXPECT_EQ(wrong, 0);
  EXPECT_GE(within_1px, 0.995 * m.corners.size());
  // Measured: every corner of the 18 cases within 1 px since the intersections beside a missing
  // square are refitted without the arms beside it (CornerOptions::fit_beside_missing_square;
  // before, the steep fold's (13,10) was placed 2.9 px off, beside the flap's edge).
  EXPECT_EQ(within_1px, static_cast<int>(m.corners.size()));
  EXPECT_GT(found, 0.25 * visible);  // the sheet beside the flap is measured
  // Where the flap's free edges lie on the sheet it is labelled mirrored
  // (LatticeOptions::label_folded_flaps). Its intersections with one square missing beside the
  // crease are fitted on the arms between present squares
  // (CornerOptions::fit_beside_missing_square); those with more missing, on the crease's roll, are
  // left out. Measured: 24/28, 50/55, 86/91, 131/136 along the diagonal, 37/45, 41/45, 44/52, 41/45
  // off it (without: 20/28, 33/45, 40/52, 35/45 among them); since the template fit places
  // one-sided intersections (TemplateFitOptions::one_sided): 28/28, 55/55, 91/91, 136/136, and
  // 42/45, 45/45, 48/52, 45/45. At a reach of 0.40 m the sheet beside
  // one free edge is a sliver without squares and the flap is dropped.
  if (fc.flap_labelled) {
    EXPECT_GE(found_flap, 0.8 * visible_flap);
    // The sheet's intersections beside the flap's free edges, whose squares on the flap's side
    // are cut to slivers (CornerOptions::flap_edge_corners). Measured: 14/14, 20/21, 26/27, 32/33
    // along the diagonal, 10–11/16, 18/18, 11–12/18 and 20/20 off it (without: 11/21, 14/27,
    // 8/16, 5/18 among them); with the one-sided template corners 14/14, 21/21, 27/27, 33/33, and
    // 12–13/16, 18/18, 16–17/18, 20/20.
    EXPECT_GE(found_beside_edge, 0.5 * beside_edge.size());
    // Issue 6's ≥ 98 % of the visible intersections found. Measured since the one-sided template
    // corners: 100 % on six folds, 474–475/482 (98.3–98.5 %) on bottom_right_steep, 468–469/474
    // (98.7–98.9 %) on bottom_left_shallow; before them 466–471/482 and 459–464/474.
    EXPECT_GE(found, 0.98 * visible);
  }
}

// The bottom-right corner laid along the diagonal (the flap's grid lines up with the sheet's),
// and corners laid off it (the flap's grid turned against the sheet's by twice the angle).
INSTANTIATE_TEST_SUITE_P(
    Folds, MeasureFoldOver,
    ::testing::Combine(
        ::testing::Values(FoldCase{"reach16cm", {0.42, 0.0}, {0.26, 0.16}, true},
                          FoldCase{"reach22cm", {0.42, 0.0}, {0.20, 0.22}, true},
                          FoldCase{"reach28cm", {0.42, 0.0}, {0.14, 0.28}, true},
                          FoldCase{"reach34cm", {0.42, 0.0}, {0.08, 0.34}, true},
                          FoldCase{"reach40cm", {0.42, 0.0}, {0.02, 0.40}, false},
                          FoldCase{"bottom_right_steep", {0.42, 0.0}, {0.26, 0.22}, true},
                          FoldCase{"bottom_left", {0.0, 0.0}, {0.2, 0.2}, true},
                          FoldCase{"bottom_left_shallow", {0.0, 0.0}, {0.24, 0.16}, true},
                          FoldCase{"top_right", {0.42, 0.5}, {0.22, 0.3}, true}),
        ::testing::Bool()),
    [](const ::testing::TestParamInfo<std::tuple<FoldCase, bool>>& info) {
      return std::string(std::get<0>(info.param).name) + (std::get<1>(info.param) ? "_sgbm" : "");
    });

// Folded further (0.46 m), the flap's squares join the sheet's in one walk: the measurement
// stops with an error that says so, not with wrong labels.
TEST(MeasureFoldOverTooFar, StopsWithAnErrorNamingTheFold) {
  datasets::TestSceneOptions o;
  o.bend_radius_m = 0;
  o.spacing_m = 0.0025;
  const datasets::StereoRig rig = datasets::MakeStereoRig(o.rig);
  const ClothMesh mesh = MakeFoldedSheet(o, sim::FoldSpec{{0.42, 0.0}, {-0.04, 0.46}, 0.004});
  const datasets::StereoRender r = datasets::RenderStereo(mesh, o.pattern, rig, o.render);
  capture::Capture cap;
  cap.color = r.left;
  cap.mask = r.mask_left;
  cap.depth = r.depth_left;
  try {
    MeasureCapture(cap, o.pattern.grid, r.right, &r.calibration);
    ADD_FAILURE() << "expected a FailureError";
  } catch (const FailureError& e) {
    std::cout << e.what() << "\n";
    EXPECT_NE(std::string(e.what()).find("wrong grid size"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("folded over the front"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace drapelab::measure
