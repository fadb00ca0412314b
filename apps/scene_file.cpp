#include "apps/scene_file.h"

#include "core/error.h"
#include "datasets/synth.h"

namespace drapelab::apps {

sim::DrapeProblem CheckSceneFile(const sim::Scene& scene, const std::string& path, bool grid_pins) {
  datasets::CheckRenderSections(scene, path);
  sim::Scene ranges = scene;
  if (grid_pins)
    for (sim::PinSpec& pin : ranges.pins)
      if (!pin.ij.empty()) pin = sim::PinSpec{};
  try {
    return sim::BuildDrapeProblem(ranges);
  } catch (const InputError& e) {
    throw InputError(path + ": " + e.what());
  }
}

}  // namespace drapelab::apps
