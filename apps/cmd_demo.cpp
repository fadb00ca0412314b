// drapelab demo [--out DIR] [--scene S]: the whole pipeline on a bundled synthetic drape —
// synth (drape + stereo render) → capture → measure → maps → fit — and a table of true versus
// estimated values. Every intermediate product is written to DIR, as the subcommands would.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>

#include "apps/command.h"
#include "capture/export.h"
#include "capture/image_io.h"
#include "capture/stereo.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/mesh_io.h"
#include "core/units.h"
#include "datasets/fit_report.h"
#include "datasets/h5_store.h"
#include "datasets/maps_output.h"
#include "datasets/synth.h"
#include "fit/fit_io.h"
#include "fit/material_fit.h"
#include "measure/measure_capture.h"
#include "sim/maps.h"
#include "sim/scene.h"

#ifndef DRAPELAB_DATASETS_DIR
#define DRAPELAB_DATASETS_DIR "datasets"
#endif

namespace drapelab::apps {

namespace {

namespace fs = std::filesystem;

struct DemoOptions {
  std::string out_dir = "out/demo";
  std::string scene_path = std::string(DRAPELAB_DATASETS_DIR) + "/scenes/seed_top_edge.json";
  /// A second specimen of the same fabric, fitted jointly ("" = the first one alone): the seed's
  /// hang determines bend_u (vertical folds bend the cloth along u) but not bend_v; the same hang
  /// with the specimen turned (v horizontal) determines bend_v (docs/fit.md).
  std::string second_scene_path =
      std::string(DRAPELAB_DATASETS_DIR) + "/scenes/seed_top_edge_weft.json";
  std::string params = "shear,bend_u,bend_v";
  double start_factor = 2.0;  ///< fitted parameters start at truth × f or truth / f (alternating)
  uint64_t seed = 1;
};

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

/// The scene expressed in another frame (x' = R x + t): what a user does to fit a measurement
/// made in the left camera frame, where gravity points along the camera's "down".
sim::Scene TransformScene(const sim::Scene& scene, const Matrix3d& R, const Vector3d& t) {
  sim::Scene out = scene;
  out.placement.origin_m = R * scene.placement.origin_m + t;
  out.placement.u_axis = R * scene.placement.u_axis;
  out.placement.v_axis = R * scene.placement.v_axis;
  for (auto& pin : out.pins) pin.offset_m = R * pin.offset_m;
  out.gravity_m_s2 = R * scene.gravity_m_s2;
  for (auto& o : out.obstacles) {
    DRAPELAB_CHECK_INPUT(
        o.type != sim::ObstacleType::kBox || (R - Matrix3d::Identity()).norm() < 1e-12,
        "demo: an axis-aligned box obstacle cannot be rotated into the camera frame");
    o.point_m = R * o.point_m + t;
    o.center_m = R * o.center_m + t;
    o.normal = R * o.normal;
  }
  return out;
}

void Stage(const char* name) {
  std::cerr << "\n== " << name << "\n";
}

/// One specimen through synth → capture → measure, with its accuracy against the render's truth.
struct SpecimenRun {
  sim::Scene scene;      ///< as loaded (world frame)
  sim::Scene fit_scene;  ///< in the left camera frame, material still the truth
  GridSpec grid;         ///< the printed grid in the cloth's (u,v)
  capture::Capture cap;
  StereoCalibration calibration;
  measure::MeasureResult measured;  ///< mesh in the cloth's own (i,j) and (u,v)
  double depth_valid_pct = 0.0, median_depth_error_mm = NAN;
  int visible = 0, found = 0;
  double rms_3d_mm = NAN;
};

/// The measure stage labels intersections as the image shows them (i image-right, j image-up).
/// A specimen hung turned (its u axis vertical: cut along the other thread) is seen as a
/// transposed grid; the experimenter knows how it hangs and says so (`drapelab measure
/// --cloth-axes`). Here that is read off the scene: the image direction nearest to each of the
/// cloth's axes in the left camera.
measure::ClothAxes ClothAxesInImage(const sim::Scene& scene, const datasets::StereoRig& rig) {
  const Matrix3d& R = rig.left_from_world.R;  // camera x right, y down
  auto direction = [&](const Vector3d& axis_world) {
    const Vector3d c = R * axis_world;
    if (std::abs(c.x()) >= std::abs(c.y()))
      return c.x() >= 0 ? measure::ImageDirection::kRight : measure::ImageDirection::kLeft;
    return c.y() <= 0 ? measure::ImageDirection::kUp : measure::ImageDirection::kDown;
  };
  measure::ClothAxes axes;
  axes.u = direction(scene.placement.u_axis.normalized());
  axes.v = direction(scene.placement.v_axis.normalized());
  return axes;
}

SpecimenRun RunSpecimen(const fs::path& dir, const std::string& scene_path, uint64_t seed) {
  SpecimenRun run;
  run.scene = sim::LoadScene(scene_path);
  const sim::Scene& scene = run.scene;

  // 1. Synthetic ground truth: drape and stereo render.
  Stage("synth: static drape + stereo render");
  datasets::SynthOptions synth_options;
  synth_options.seed = seed;
  const datasets::SynthResult synth = datasets::SynthesizeDrape(scene, synth_options);
  datasets::WriteSynthOutput(dir / "synth", synth);
  std::cerr << "drape: " << synth.solve_summary.BriefReport() << "\n"
            << "wrote " << (dir / "synth").string()
            << "/{left.png, right.png, calib.yaml, truth.h5}\n";
  run.calibration = synth.rig.Calibration();
  const StereoCalibration& calibration = run.calibration;

  // 2. Capture: rectify, match, validate, register depth to the left image, segment.
  Stage("capture: stereo matching → depth and cloth mask");
  capture::StereoMatcherOptions matcher;
  matcher.min_depth_m = 0.5;  // the working range of the bundled rig
  matcher.max_depth_m = 2.0;
  capture::StereoSummary stereo_summary;
  const cv::Mat left =
      capture::ReadImage(dir / "synth" / "left.png", capture::ImageReadMode::kColor);
  const cv::Mat right =
      capture::ReadImage(dir / "synth" / "right.png", capture::ImageReadMode::kColor);
  run.cap = capture::ComputeCapture(left, right, calibration, matcher, &stereo_summary);
  {
    datasets::H5File file = datasets::H5File::Create(dir / "cap.h5");
    datasets::WriteCapture(file, run.cap);
    file.Commit();
  }
  // Depth accuracy against the truth.
  std::vector<double> depth_errors;
  int cloth_pixels = 0;
  const cv::Mat& true_depth = synth.render.depth_left;
  for (int r = 0; r < true_depth.rows; ++r) {
    for (int c = 0; c < true_depth.cols; ++c) {
      const float z = true_depth.at<float>(r, c);
      if (!std::isfinite(z)) continue;
      ++cloth_pixels;
      const float d = run.cap.depth.at<float>(r, c);
      if (std::isfinite(d)) depth_errors.push_back(std::abs(d - z));
    }
  }
  std::sort(depth_errors.begin(), depth_errors.end());
  run.median_depth_error_mm =
      depth_errors.empty() ? NAN : 1e3 * depth_errors[depth_errors.size() / 2];
  run.depth_valid_pct = cloth_pixels ? 100.0 * depth_errors.size() / cloth_pixels : 0.0;
  std::cerr << "depth valid on " << run.depth_valid_pct << "% of cloth pixels, median |error| "
            << run.median_depth_error_mm << " mm\n";

  // 3. Measure: grid squares → corners → (i,j) → 3D → uv-xyz mesh.
  Stage("measure: grid detection → labelled corners → uv-xyz mesh");
  run.grid = synth.pattern.grid;
  const GridSpec& grid = run.grid;
  measure::MeasureOptions measure_options;
  measure_options.cloth_axes = ClothAxesInImage(scene, synth.rig);
  run.measured = measure::MeasureCapture(run.cap, grid, right, &calibration, measure_options);
  measure::WriteCornersCsv(dir / "corners.csv", grid, run.measured.corners);
  capture::WriteImageAtomic(dir / "overlay.png", measure::DrawOverlay(run.cap.color, run.measured));
  std::cerr << run.measured.BriefReport() << "\n";
  if (!measure_options.cloth_axes.IsImageFrame()) {
    std::cerr << "the specimen hangs turned (+u,+v run " << measure_options.cloth_axes.ToString()
              << " in the image): labels are the cloth's own (drapelab measure --cloth-axes "
              << measure_options.cloth_axes.ToString() << ")\n";
  }
  const ClothMesh& mesh = run.measured.mesh;
  datasets::WriteMeshFile(dir / "mesh.h5", mesh);
  // 3D accuracy of the measured intersections against the truth.
  std::map<std::pair<int, int>, int> by_ij;
  for (int v = 0; v < mesh.num_vertices(); ++v) by_ij[{mesh.ij(v, 0), mesh.ij(v, 1)}] = v;
  const datasets::CornerTruth& truth = synth.render.corners;
  double ss3 = 0.0;
  int n3 = 0;
  for (int k = 0; k < truth.size(); ++k) {
    if (!truth.visible_left[k]) continue;
    ++run.visible;
    const auto it = by_ij.find({truth.ij(k, 0), truth.ij(k, 1)});
    if (it == by_ij.end() || !mesh.valid(it->second)) continue;
    ++run.found;
    ss3 += (mesh.xyz.row(it->second) - truth.xyz.row(k)).squaredNorm();
    ++n3;
  }
  run.rms_3d_mm = n3 ? 1e3 * std::sqrt(ss3 / n3) : NAN;
  std::cerr << "found " << run.found << " of " << run.visible << " visible intersections, 3D RMS "
            << run.rms_3d_mm << " mm\n";
  const datasets::RigidTransform& left_from_world = synth.rig.left_from_world;
  run.fit_scene = TransformScene(scene, left_from_world.R, left_from_world.t);
  return run;
}

int RunDemo(const DemoOptions& o) {
  const auto t0 = Clock::now();
  const fs::path out = o.out_dir;
  // The options and scenes the later stages use are checked first: a bad --second-scene,
  // --params or --start-factor nan used to stop the demo after the first specimen (a minute),
  // with its products written, and a missing --scene left an empty output folder.
  RequireSeparateOutputs({{o.scene_path, "--scene"}, {o.second_scene_path, "--second-scene"}}, {},
                         {{o.out_dir, "--out"}});
  const std::vector<MaterialParameter> parameters = fit::ParseParameterList(o.params);
  DRAPELAB_CHECK_INPUT(std::isfinite(o.start_factor) && o.start_factor > 0,
                       "--start-factor: expected a finite factor > 0, got " << o.start_factor);
  sim::LoadScene(o.scene_path);
  if (!o.second_scene_path.empty()) sim::LoadScene(o.second_scene_path);
  std::error_code ec;
  fs::create_directories(out, ec);
  DRAPELAB_CHECK_INPUT(fs::is_directory(out), out.string() << ": cannot create the output folder");
  const SpecimenRun main_run = RunSpecimen(out, o.scene_path, o.seed);
  const sim::Scene& scene = main_run.scene;
  std::optional<SpecimenRun> second;
  if (!o.second_scene_path.empty()) {
    std::cerr << "\n==== second specimen: " << o.second_scene_path << "\n";
    fs::create_directories(out / "second", ec);
    second = RunSpecimen(out / "second", o.second_scene_path, o.seed + 1);
  }
  std::vector<const SpecimenRun*> runs = {&main_run};
  if (second) runs.push_back(&*second);

  // 4. Maps of the measured cloth, drawn over the left image too.
  Stage("maps: stretch, shear and bend of the measured cloth");
  const sim::ClothMaps maps =
      sim::ComputeClothMaps(main_run.measured.mesh, scene.material, "measured mesh");
  datasets::MapsOutputOptions map_options;
  map_options.image = main_run.cap.color;
  map_options.camera = main_run.calibration.left;
  map_options.source = (out / "mesh.h5").string();
  const auto map_summary =
      datasets::WriteMapsOutput(out / "maps", main_run.measured.mesh, maps, map_options);
  std::cerr << "wrote " << map_summary.files.size() << " files to " << (out / "maps").string()
            << "\n";

  // 5. Fit the material to the measured drape(s), starting away from the truth.
  Stage("fit: Ceres adjusts the stiffness until the simulated drape matches the measured one");
  fit::FitOptions fit_options;
  fit_options.parameters = parameters;
  Material start = scene.material;
  double factor = o.start_factor;
  for (const MaterialParameter p : fit_options.parameters) {
    Set(start, p, Get(scene.material, p) * factor);
    factor = 1.0 / factor;
  }
  fit_options.progress = [](const fit::FitIteration& it) {
    std::fprintf(stderr, "  iteration %2d  cost %.4e  rms %.3f mm  (%.1f s)\n", it.iteration,
                 it.cost, 1e3 * it.rms_residual_m, it.time_s);
  };
  std::vector<fit::FitExperiment> experiments;
  std::vector<ClothMesh> measured_meshes;
  for (const SpecimenRun* run : runs) {
    fit::FitExperiment experiment;
    experiment.name = run == &main_run ? "demo drape" : "second specimen";
    experiment.scene = run->fit_scene;
    experiment.scene.material = start;
    experiment.measured = run->measured.mesh;
    // Stereo noise model: the mesh is in the left camera frame, so the camera centre is the
    // origin; depth errors along the line of sight are ~4× those across it (0.91 vs 0.23 mm on
    // the seed's render).
    experiment.camera_center_m = Vector3d::Zero();
    experiment.across_over_along_noise = 0.25;
    WriteTextFileAtomically((run == &main_run ? out : out / "second") / "fit_scene.json",
                            sim::SceneToJson(experiment.scene));
    experiments.push_back(experiment);
    measured_meshes.push_back(run->measured.mesh);
  }
  const fit::FitSummary fit_summary = fit::FitMaterial(experiments, fit_options);
  fit::WriteFitJson(out / "fit.json", fit_summary, fit_options);
  datasets::WriteFitReportPng(out / "fit_report.png", fit_summary, measured_meshes);
  WriteTextFileAtomically(out / "fit_report.txt", fit::FitReportText(fit_summary));

  // The table.
  std::printf("\ndrapelab demo — %s%s%s (%.1f s)\n\n", o.scene_path.c_str(), second ? " + " : "",
              second ? o.second_scene_path.c_str() : "", Seconds(t0));
  for (const SpecimenRun* run : runs) {
    if (second) std::printf("%s\n", run == &main_run ? "specimen 1" : "specimen 2");
    std::printf("capture   depth valid %.1f%% of cloth pixels, median |depth error| %.2f mm\n",
                run->depth_valid_pct, run->median_depth_error_mm);
    std::printf("measure   %d of %d visible intersections, 3D RMS %.2f mm\n", run->found,
                run->visible, run->rms_3d_mm);
  }
  std::printf("fit       %s after %d iterations, rms residual %.2f mm%s\n\n",
              fit_summary.converged ? "converged" : "NOT converged", fit_summary.iterations,
              1e3 * fit_summary.rms_residual_m, second ? " (joint fit of both specimens)" : "");
  std::printf("%-12s %-6s %12s %12s %12s %12s %9s\n", "parameter", "unit", "true", "start",
              "estimated", "std. error", "error");
  for (const fit::ParameterEstimate& e : fit_summary.estimates) {
    const double truth_value = Get(scene.material, e.parameter);
    std::printf("%-12s %-6s %12.4g %12.4g %12.4g %12.4g %8.1f%%%s\n",
                std::string(ToString(e.parameter)).c_str(),
                e.parameter == MaterialParameter::kBendU || e.parameter == MaterialParameter::kBendV
                    ? "N·m"
                    : "N/m",
                truth_value, e.initial_si, e.value_si, e.std_error_si,
                100.0 * (e.value_si - truth_value) / truth_value,
                e.determined ? "" : "  (not determined)");
  }
  for (const std::string& w : fit_summary.warnings) std::printf("warning: %s\n", w.c_str());
  std::printf(
      "\noutputs in %s: synth/, cap.h5, mesh.h5, corners.csv, overlay.png, maps/, fit.json, "
      "fit_report.{txt,png}%s\n",
      out.string().c_str(), second ? ", second/ (the second specimen)" : "");
  return fit_summary.converged ? 0 : 1;
}

}  // namespace

void RegisterDemo(CLI::App& app, Action& action) {
  auto o = std::make_shared<DemoOptions>();
  CLI::App* sub = app.add_subcommand(
      "demo",
      "The whole pipeline on a bundled synthetic drape (synth → capture → measure → maps → fit)");
  sub->add_option("--out", o->out_dir, "output folder")->capture_default_str();
  sub->add_option("--scene", o->scene_path, "scene.json with pattern and cameras")
      ->capture_default_str();
  sub->add_option("--second-scene", o->second_scene_path,
                  "a second specimen of the same fabric, fitted jointly (\"\" for none)")
      ->capture_default_str();
  sub->add_option("--params", o->params,
                  "parameters to fit (stretch_u, stretch_v, shear, bend_u, bend_v)")
      ->capture_default_str();
  sub->add_option("--start-factor", o->start_factor,
                  "fitted parameters start at truth × f, ÷ f, × f, ... (> 0)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  sub->add_option("--seed", o->seed, "sensor-noise seed of the render")
      ->check(SeedValidator())
      ->capture_default_str();
  sub->callback([o, &action] { action = [o] { return RunDemo(*o); }; });
}

}  // namespace drapelab::apps
