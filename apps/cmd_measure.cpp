// drapelab measure: grid detection on a capture → labelled corners → uv-xyz mesh (docs/measure.md).
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "apps/command.h"
#include "capture/calibration_io.h"
#include "capture/export.h"
#include "capture/image_io.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/grid_spec.h"
#include "datasets/h5_store.h"
#include "measure/measure_capture.h"

namespace drapelab::apps {

namespace {

struct MeasureArgs {
  std::string capture_path, grid = "21x25", out_path, csv_path, overlay_path, right_path,
                            calib_path;
  std::string overrides_path, channel = "auto", heightfield_path, debug_dir;
  std::string cloth_axes = "right,up";
  double pitch_mm = 20.0, pitch_v_mm = 0.0;
  std::vector<double> origin_mm = {0.0, 0.0};
  bool store_uv = false;
  bool left_only = false;
  bool no_template_fit = false;
  int heightfield_step_px = 2;
};

int RunMeasure(const MeasureArgs& a) {
  // Every output is checked before the work: a mistyped later path must not leave the earlier
  // outputs written and the command failed. No output may be an input or another output (the
  // capture is rewritten by --store-uv on purpose, after everything else is written).
  std::vector<PathOption> outputs = {{a.out_path, "--out"},
                                     {a.csv_path, "--csv"},
                                     {a.overlay_path, "--overlay"},
                                     {a.heightfield_path, "--heightfield"}};
  if (std::filesystem::path(a.heightfield_path).extension() == ".obj") {
    // An .obj heightfield also writes its material and texture beside it.
    std::filesystem::path mtl = a.heightfield_path, png = a.heightfield_path;
    outputs.push_back({mtl.replace_extension(".mtl"), "--heightfield (its .mtl)"});
    outputs.push_back({png.replace_extension(".png"), "--heightfield (its texture .png)"});
  }
  RequireSeparateOutputs({{a.capture_path, "--capture"},
                          {a.right_path, "--right"},
                          {a.calib_path, "--calib"},
                          {a.overrides_path, "--overrides"}},
                         outputs, {{a.debug_dir, "--debug-dir"}});
  RequireWritableOutput(a.out_path, "--out");
  if (!a.csv_path.empty()) RequireWritableOutput(a.csv_path, "--csv");
  if (!a.overlay_path.empty()) RequireWritableOutput(a.overlay_path, "--overlay");
  if (!a.heightfield_path.empty()) {
    RequireWritableOutput(a.heightfield_path, "--heightfield");
    const std::string ext = std::filesystem::path(a.heightfield_path).extension().string();
    DRAPELAB_CHECK_INPUT(ext == ".ply" || ext == ".obj",
                         a.heightfield_path << ": --heightfield must end in .ply or .obj");
    // (Checked when the heightfield was written, after mesh.h5.)
    DRAPELAB_CHECK_INPUT(
        a.heightfield_step_px >= 1,
        "--heightfield-step-px: expected ≥ 1 pixel, got " << a.heightfield_step_px);
  }
  if (!a.debug_dir.empty()) RequireWritableFolder(a.debug_dir, "--debug-dir");
  RequireReadableFile(a.capture_path, "--capture");
  if (a.store_uv) RequireWritableOutput(a.capture_path, "--capture (rewritten by --store-uv)");
  DRAPELAB_CHECK_INPUT(a.origin_mm.size() == 2, "--grid-origin-mm: expected two values U,V");
  // No cloth's grid starts a kilometre away (-1e300 rounded the pitch away: it wrote a mesh whose
  // every triangle has zero rest area).
  for (const double origin_mm : a.origin_mm)
    DRAPELAB_CHECK_INPUT(std::isfinite(origin_mm) && std::abs(origin_mm) <= 1e6,
                         "--grid-origin-mm: expected finite values within ±1e6 mm, got "
                             << a.origin_mm[0] << "," << a.origin_mm[1]);
  // A printed grid's pitch is millimetres to centimetres; 0 for --pitch-v-mm means "as u".
  DRAPELAB_CHECK_INPUT(a.pitch_mm > 0 && a.pitch_mm <= 1000,
                       "--pitch-mm: expected a grid pitch in (0, 1000] mm, got " << a.pitch_mm);
  DRAPELAB_CHECK_INPUT(
      a.pitch_v_mm == 0 || (a.pitch_v_mm > 0 && a.pitch_v_mm <= 1000),
      "--pitch-v-mm: expected a grid pitch in (0, 1000] mm (or 0: as --pitch-mm), got "
          << a.pitch_v_mm);
  // A pitch of 1e-300 mm squared is no area at all.
  constexpr double kMinPitchMm = 0.01;
  DRAPELAB_CHECK_INPUT(a.pitch_mm >= kMinPitchMm, "--pitch-mm: expected a grid pitch of at least "
                                                      << kMinPitchMm << " mm, got " << a.pitch_mm);
  DRAPELAB_CHECK_INPUT(a.pitch_v_mm == 0 || a.pitch_v_mm >= kMinPitchMm,
                       "--pitch-v-mm: expected a grid pitch of at least "
                           << kMinPitchMm << " mm (or 0: as --pitch-mm), got " << a.pitch_v_mm);
  GridSpec grid = GridSpec::Parse(a.grid, a.pitch_mm * 1e-3,
                                  (a.pitch_v_mm > 0 ? a.pitch_v_mm : a.pitch_mm) * 1e-3);
  grid.origin_uv_m = Vector2d(a.origin_mm[0] * 1e-3, a.origin_mm[1] * 1e-3);
  grid.Validate("--grid/--pitch-mm");

  capture::Capture cap;
  {
    const auto file = datasets::H5File::OpenRead(a.capture_path);
    cap = datasets::ReadCapture(file);
  }
  DRAPELAB_CHECK_INPUT(!cap.color.empty(), a.capture_path << ": no /capture/color");
  // A step as large as the image wrote a heightfield of no vertex (exit 0).
  DRAPELAB_CHECK_INPUT(a.heightfield_path.empty() ||
                           a.heightfield_step_px < std::min(cap.color.cols, cap.color.rows),
                       "--heightfield-step-px: " << a.heightfield_step_px
                                                 << " px leaves no mesh on the " << cap.color.cols
                                                 << "×" << cap.color.rows << " capture "
                                                 << a.capture_path);
  std::optional<StereoCalibration> calib;
  if (!a.calib_path.empty())
    calib = capture::ReadCalibrationYamlFor(a.calib_path, cap.color.cols, cap.color.rows,
                                            "the capture");
  DRAPELAB_CHECK_INPUT(
      calib || !cap.points.empty(),
      a.capture_path << ": has no /capture/points; give --calib to back-project the depth map");
  cv::Mat right;
  if (!a.right_path.empty()) {
    RequireReadableFile(a.right_path, "--right");
    DRAPELAB_CHECK_INPUT(calib, "--right needs --calib (triangulation)");
    right = capture::ReadImage(a.right_path, capture::ImageReadMode::kColor);
    // Another camera's or a resized image found no corners and measured from the depth map alone.
    DRAPELAB_CHECK_INPUT(right.cols == calib->image_width && right.rows == calib->image_height,
                         a.right_path << ": --right image is " << right.cols << "×" << right.rows
                                      << ", " << a.calib_path << " is for " << calib->image_width
                                      << "×" << calib->image_height << " images");
  }
  measure::MeasureOptions options;
  options.detection.squares.channel = measure::LineChannelFromString(a.channel, "--channel");
  options.cloth_axes = measure::ClothAxes::Parse(a.cloth_axes, "--cloth-axes");
  if (!a.overrides_path.empty()) options.overrides = measure::ReadLabelOverrides(a.overrides_path);
  options.transfer_right_only = !a.left_only;
  options.detection.corners.template_fit.enabled = !a.no_template_fit;
  options.detection.corners.template_fit.refine_border = !a.no_template_fit;

  const measure::MeasureResult result =
      measure::MeasureCapture(cap, grid, right, calib ? &*calib : nullptr, options);
  int valid = 0;
  for (int k = 0; k < result.mesh.num_vertices(); ++k) valid += result.mesh.valid(k);
  if (valid == 0) {
    throw FailureError("no corner has a 3D position (no right-image match and no valid depth): " +
                       result.BriefReport());
  }

  if (!a.debug_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(a.debug_dir, ec);
    DRAPELAB_CHECK_INPUT(std::filesystem::is_directory(a.debug_dir),
                         a.debug_dir << ": --debug-dir cannot be created: " << ec.message());
    const std::filesystem::path d = a.debug_dir;
    capture::WritePngAtomic(d / "response.png", result.left.squares.response);
    capture::WritePngAtomic(d / "squares.png",
                            measure::DrawSquares(cap.color, result.left.squares));
    capture::WritePngAtomic(d / "corners.png", measure::DrawDetection(cap.color, result.left));
    WriteTextFileAtomically(d / "not_placed.csv", result.left.NotPlacedCsv());
    if (result.right)
      capture::WritePngAtomic(d / "right_corners.png",
                              measure::DrawDetection(right, *result.right));
  }
  datasets::WriteMeshFile(a.out_path, result.mesh);
  if (!a.csv_path.empty()) measure::WriteCornersCsv(a.csv_path, grid, result.corners);
  if (!a.overlay_path.empty())
    capture::WritePngAtomic(a.overlay_path, measure::DrawOverlay(cap.color, result));
  if (!a.heightfield_path.empty()) {
    measure::WriteHeightfieldMesh(a.heightfield_path, cap, calib ? &*calib : nullptr,
                                  a.heightfield_step_px);
  }
  if (a.store_uv) {
    cv::Mat uv[2];
    cv::split(result.uv, uv);
    auto file = datasets::H5File::Create(a.capture_path);
    datasets::WriteCapture(file, cap);
    file.WriteImage("/capture/uv/u", uv[0], "m");
    file.WriteImage("/capture/uv/v", uv[1], "m");
    file.SetAttribute(
        "/capture/uv", "description",
        std::string(
            "dense rest (u,v) per left-image pixel from drapelab measure; NaN off the grid"));
    file.Commit();
  }
  for (const std::string& w : result.warnings) std::cerr << "warning: " << w << "\n";
  std::cout << result.BriefReport() << "\nmesh: " << valid << " of " << result.mesh.num_vertices()
            << " grid intersections measured → " << a.out_path << "\n";
  return 0;
}

}  // namespace

void RegisterMeasure(CLI::App& app, Action& action) {
  auto args = std::make_shared<MeasureArgs>();
  CLI::App* sub = app.add_subcommand(
      "measure",
      "Detect the printed grid on a capture, label its intersections and build the uv-xyz mesh");
  sub->add_option("--capture", args->capture_path, "cap.h5 from drapelab capture")->required();
  sub->add_option("--grid", args->grid, "grid intersections U x V, e.g. 21x25")->required();
  sub->add_option("--pitch-mm", args->pitch_mm, "grid line spacing along u (and v), mm")
      ->required();
  sub->add_option("--pitch-v-mm", args->pitch_v_mm, "grid line spacing along v if different, mm");
  sub->add_option("--grid-origin-mm", args->origin_mm,
                  "rest uv of intersection (0,0) on the cloth, mm (U V)")
      ->expected(2)
      ->delimiter(',');
  sub->add_option("--cloth-axes", args->cloth_axes,
                  "image directions of the cloth's +u and +v (right, up, left, down), e.g. up,left "
                  "for a specimen hung turned 90° anticlockwise; labels and uv are the cloth's own")
      ->capture_default_str();
  sub->add_option("--out", args->out_path, "mesh.h5 output (/mesh/{uv,xyz,valid,ij,triangles})")
      ->required();
  sub->add_option("--csv", args->csv_path, "corners.csv output (i,j,u_m,v_m,px,py,x_m,y_m,z_m)");
  sub->add_option("--overlay", args->overlay_path,
                  "PNG: squares, corners and labels drawn on the image");
  sub->add_option("--right", args->right_path,
                  "original right image: triangulate corners matched by (i,j)");
  sub->add_option("--calib", args->calib_path,
                  "calib.yaml (needed for --right and to back-project depth)");
  sub->add_option("--overrides", args->overrides_path,
                  "JSON {\"reject\": [[i,j]], \"relabel\": [{\"from\": [i,j], \"to\": [i,j]}], "
                  "\"shift\": [di,dj], \"anchor\": {\"px\": [x,y], \"ij\": [i,j]}} (anchor: "
                  "the intersection nearest the left image's pixel (x,y) is (i,j), for a grid "
                  "that shows no border)");
  sub->add_option("--channel", args->channel, "grid-line channel: auto, red, green, blue, gray")
      ->capture_default_str();
  sub->add_option("--heightfield", args->heightfield_path,
                  "textured heightfield mesh of the depth map (.ply with vertex colours, or .obj + "
                  ".mtl + .png)");
  sub->add_option("--heightfield-step-px", args->heightfield_step_px,
                  "heightfield vertex spacing, pixels")
      ->capture_default_str();
  sub->add_flag(
      "--store-uv", args->store_uv,
      "store the dense (u,v) image in the capture file (/capture/uv/{u,v}; rewrites cap.h5)");
  sub->add_flag("--no-right-only", args->left_only,
                "do not place intersections only the right image shows in the left image (through "
                "the depth map); by default they are, with --right");
  sub->add_flag("--no-template-fit", args->no_template_fit,
                "do not fit the grid's picture (docs/measure.md, Template fit): by default it "
                "places the intersections the line fits leave, in the left image, and refines "
                "the border corners, in both");
  sub->add_option("--debug-dir", args->debug_dir,
                  "write each stage's debug image here, and not_placed.csv (the intersections "
                  "without a corner and why)");
  sub->callback([&action, args] { action = [args]() -> int { return RunMeasure(*args); }; });
}

}  // namespace drapelab::apps
