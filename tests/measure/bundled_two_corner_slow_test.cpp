// Issue 6 targets on the bundled scene two_corner (hung by its two top corners; the border
// corners beside the pins are where the detection used to fail). The scenes that still miss a
// target (corner_fold, rotated) are in bundled_scenes_slow_test.cpp; the static solve takes ≈ 15 s.
#include "scene_accuracy.h"

namespace drapelab::measure {
namespace {

TEST(MeasureBundledScene, TwoCornerMeetsTheIssueTargets) {
  testing_scenes::ExpectIssueTargetsOnScene("two_corner");
}

}  // namespace
}  // namespace drapelab::measure
