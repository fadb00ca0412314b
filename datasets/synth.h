#pragma once
/// Synthetic ground truth (issue 4): drape a cloth with a known material through sim:: and
/// photograph its printed pattern with a calibrated stereo rig (COLMAP's SynthesizeDataset
/// style: options with a seed → result). Keys of the scene's `pattern` and `cameras` objects:
/// docs/synth.md.
#include <cstdint>
#include <filesystem>
#include <string>

#include "core/cloth_mesh.h"
#include "datasets/pattern.h"
#include "datasets/render.h"
#include "datasets/rig.h"
#include "sim/scene.h"
#include "sim/static_solver.h"

namespace drapelab::datasets {

struct SynthOptions {
  uint64_t seed = 0;  ///< sensor-noise seed (overrides render.seed); the drape is deterministic
  /// Defaults of the renderer; the scene's `cameras.render` object overrides fields it names.
  RenderOptions render;
  sim::StaticSolverOptions solver;  ///< static solve (the scene's `solve` block applies on top)
  /// Throw FailureError when the static solve does not converge (else render what it reached).
  bool require_converged = true;

  /// Throws InputError naming the bad field.
  void Check(const std::string& what = "synth options") const;
};

/// Everything a synthetic dataset consists of.
struct SynthResult {
  sim::Scene scene;        ///< the input scene
  Pattern pattern;         ///< parsed `pattern` (defaults: docs/synth.md)
  RigOptions rig_options;  ///< parsed `cameras`
  StereoRig rig;
  RenderOptions render_options;  ///< what the images were rendered with
  ClothMesh drape_world;         ///< the static equilibrium, world frame, m
  sim::StaticSolverSummary solve_summary;
  StereoRender render;  ///< images and truth (mesh_in_left = the drape, left frame)
};

/// The scene's `pattern` JSON (sim::Scene::pattern_json; empty → defaults) for a cloth of the
/// scene's size: by default the tea towel of MakeTeaTowel with a 20 mm grid filling the cloth
/// (21 × 25 on 0.42 × 0.50 m). Unknown keys, wrong types and bad values are InputErrors naming
/// `what` and the key, e.g. "scene.json: pattern.pitch: unknown key (did you mean pitch_m?)",
/// and so is a grid of more than kMaxPatternIntersections.
Pattern ParsePattern(const std::string& pattern_json, const sim::ClothSpec& cloth,
                     const std::string& what = "scene");
/// Rough peak memory of SynthesizeDrape and WriteSynthOutput, bytes: about 32 bytes per pixel
/// of every rendered view (float colour, depth, mask, the lens' ray table, the blur and the
/// 8-bit image; measured 55 bytes per pixel of a pair, 1024×768 against 4096×3072), 256 per
/// grid intersection and 64 MB for the rest (the seed scene's synth peaks at 80 MB).
double EstimateSynthMemory_bytes(const Pattern& pattern, const RigOptions& rig,
                                 const RenderOptions& render);

/// Throws InputError naming `what` and `cameras.image_size_px` (or `pattern.grid`, whichever
/// needs more) when EstimateSynthMemory_bytes exceeds `budget_bytes` (negative: half of this
/// machine's physical memory, the rule `simulate` applies to its frames).
void CheckSynthMemory(const Pattern& pattern, const RigOptions& rig, const RenderOptions& render,
                      const std::string& what = "scene", double budget_bytes = -1.0);

/// The scene's `cameras` JSON (empty → defaults); unset target_m/eye_m follow the placed cloth
/// (target = its rest centre, eye = distance_m in front along u_axis × v_axis).
/// `render` (optional sub-object) overrides fields of `render` (supersampling, noise, ...).
RigOptions ParseCameras(const std::string& cameras_json, const sim::Scene& scene,
                        RenderOptions* render, const std::string& what = "scene");

/// Checks the scene's `pattern` and `cameras` sections, where it has them, as synth reads them
/// (InputErrors as
/// ParsePattern and ParseCameras give, naming `what`), for the commands that do not use them
/// (simulate, fit): one scene file serves them all, and a bad section is reported by the first
/// command that reads the file, not only by synth.
void CheckRenderSections(const sim::Scene& scene, const std::string& what);

/// Drapes the scene statically (sim::SolveDrape) and renders it: every vertex of the result
/// valid, grid intersections that coincide with mesh vertices get their ij. Throws InputError
/// for a bad scene/pattern/cameras, or images and grid that would need more than half the
/// machine's memory (CheckSynthMemory, before the solve), and FailureError when the solve fails
/// (require_converged).
SynthResult SynthesizeDrape(const sim::Scene& scene, const SynthOptions& options = SynthOptions());

/// Renders a given drape (world frame) of the scene with its pattern and cameras — for drapes
/// that come from elsewhere (dynamics, a measured mesh). solve_summary is left default.
SynthResult RenderDrape(const sim::Scene& scene, const ClothMesh& drape_world,
                        const SynthOptions& options = SynthOptions());

/// Writes `dir`/{left.png, right.png[, third.png], calib.yaml, truth.h5} (DESIGN.md truth.h5:
/// /mesh = the drape in the left camera frame; /truth/depth, /truth/mask, /truth/corners/{ij,
/// uv, xyz, px_left, visible_left, px_right, visible_right[, px_third, visible_third]}; the
/// material, pattern, cameras, scene and solve summary as attributes of /truth). All files are
/// written into a temporary sibling folder that is renamed onto `dir` only when complete; an
/// existing `dir` is replaced only if it holds nothing but these files. Throws InputError when
/// the parent folder does not exist or `dir` holds other files.
void WriteSynthOutput(const std::filesystem::path& dir, const SynthResult& result);

}  // namespace drapelab::datasets
