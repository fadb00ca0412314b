// Issue 6 targets on the folded bundled scenes (seed_top_edge is in bundled_scene_test.cpp,
// two_corner in bundled_two_corner_slow_test.cpp, seed_top_edge_weft in
// bundled_weft_slow_test.cpp). rotated meets them all, with the intersections of its edge-on fold
// placed from the right image (MeasureOptions::transfer_right_only); so does corner_fold, whose
// corner is folded over the front (the flap, seen from its back, labelled mirrored), since session
// 20 (464/473 found; the intersections still missed lie along the crease's roll, docs/measure.md).
// The tests print found/visible by foreshortening.
#include "scene_accuracy.h"

namespace drapelab::measure {
namespace {

TEST(MeasureBundledScenes, RotatedMeetsEveryTarget) {
  testing_scenes::ExpectIssueTargetsOnScene("rotated");
}

TEST(MeasureBundledScenes, CornerFoldMeetsEveryTarget) {
  testing_scenes::ExpectIssueTargetsOnScene("corner_fold");
}

}  // namespace
}  // namespace drapelab::measure
