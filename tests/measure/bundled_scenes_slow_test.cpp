// Issue 6 targets on the folded bundled scenes (seed_top_edge is in bundled_scene_test.cpp,
// two_corner in bundled_two_corner_slow_test.cpp, seed_top_edge_weft in
// bundled_weft_slow_test.cpp): every target but "found", which they still miss, is asserted here;
// "found" is asserted in bundled_scenes_found_slow_test.cpp (a known failure, issue 6).
#include "scene_accuracy.h"

namespace drapelab::measure {
namespace {

class MeasureBundledScenes : public ::testing::TestWithParam<std::string> {};

TEST_P(MeasureBundledScenes, MeetsTheIssueTargetsButFound) {
  testing_scenes::ExpectIssueTargetsOnScene(GetParam(), testing_scenes::Targets::kAllButFound);
}

INSTANTIATE_TEST_SUITE_P(Scenes, MeasureBundledScenes, ::testing::Values("corner_fold", "rotated"),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           return info.param;
                         });

}  // namespace
}  // namespace drapelab::measure
