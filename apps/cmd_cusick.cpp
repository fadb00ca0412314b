// drapelab cusick --capture cap.h5 --calib calib.yaml [--specimen-diameter-mm 300]
// [--disk-diameter-mm 180] [--out drape.json] [--picture shadow.png]
// The Cusick drape coefficient and node count of a drape tester seen from above, from its stereo
// capture (measure/drape_shadow.h); no printed grid needed.
#include <cmath>
#include <iomanip>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>

#include <nlohmann/json.hpp>

#include "apps/command.h"
#include "apps/scene_file.h"
#include "capture/calibration_io.h"
#include "capture/export.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "datasets/h5_store.h"
#include "fit/drape_coefficient_fit.h"
#include "measure/drape_shadow.h"
#include "sim/drape_coefficient.h"
#include "sim/scene.h"

namespace drapelab::apps {

namespace {
struct CusickArgs {
  std::string capture_path, calib_path, out_path, picture_path, silhouette_path, fit_scene_path,
      profile_path;
  double specimen_mm = 300, disk_mm = 180, resolution_mm = 0.5;
  bool capture_mask_only = false;
  int fit_specimens = 1;
};

int RunCusick(const CusickArgs& a) {
  RequireSeparateOutputs(
      {{a.capture_path, "--capture"}, {a.calib_path, "--calib"}, {a.fit_scene_path, "--fit-scene"}},
      {{a.out_path, "--out"},
       {a.picture_path, "--picture"},
       {a.profile_path, "--profile"},
       {a.silhouette_path, "--silhouette"}});
  RequireReadableFile(a.capture_path, "--capture");
  if (!a.out_path.empty()) RequireWritableOutput(a.out_path, "--out");
  if (!a.picture_path.empty()) RequireWritableOutput(a.picture_path, "--picture");
  if (!a.silhouette_path.empty()) RequireWritableOutput(a.silhouette_path, "--silhouette");
  if (!a.profile_path.empty()) RequireWritableOutput(a.profile_path, "--profile");
  measure::CaptureDrapeOptions options;
  options.specimen_diameter_m = a.specimen_mm * 1e-3;
  options.disk_diameter_m = a.disk_mm * 1e-3;
  options.resolution_m = a.resolution_mm * 1e-3;
  options.silhouette_from_colour = !a.capture_mask_only;
  options.Check();
  DRAPELAB_CHECK_INPUT(a.fit_specimens == 1 || !a.fit_scene_path.empty(),
                       "--fit-specimens needs --fit-scene");
  DRAPELAB_CHECK_INPUT(a.fit_specimens >= 1 && a.fit_specimens <= 20,
                       "--fit-specimens must be in [1, 20], got " << a.fit_specimens);
  std::optional<sim::Scene> scene;
  if (!a.fit_scene_path.empty()) {
    // The tester the scene simulates must be the one measured.
    scene = sim::LoadScene(a.fit_scene_path);
    CheckSceneFile(*scene, a.fit_scene_path);
    int disks = 0;
    const sim::Obstacle* disk = sim::TesterDisk(*scene, &disks);
    DRAPELAB_CHECK_INPUT(disk, a.fit_scene_path << ": --fit-scene needs a drape tester, a "
                                                   "scene with exactly one disk obstacle; "
                                                   "it has "
                                                << disks);
    DRAPELAB_CHECK_INPUT(scene->cloth.shape == sim::ClothShape::kDisc,
                         a.fit_scene_path << ": --fit-scene: cloth.shape must be \"disc\"");
    DRAPELAB_CHECK_INPUT(std::abs(scene->cloth.width_m * 1e3 - a.specimen_mm) <= 1.0,
                         a.fit_scene_path << ": its specimen is " << scene->cloth.width_m * 1e3
                                          << " mm across, --specimen-diameter-mm says "
                                          << a.specimen_mm << " mm");
    DRAPELAB_CHECK_INPUT(std::abs(disk->radius_m * 2e3 - a.disk_mm) <= 1.0,
                         a.fit_scene_path << ": its disk is " << disk->radius_m * 2e3
                                          << " mm across, --disk-diameter-mm says " << a.disk_mm
                                          << " mm");
    DRAPELAB_CHECK_INPUT(a.fit_specimens == 1 || scene->placement.imperfection_m > 0,
                         a.fit_scene_path
                             << ": --fit-specimens " << a.fit_specimens
                             << " needs an imperfect start (placement.imperfection_m > 0): from "
                                "the flat start every specimen drapes the same");
  }

  capture::Capture cap;
  {
    const auto file = datasets::H5File::OpenRead(a.capture_path);
    cap = datasets::ReadCapture(file);
  }
  DRAPELAB_CHECK_INPUT(!cap.mask.empty(), a.capture_path << ": no /capture/mask");
  // Before any output (drawing the silhouette found it after drape.json and --picture were
  // written).
  DRAPELAB_CHECK_INPUT(a.silhouette_path.empty() || !cap.color.empty(),
                       a.capture_path << ": no /capture/color, the image --silhouette draws on");
  DRAPELAB_CHECK_INPUT(!cap.depth.empty() || !cap.points.empty(),
                       a.capture_path << ": no /capture/depth (a --rectified capture has "
                                         "disparity only; capture with --calib)");
  const StereoCalibration calib =
      capture::ReadCalibrationYamlFor(a.calib_path, cap.mask.cols, cap.mask.rows, "the capture");

  const measure::CaptureDrape d = measure::CusickDrapeFromCapture(cap, &calib, options);

  std::ostringstream s;
  s << std::fixed << std::setprecision(3) << "Cusick drape coefficient " << d.coefficient << " ("
    << std::setprecision(1) << 100 * d.coefficient << " %), " << d.nodes
    << (d.nodes == 1 ? " node" : " nodes") << "; between " << std::setprecision(3)
    << d.coefficient_lower << " and " << d.coefficient_upper
    << " (the outline to within a pixel, and the cloth the camera cannot see below it)\n"
    << std::setprecision(4) << "  shadow " << d.shadow_area_m2 << " m² (of it " << d.filled_area_m2
    << " m² in holes the outline encloses), specimen " << d.specimen_area_m2 << " m² ("
    << std::setprecision(0) << a.specimen_mm << " mm), disk " << std::setprecision(4)
    << d.disk_area_m2 << " m² (" << std::setprecision(0) << a.disk_mm << " mm)\n"
    << std::setprecision(4) << "  flat top " << d.flat_area_m2 << " m², its plane "
    << std::setprecision(2) << d.plane_rms_m * 1e3 << " mm RMS, " << std::setprecision(3)
    << d.plane_point_m.norm() << " m from the camera, tilted " << std::setprecision(1)
    << std::acos(std::min(1.0, std::abs(d.plane_normal.z()))) * 180 / M_PI
    << "° from its view axis\n"
    << "  silhouette " << d.cloth_pixels << " pixels (" << d.pixels_from_colour
    << " of them from the colour image beyond the capture's mask), " << std::setprecision(1)
    << 100.0 * d.pixels_with_depth / std::max<int64_t>(1, d.cloth_pixels)
    << " % with depth of their own, " << d.pixels_off_specimen
    << " outside the specimen's space left out\n"
    << std::setprecision(1) << "  profile: radius " << d.radius_min_m * 1e3 << "–"
    << d.radius_max_m * 1e3 << " mm, mean " << d.radius_mean_m * 1e3 << " mm\n"
    << std::setprecision(4) << "  outline " << d.outline_length_m << " m long: ± "
    << d.outline_uncertainty_m2 << " m² for a pixel, and at most " << d.hidden_area_bound_m2
    << " m² hidden below it\n";
  std::cout << s.str();
  if (!d.warning.empty()) std::cerr << "warning: " << d.warning << "\n";

  std::optional<fit::BendingFromDc> bending;
  if (scene) {
    fit::BendingFromDcOptions fo;
    fo.specimens = a.fit_specimens;
    fo.progress = [](int n, double factor, double dc) {
      std::cerr << "  static drape " << n << ": bending × " << std::setprecision(4) << factor
                << " → DC " << std::fixed << std::setprecision(4) << dc << std::defaultfloat
                << "\n";
    };
    std::cerr << "bending rigidity from the DC: static drapes of " << a.fit_scene_path;
    if (a.fit_specimens > 1)
      std::cerr << ", " << a.fit_specimens << " specimens per rigidity (imperfection seeds "
                << scene->placement.imperfection_seed << "–"
                << scene->placement.imperfection_seed + a.fit_specimens - 1 << ")";
    std::cerr << "\n";
    bending = fit::FitBendingToDrapeCoefficient(*scene, d.coefficient, d.coefficient_lower,
                                                d.coefficient_upper, fo);
    std::ostringstream b;
    b << std::setprecision(3) << "bending rigidity bend_u " << bending->bend_u_Nm << " N·m, bend_v "
      << bending->bend_v_Nm << " N·m (" << bending->factor << " × " << a.fit_scene_path
      << "'s); between " << bending->factor_lower << " and " << bending->factor_upper
      << " × (the DC's interval and the drapes' scatter, ± " << std::fixed << std::setprecision(4)
      << bending->dc_scatter << " in DC";
    if (bending->specimens > 1)
      b << " for a mean of " << bending->specimens << ", ± " << bending->dc_specimen_sd
        << " for one specimen";
    b << ")"
      << (bending->lower_at_bound || bending->upper_at_bound ? ", an end at the search's bound"
                                                             : "")
      << "; " << bending->drapes << " static drapes";
    if (bending->specimens > 1)
      b << " (" << bending->solves << " rigidities × " << bending->specimens << " specimens)";
    b << "\n";
    if (bending->specimens > 1) {
      b << "  at that rigidity: DC " << std::setprecision(3) << bending->dc_at_factor
        << " (mean); specimens";
      for (const auto& [dc, nodes] : bending->specimens_at_factor)
        b << " " << dc << " (" << nodes << " nodes)";
      b << "\n";
    }
    std::cout << b.str();
  }

  if (!a.out_path.empty()) {
    nlohmann::json j;
    j["cusick_drape_coefficient"] = d.coefficient;
    j["cusick_drape_coefficient_lower"] = d.coefficient_lower;
    j["cusick_drape_coefficient_upper"] = d.coefficient_upper;
    j["outline_length_m"] = d.outline_length_m;
    j["outline_uncertainty_m2"] = d.outline_uncertainty_m2;
    j["hidden_area_bound_m2"] = d.hidden_area_bound_m2;
    j["nodes"] = d.nodes;
    j["radius_mean_m"] = d.radius_mean_m;
    j["radius_min_m"] = d.radius_min_m;
    j["radius_max_m"] = d.radius_max_m;
    j["shadow_area_m2"] = d.shadow_area_m2;
    j["shadow_filled_area_m2"] = d.filled_area_m2;
    j["specimen_area_m2"] = d.specimen_area_m2;
    j["disk_area_m2"] = d.disk_area_m2;
    j["specimen_diameter_m"] = options.specimen_diameter_m;
    j["disk_diameter_m"] = options.disk_diameter_m;
    j["resolution_m"] = d.shadow.cell_m;
    j["plane"] = {{"point_m", {d.plane_point_m.x(), d.plane_point_m.y(), d.plane_point_m.z()}},
                  {"normal", {d.plane_normal.x(), d.plane_normal.y(), d.plane_normal.z()}},
                  {"rms_m", d.plane_rms_m},
                  {"flat_area_m2", d.flat_area_m2}};
    j["cloth_pixels"] = d.cloth_pixels;
    j["pixels_with_depth"] = d.pixels_with_depth;
    j["pixels_from_colour"] = d.pixels_from_colour;
    j["pixels_off_specimen"] = d.pixels_off_specimen;
    j["warning"] = d.warning;
    j["capture"] = a.capture_path;
    if (bending) {
      j["bending_fit"] = {{"scene", a.fit_scene_path},
                          {"factor", bending->factor},
                          {"bend_u_Nm", bending->bend_u_Nm},
                          {"bend_v_Nm", bending->bend_v_Nm},
                          {"factor_lower", bending->factor_lower},
                          {"factor_upper", bending->factor_upper},
                          {"lower_at_bound", bending->lower_at_bound},
                          {"upper_at_bound", bending->upper_at_bound},
                          {"dc_scatter", bending->dc_scatter},
                          {"dc_at_factor", bending->dc_at_factor},
                          {"nodes_at_factor", bending->nodes_at_factor},
                          {"specimens", bending->specimens},
                          {"dc_specimen_sd", bending->dc_specimen_sd},
                          {"rigidities_solved", bending->solves},
                          {"static_drapes", bending->drapes}};
      nlohmann::json at = nlohmann::json::array();
      for (const auto& [dc, nodes] : bending->specimens_at_factor)
        at.push_back({{"dc", dc}, {"nodes", nodes}});
      j["bending_fit"]["specimens_at_factor"] = at;
    }
    WriteTextFileAtomically(a.out_path, j.dump(2) + "\n");
    std::cout << "wrote " << a.out_path << "\n";
  }
  if (!a.picture_path.empty()) {
    capture::WritePngAtomic(a.picture_path, measure::DrawCaptureDrape(d));
    std::cout << "wrote " << a.picture_path << "\n";
  }
  if (!a.profile_path.empty()) {
    std::ostringstream csv;
    csv << "angle_deg,radius_m\n" << std::setprecision(9);
    for (int k = 0; k < static_cast<int>(d.radius_profile_m.size()); ++k)
      csv << k + 0.5 << "," << d.radius_profile_m[k] << "\n";
    WriteTextFileAtomically(a.profile_path, csv.str());
    std::cout << "wrote " << a.profile_path << "\n";
  }
  if (!a.silhouette_path.empty()) {
    capture::WritePngAtomic(a.silhouette_path, measure::DrawSilhouette(cap, d));
    std::cout << "wrote " << a.silhouette_path << "\n";
  }
  return 0;
}
}  // namespace

void RegisterCusick(CLI::App& app, Action& action) {
  auto a = std::make_shared<CusickArgs>();
  CLI::App* sub = app.add_subcommand(
      "cusick",
      "Cusick drape coefficient and nodes of a drape tester seen from above, from its capture "
      "(no printed grid needed; docs/cusick.md)");
  sub->add_option("--capture", a->capture_path, "cap.h5 (capture output: depth and cloth mask)")
      ->required();
  sub->add_option("--calib", a->calib_path,
                  "calib.yaml the capture was made with (its left camera places every pixel of "
                  "the silhouette, also those without depth)")
      ->required();
  sub->add_option("--specimen-diameter-mm", a->specimen_mm,
                  "the flat specimen's diameter, mm (ISO 9073-9: 300)")
      ->capture_default_str();
  sub->add_option("--disk-diameter-mm", a->disk_mm,
                  "the support disk's diameter, mm (ISO 9073-9: 180)")
      ->capture_default_str();
  sub->add_option("--resolution-mm", a->resolution_mm, "the shadow raster's cell, mm")
      ->capture_default_str();
  sub->add_flag("--capture-mask-only", a->capture_mask_only,
                "measure the capture's mask alone (a hand-drawn capture --mask that leaves the "
                "tester's parts out), without the colour silhouette and its outline");
  sub->add_option("--fit-scene", a->fit_scene_path,
                  "scene.json of the tester (a disc on one disk): also estimate the bending "
                  "rigidity (bend_u and bend_v of the scene, scaled together) whose static drape "
                  "has the measured DC");
  sub->add_option("--fit-specimens", a->fit_specimens,
                  "static drapes per rigidity for --fit-scene, from consecutive "
                  "placement.imperfection_seed values (needs placement.imperfection_m > 0); the "
                  "fit runs through their mean DC, as a test averages its specimens")
      ->capture_default_str();
  sub->add_option("--out", a->out_path, "drape.json: the coefficient, areas, nodes and plane");
  sub->add_option("--picture", a->picture_path,
                  "PNG top view: the shadow with the disk's and the specimen's circles");
  sub->add_option("--profile", a->profile_path,
                  "CSV angle_deg,radius_m: the outline's radius about the flat top's centre in "
                  "1° sectors, from the camera's x axis towards image-up (the drape profile)");
  sub->add_option("--silhouette", a->silhouette_path,
                  "PNG: the left image with the measured silhouette outlined (magenta; the "
                  "capture's mask in green)");
  sub->callback([a, &action] { action = [a] { return RunCusick(*a); }; });
}

}  // namespace drapelab::apps
