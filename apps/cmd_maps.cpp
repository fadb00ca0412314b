// drapelab maps --mesh mesh.h5 --out DIR [--material material.json] [--capture cap.h5] [--calib
// calib.yaml] Stretch, shear and bend maps of a measured or simulated cloth (sim/maps.h,
// datasets/maps_output.h).
#include <filesystem>
#include <iostream>
#include <memory>

#include <opencv2/imgproc.hpp>

#include "apps/command.h"
#include "capture/calibration_io.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "datasets/figures.h"
#include "datasets/h5_store.h"
#include "datasets/maps_output.h"
#include "sim/maps.h"

namespace drapelab::apps {

namespace {
struct MapsOptions {
  std::string mesh_path;
  std::string out_dir;
  std::string material_path;
  std::string capture_path;
  std::string calib_path;
};

/// Removes the folders a failed command created for its output `dir`, from `dir` up to (not
/// including) `existing`, the nearest folder above it that existed before: each only while it is
/// still empty (std::filesystem::remove removes no folder with files in it).
void RemoveCreatedEmptyFolders(const std::filesystem::path& dir,
                               const std::filesystem::path& existing) {
  std::error_code ec;
  for (std::filesystem::path p = dir; !p.empty() && p != existing && p != p.parent_path();
       p = p.parent_path()) {
    if (!std::filesystem::is_directory(p, ec) || !std::filesystem::is_empty(p, ec) || ec) return;
    if (!std::filesystem::remove(p, ec)) return;
  }
}

int RunMaps(const MapsOptions& o) {
  RequireSeparateOutputs({{o.mesh_path, "--mesh"},
                          {o.material_path, "--material"},
                          {o.capture_path, "--capture"},
                          {o.calib_path, "--calib"}},
                         {}, {{o.out_dir, "--out"}});
  RequireWritableFolder(o.out_dir, "--out");
  DRAPELAB_CHECK_INPUT(o.calib_path.empty() || !o.capture_path.empty(),
                       "--calib places the mesh in the --capture image: give --capture cap.h5 too");
  const ClothMesh mesh = datasets::ReadMeshFile(o.mesh_path);
  std::optional<Material> material;
  if (!o.material_path.empty()) material = datasets::ReadMaterialJson(o.material_path);
  const sim::ClothMaps maps = sim::ComputeClothMaps(mesh, material, o.mesh_path);
  if (maps.num_valid_triangles == 0 && maps.num_collapsed_triangles > 0) {
    throw FailureError(o.mesh_path + ": all " + std::to_string(maps.num_collapsed_triangles) +
                       " measured triangles have no area in 3D (their corners at one point or "
                       "on one line): the mesh's xyz do not describe a surface");
  }
  if (maps.num_valid_triangles == 0) {
    throw FailureError(o.mesh_path +
                       ": no triangle has three valid vertices, so there is nothing to map");
  }
  if (maps.num_collapsed_triangles > 0) {
    std::cerr << "warning: " << o.mesh_path << ": " << maps.num_collapsed_triangles
              << " measured triangles have no area in 3D and are left out of the maps\n";
  }

  datasets::MapsOutputOptions options;
  options.source = o.mesh_path;
  if (!o.capture_path.empty()) {
    const datasets::H5File file = datasets::H5File::OpenRead(o.capture_path);
    const capture::Capture cap = datasets::ReadCapture(file);
    options.image = cap.color;
    if (!o.calib_path.empty()) {
      const StereoCalibration calib = capture::ReadCalibrationYamlFor(
          o.calib_path, cap.color.cols, cap.color.rows, o.capture_path);
      options.camera = calib.left;
    } else {
      CameraIntrinsics camera;
      double rms_px = 0.0;
      DRAPELAB_CHECK_INPUT(!cap.points.empty(),
                           o.capture_path
                               << ": has no /capture/points to place the mesh in the image; "
                                  "give --calib calib.yaml");
      DRAPELAB_CHECK_INPUT(datasets::EstimateIntrinsicsFromPoints(cap.points, &camera, &rms_px),
                           o.capture_path
                               << ": /capture/points is not an organised pinhole point cloud "
                                  "(fit RMS "
                               << rms_px << " px); give --calib calib.yaml");
      options.camera = camera;
    }
  }
  // The nearest folder of --out that exists now: a failed write (a full disk) removes the empty
  // folders it created below it, and leaves none behind.
  std::error_code ec;
  std::filesystem::path existing = o.out_dir;
  while (!existing.empty() && !std::filesystem::exists(existing, ec)) {
    const std::filesystem::path parent = existing.parent_path();
    if (parent == existing) break;
    existing = parent;
  }
  datasets::MapsOutputSummary summary;
  try {
    summary = datasets::WriteMapsOutput(o.out_dir, mesh, maps, options);
  } catch (...) {
    RemoveCreatedEmptyFolders(o.out_dir, existing);
    throw;
  }
  std::cout << "maps of " << o.mesh_path << ": " << maps.num_valid_triangles << " of "
            << mesh.num_triangles() << " triangles measured\n";
  std::cout << "quantity             unit       mean        p05        p50        p95\n";
  for (const auto& s : summary.statistics) {
    std::printf("%-20s %-6s %10.4g %10.4g %10.4g %10.4g\n", s.quantity.c_str(), s.unit.c_str(),
                s.mean, s.p05, s.p50, s.p95);
  }
  std::cout << "wrote " << summary.files.size() << " files to " << o.out_dir << "\n";
  return 0;
}
}  // namespace

void RegisterMaps(CLI::App& app, Action& action) {
  auto o = std::make_shared<MapsOptions>();
  CLI::App* sub = app.add_subcommand("maps",
                                     "Stretch, shear and bend maps of a measured or simulated "
                                     "cloth (pictures, PLY, stats.csv, maps.h5)");
  sub->add_option("--mesh", o->mesh_path,
                  "mesh.h5 (measure output) or any file with /mesh (truth.h5, result.h5)")
      ->required();
  sub->add_option("--out", o->out_dir, "output folder")->required();
  sub->add_option(
      "--material", o->material_path,
      "material JSON (scene.json, fit.json or the material keys) for energy-density maps");
  sub->add_option("--capture", o->capture_path,
                  "cap.h5 whose colour image the maps are drawn over");
  sub->add_option("--calib", o->calib_path,
                  "calib.yaml (left camera) to place the mesh in the capture image");
  sub->callback([o, &action] { action = [o] { return RunMaps(*o); }; });
}

}  // namespace drapelab::apps
