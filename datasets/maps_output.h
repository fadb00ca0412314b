#pragma once
/// The products of `drapelab maps`: pictures, a coloured PLY, stats.csv and maps.h5 for the
/// stretch/shear/bend maps of a cloth (sim/maps.h). Layout of maps.h5: datasets/SCHEMA.md.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/cloth_mesh.h"
#include "core/material.h"
#include "core/stereo_calibration.h"
#include "sim/maps.h"

namespace drapelab::datasets {

struct MapsOutputOptions {
  int uv_image_width_px = 900;  ///< width of the uv-layout pictures, pixels
  /// Camera image for the image-space overlays (CV_8UC3 BGR, the capture's colour image) and the
  /// camera that sees the mesh (mesh xyz in its frame). Both or neither.
  cv::Mat image;
  std::optional<CameraIntrinsics> camera;
  std::string source;  ///< where the mesh came from (an attribute)
};

/// What was written, relative to the output folder.
struct MapsOutputSummary {
  std::vector<std::string> files;
  std::vector<sim::MapStatistics> statistics;
};

/// Writes into folder `out_dir` (created if missing):
///  - `<quantity>_uv.png` per map: the flat cloth layout with a colour bar (strain_u_pct,
///    strain_v_pct, shear_deg, curvature_u_1_m, curvature_v_1_m, and energy densities with a
///    material), and `<quantity>_image.png` overlays when an image and camera are given;
///  - `maps.ply`: the mesh with per-face scalars and per-face colours (strain_u by default);
///  - `stats.csv`: `quantity,unit,mean,std,min,p05,p50,p95,max`;
///  - `maps.h5`: /mesh plus /maps/<quantity> arrays (per triangle, per vertex, per hinge).
/// Everything is first written to a temporary folder beside `out_dir`, then moved in, so a
/// failure leaves no partial set of outputs. A quantity with no finite value at all (curvature
/// of a mesh without an interior edge: one triangle) is an InputError naming options.source and
/// the quantity, before anything is written: stats.csv never holds a row of NaN.
MapsOutputSummary WriteMapsOutput(const std::filesystem::path& out_dir, const ClothMesh& mesh,
                                  const sim::ClothMaps& maps,
                                  const MapsOutputOptions& options = {});

/// Reads a material from JSON: either an object with the scene's material keys
/// (`density_kg_m2`, `stretch_u_N_m`, `stretch_v_N_m`, `shear_N_m`, `bend_u_Nm`, `bend_v_Nm`;
/// missing keys keep Material's defaults) or any object with such a `material` member (scene.json,
/// fit.json). Unknown material keys are an InputError naming the key and file.
Material ReadMaterialJson(const std::filesystem::path& path);

}  // namespace drapelab::datasets
