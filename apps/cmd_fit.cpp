// drapelab fit — Ceres estimation of cloth stiffness from measured drapes (fit/material_fit.h).
//   drapelab fit --scene scene.json --measured mesh.h5 --params shear,bend_u,bend_v --out fit.json
// Several --scene/--measured pairs make a joint fit of one fabric (shared parameters).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "apps/command.h"
#include "apps/scene_file.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "datasets/fit_report.h"
#include "datasets/h5_store.h"
#include "fit/fit_io.h"
#include "fit/material_fit.h"
#include "sim/scene.h"

namespace drapelab::apps {
namespace {

struct FitArgs {
  std::vector<std::string> scenes;
  std::vector<std::string> measured;
  std::string params = "shear,bend_u,bend_v";
  std::string out;
  std::string report_txt;
  std::string report_png;
  std::string loss = "huber";
  double loss_scale_mm = 5.0;
  std::string pins = "rigid";
  bool fit_gravity = false;
  int max_iterations = 50;
  double max_relative_se = 0.5;
  double stereo_noise_ratio = 0.0;  ///< σ⊥/σ∥ of the stereo noise model (0 = isotropic residuals)
  bool quiet = false;
};

int RunFit(const FitArgs& a) {
  DRAPELAB_CHECK_INPUT(!a.scenes.empty(), "--scene is required");
  DRAPELAB_CHECK_INPUT(a.scenes.size() == a.measured.size(),
                       "give one --measured mesh per --scene (" << a.scenes.size() << " scenes, "
                                                                << a.measured.size() << " meshes)");
  // Every output is checked before the fit (see RequireWritableOutput), and may not be an input
  // or another output (RequireSeparateOutputs).
  std::vector<PathOption> inputs;
  for (const std::string& scene : a.scenes) inputs.push_back({scene, "--scene"});
  for (const std::string& mesh : a.measured) inputs.push_back({mesh, "--measured"});
  RequireSeparateOutputs(inputs,
                         {{a.out, "--out"}, {a.report_txt, "--report"}, {a.report_png, "--png"}});
  RequireWritableOutput(a.out, "--out");
  if (!a.report_txt.empty()) RequireWritableOutput(a.report_txt, "--report");
  if (!a.report_png.empty()) RequireWritableOutput(a.report_png, "--png");
  DRAPELAB_CHECK_INPUT(std::isfinite(a.loss_scale_mm) && a.loss_scale_mm > 0.0,
                       "--loss-scale-mm must be a positive finite number, got " << a.loss_scale_mm);
  // 0 ran no iteration and exited 1 as "not converged".
  DRAPELAB_CHECK_INPUT(a.max_iterations >= 1,
                       "--max-iterations must be at least 1, got " << a.max_iterations);
  DRAPELAB_CHECK_INPUT(a.max_relative_se > 0.0,
                       "--max-relative-se must be positive, got " << a.max_relative_se);
  DRAPELAB_CHECK_INPUT(a.stereo_noise_ratio >= 0.0 && a.stereo_noise_ratio <= 1.0,
                       "--stereo-noise-ratio must be in [0, 1] (0 = off)");
  fit::FitOptions options;
  options.parameters = fit::ParseParameterList(a.params);
  options.loss = fit::RobustLossFromString(a.loss);
  options.loss_scale_m = a.loss_scale_mm * 1e-3;
  options.model.pin_placement = fit::PinPlacementFromString(a.pins);
  options.fit_gravity_direction = a.fit_gravity;
  options.max_iterations = a.max_iterations;
  options.max_relative_std_error = a.max_relative_se;

  std::vector<fit::FitExperiment> experiments;
  std::vector<ClothMesh> meshes;
  for (size_t e = 0; e < a.scenes.size(); ++e) {
    fit::FitExperiment ex;
    ex.name = std::filesystem::path(a.measured[e]).filename().string();
    ex.scene = sim::LoadScene(a.scenes[e]);
    // (The fit itself found a bad pin range without naming the file.)
    CheckSceneFile(ex.scene, a.scenes[e], /*grid_pins=*/true);
    ex.measured = datasets::ReadMeshFile(a.measured[e]);
    if (a.stereo_noise_ratio > 0.0) {
      ex.camera_center_m = Vector3d::Zero();  // a captured mesh is in the left camera frame
      ex.across_over_along_noise = a.stereo_noise_ratio;
    }
    meshes.push_back(ex.measured);
    experiments.push_back(std::move(ex));
  }
  if (!a.quiet) {
    options.progress = [&options](const fit::FitIteration& it) {
      std::ostringstream s;
      s.precision(4);
      s << "fit: iter " << it.iteration << "  cost " << it.cost << " m^2  rms "
        << it.rms_residual_m * 1e3 << " mm  |g| " << it.gradient_max_norm
        << (it.step_is_successful ? "" : "  (step rejected)");
      for (size_t k = 0; k < it.parameters_si.size(); ++k)
        s << "  " << ToString(options.parameters[k]) << "=" << it.parameters_si[k];
      s << "  [" << it.time_s << " s]";
      std::cerr << s.str() << std::endl;
    };
  }
  const fit::FitSummary summary = fit::FitMaterial(experiments, options);
  fit::WriteFitJson(a.out, summary, options);
  const std::string report = fit::FitReportText(summary);
  if (!a.report_txt.empty()) WriteTextFileAtomically(a.report_txt, report);
  if (!a.report_png.empty()) datasets::WriteFitReportPng(a.report_png, summary, meshes);
  if (!a.quiet) std::cerr << report;
  std::cout << summary.BriefReport() << std::endl;
  if (!summary.converged) {
    std::cerr << "drapelab fit: the fit did not converge (" << summary.termination
              << "): " << summary.message << " — tried " << summary.iterations
              << " Levenberg–Marquardt iterations with " << summary.num_drape_solves
              << " drape solves; " << a.out << " holds the last estimate (converged: false)"
              << std::endl;
    return 1;
  }
  if (!summary.mismatch.empty()) {
    std::cerr << "drapelab fit: " << summary.mismatch << "; " << a.out
              << " holds the estimate (\"mismatch\" set)" << std::endl;
    return 1;
  }
  return 0;
}

}  // namespace

void RegisterFit(CLI::App& app, Action& action) {
  auto args = std::make_shared<FitArgs>();
  CLI::App* sub = app.add_subcommand(
      "fit",
      "Estimate stiffness (stretch, shear, bend) so the simulated drape matches a measured mesh");
  sub->add_option("--scene", args->scenes, "scene.json of the experiment (repeat for a joint fit)")
      ->required();
  sub->add_option("--measured", args->measured, "measured mesh.h5, one per --scene")->required();
  sub->add_option("--params", args->params,
                  "parameters to fit, comma-separated: stretch_u,stretch_v,shear,bend_u,bend_v")
      ->capture_default_str();
  sub->add_option("--out", args->out, "fit.json to write")->required();
  sub->add_option("--report", args->report_txt, "also write the text report here");
  sub->add_option("--png", args->report_png,
                  "also write the report picture (residual map, convergence)");
  sub->add_option("--loss", args->loss, "robust loss: huber, cauchy or none")
      ->capture_default_str();
  sub->add_option("--loss-scale-mm", args->loss_scale_mm, "robust loss scale, mm")
      ->capture_default_str();
  sub->add_option(
         "--pins", args->pins,
         "where pins are held: rigid (at the scene's positions when the measurement agrees "
         "within 4 mm, else the scene pin shape aligned to the measurement), measured (each "
         "pinned vertex at its measured position) or scene")
      ->capture_default_str();
  sub->add_flag("--fit-gravity", args->fit_gravity,
                "also fit the gravity direction (2 angles per experiment)");
  sub->add_option("--max-iterations", args->max_iterations, "Levenberg–Marquardt iterations")
      ->capture_default_str();
  sub->add_option("--max-relative-se", args->max_relative_se,
                  "relative standard error above which a parameter is reported as not determined")
      ->capture_default_str();
  sub->add_option("--stereo-noise-ratio", args->stereo_noise_ratio,
                  "stereo noise model for meshes in the left camera frame: residual components "
                  "along the line of sight scaled by this σ⊥/σ∥ (e.g. 0.25; 0 = off)")
      ->capture_default_str();
  sub->add_flag("--quiet", args->quiet, "no per-iteration progress on stderr");
  sub->callback([&action, args] { action = [args]() -> int { return RunFit(*args); }; });
}

}  // namespace drapelab::apps
