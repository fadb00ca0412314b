// Issue 6 targets on the bundled scene seed_top_edge (the report's setup); the other three
// bundled scenes are in bundled_scenes_slow_test.cpp (each static solve takes ≈ 15 s).
#include "scene_accuracy.h"

namespace drapelab::measure {
namespace {

TEST(MeasureBundledScene, SeedTopEdgeMeetsTheIssueTargets) {
  testing_scenes::ExpectIssueTargetsOnScene("seed_top_edge");
}

}  // namespace
}  // namespace drapelab::measure
