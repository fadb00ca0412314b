// Issue 6's "≥ 98 % of visible intersections found" on the folded bundled scenes, which they still
// miss (a known failure: tests/CMakeLists.txt). The intersections missed lie mostly where the
// cloth is seen nearly edge-on; the test prints found/visible by foreshortening.
#include "scene_accuracy.h"

namespace drapelab::measure {
namespace {

class MeasureBundledScenesFound : public ::testing::TestWithParam<std::string> {};

TEST_P(MeasureBundledScenesFound, FindsNinetyEightPercentOfTheVisibleIntersections) {
  testing_scenes::ExpectIssueTargetsOnScene(GetParam(), testing_scenes::Targets::kFoundOnly);
}

INSTANTIATE_TEST_SUITE_P(Scenes, MeasureBundledScenesFound,
                         ::testing::Values("corner_fold", "rotated"),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           return info.param;
                         });

}  // namespace
}  // namespace drapelab::measure
