// drapelab synth: drape a scene statically and render it through its stereo rig
// (left.png, right.png, calib.yaml, truth.h5; docs/synth.md).
#include <filesystem>
#include <iostream>
#include <memory>
#include <unistd.h>

#include "apps/command.h"
#include "apps/scene_file.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "datasets/synth.h"
#include "sim/scene.h"

namespace drapelab::apps {

namespace {

struct SynthArgs {
  std::string scene_path, out_dir;
  uint64_t seed = 0;
  int supersampling = 0;
  bool allow_unconverged = false;
  bool quiet = false;
};

int RunSynth(const SynthArgs& a) {
  RequireSeparateOutputs({{a.scene_path, "--scene"}}, {}, {{a.out_dir, "--out"}});
  RequireWritableFolder(a.out_dir, "--out");  // before the drape and the render
  RequireReadableFile(a.scene_path, "--scene");
  const sim::Scene scene = sim::LoadScene(a.scene_path);
  CheckSceneFile(scene, a.scene_path);
  datasets::SynthOptions options;
  options.seed = a.seed;
  // 0: the default; a negative value is checked (it used to be taken for the default).
  if (a.supersampling != 0) options.render.supersampling = a.supersampling;
  options.require_converged = !a.allow_unconverged;
  options.Check("--supersampling");
  // The drape's Newton iterations, on a terminal (a two-corner hang takes about 15 s).
  const bool progress = !a.quiet && isatty(STDERR_FILENO);
  // Bad pattern/cameras name the scene file.
  try {
    datasets::SynthResult result;
    {
      const NewtonProgressLine line(progress, "synth: drape, ");
      options.solver.progress = line.Callback();
      result = datasets::SynthesizeDrape(scene, options);
    }
    datasets::WriteSynthOutput(a.out_dir, result);
    if (!a.quiet) {
      const auto& c = result.render.corners;
      std::cout << "synth: " << result.solve_summary.BriefReport() << "\n"
                << "synth: " << result.rig.image_width << "×" << result.rig.image_height
                << " pair, " << c.visible_left.cast<int>().sum() << "/" << c.size()
                << " intersections visible left, " << c.visible_right.cast<int>().sum()
                << " right\n"
                << "synth: wrote " << a.out_dir << "/{left.png, right.png, calib.yaml, truth.h5}\n";
    }
  } catch (const InputError& e) {
    const std::string message = e.what();
    if (message.rfind("scene:", 0) == 0) throw InputError(a.scene_path + message.substr(5));
    throw;
  }
  return 0;
}

}  // namespace

void RegisterSynth(CLI::App& app, Action& action) {
  auto args = std::make_shared<SynthArgs>();
  CLI::App* sub = app.add_subcommand(
      "synth",
      "Drape a scene (static) and render it with a calibrated stereo rig: left.png, right.png, "
      "calib.yaml and truth.h5 with exact ground truth (docs/synth.md)");
  sub->add_option("--scene", args->scene_path,
                  "scene.json with optional 'pattern' and 'cameras' objects")
      ->required();
  sub->add_option("--out", args->out_dir,
                  "output folder (created; replaced only if it holds synth output)")
      ->required();
  sub->add_option("--seed", args->seed, "sensor-noise seed (default 0)")->check(SeedValidator());
  sub->add_option("--supersampling", args->supersampling, "S×S samples per pixel, odd (default 3)");
  sub->add_flag("--allow-unconverged", args->allow_unconverged,
                "render the drape even if the static solve did not converge");
  sub->add_flag("--quiet", args->quiet, "print nothing on success");
  sub->callback([&action, args] { action = [args]() -> int { return RunSynth(*args); }; });
}

}  // namespace drapelab::apps
