// Issue 6 targets on the folded bundled scenes (seed_top_edge is in bundled_scene_test.cpp,
// two_corner in bundled_two_corner_slow_test.cpp, seed_top_edge_weft in
// bundled_weft_slow_test.cpp). rotated meets them all, with the intersections of its edge-on fold
// placed from the right image (MeasureOptions::transfer_right_only); corner_fold meets every
// target but "found", which is asserted in bundled_scenes_found_slow_test.cpp (a known failure,
// issue 6).
#include "scene_accuracy.h"

namespace drapelab::measure {
namespace {

TEST(MeasureBundledScenes, RotatedMeetsEveryTarget) {
  testing_scenes::ExpectIssueTargetsOnScene("rotated", testing_scenes::Targets::kAll);
}

TEST(MeasureBundledScenes, CornerFoldMeetsEveryTargetButFound) {
  testing_scenes::ExpectIssueTargetsOnScene("corner_fold", testing_scenes::Targets::kAllButFound);
}

}  // namespace
}  // namespace drapelab::measure
