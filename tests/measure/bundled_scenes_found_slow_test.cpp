// Issue 6's "≥ 98 % of visible intersections found" on the bundled corner_fold scene, which it
// still misses (a known failure: tests/CMakeLists.txt). The intersections missed lie on its
// crease, seen nearly edge-on by both cameras, and on the folded tip poking through in front; the
// test prints found/visible by foreshortening.
#include "scene_accuracy.h"

namespace drapelab::measure {
namespace {

TEST(MeasureBundledScenesFound, CornerFoldFindsNinetyEightPercentOfTheVisibleIntersections) {
  testing_scenes::ExpectIssueTargetsOnScene("corner_fold", testing_scenes::Targets::kFoundOnly);
}

}  // namespace
}  // namespace drapelab::measure
