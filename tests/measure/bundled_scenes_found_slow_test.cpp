// Issue 6's "≥ 98 % of visible intersections found" on the bundled corner_fold scene, which it
// still misses (a known failure: tests/CMakeLists.txt). Its corner is folded over the front and
// the flap, seen from its back, is labelled mirrored; the intersections missed lie along the
// crease's roll, and a few beside the flap's free edges (docs/measure.md). The test prints
// found/visible by foreshortening.
#include "scene_accuracy.h"

namespace drapelab::measure {
namespace {

TEST(MeasureBundledScenesFound, CornerFoldFindsNinetyEightPercentOfTheVisibleIntersections) {
  testing_scenes::ExpectIssueTargetsOnScene("corner_fold", testing_scenes::Targets::kFoundOnly);
}

}  // namespace
}  // namespace drapelab::measure
