#pragma once
/// What the commands that read a scene.json (simulate, synth, fit) check in it beyond its parse
/// (sim::LoadScene names the file in its own errors).
#include <string>

#include "sim/scene.h"
#include "sim/static_solver.h"

namespace drapelab::apps {

/// Builds the scene's cloth (a pin range that selects no vertex, a cloth too large) and checks
/// synth's pattern and cameras sections where the file has them (datasets::CheckRenderSections):
/// every InputError names `path`. Grid-intersection pins (`pins[].ij`) need a measured mesh
/// (fit): with `grid_pins`, each stands in as a pin of every vertex for the check, so that the
/// others keep their index in the messages. Returns the built problem (with `grid_pins`, that of
/// the stand-ins).
sim::DrapeProblem CheckSceneFile(const sim::Scene& scene, const std::string& path,
                                 bool grid_pins = false);

}  // namespace drapelab::apps
