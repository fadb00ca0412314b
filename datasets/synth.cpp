#include "datasets/synth.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <sstream>
#include <system_error>
#include <unistd.h>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "capture/calibration_io.h"
#include "capture/image_io.h"
#include "core/error.h"
#include "datasets/h5_store.h"

namespace drapelab::datasets {

namespace {

using Json = nlohmann::json;

/// Reads one JSON object; every key must be in `allowed` (unknown keys are InputErrors naming
/// the key path and the allowed names).
class Reader {
 public:
  Reader(const Json& json, std::string path, std::string what, std::vector<std::string> allowed)
      : json_(json), path_(std::move(path)), what_(std::move(what)) {
    DRAPELAB_CHECK_INPUT(json_.is_object(), what_ << ": " << path_ << ": expected a JSON object");
    for (const auto& item : json_.items()) {
      if (std::find(allowed.begin(), allowed.end(), item.key()) != allowed.end()) continue;
      std::ostringstream m;
      m << what_ << ": " << Key(item.key()) << ": unknown key (allowed: ";
      for (size_t k = 0; k < allowed.size(); ++k) m << (k ? ", " : "") << allowed[k];
      m << ")";
      throw InputError(m.str());
    }
  }
  bool Has(const std::string& key) const { return json_.contains(key); }
  std::string Key(const std::string& key) const { return path_ + "." + key; }
  const Json& At(const std::string& key) const { return json_.at(key); }

  double Number(const std::string& key, double fallback) const {
    if (!Has(key)) return fallback;
    const Json& j = At(key);
    DRAPELAB_CHECK_INPUT(j.is_number(), what_ << ": " << Key(key) << ": expected a number");
    const double v = j.get<double>();
    DRAPELAB_CHECK_INPUT(std::isfinite(v), what_ << ": " << Key(key) << ": must be finite");
    return v;
  }
  int Integer(const std::string& key, int fallback) const {
    if (!Has(key)) return fallback;
    const Json& j = At(key);
    DRAPELAB_CHECK_INPUT(j.is_number_integer(),
                         what_ << ": " << Key(key) << ": expected an integer");
    return j.get<int>();
  }
  bool Bool(const std::string& key, bool fallback) const {
    if (!Has(key)) return fallback;
    DRAPELAB_CHECK_INPUT(At(key).is_boolean(),
                         what_ << ": " << Key(key) << ": expected true or false");
    return At(key).get<bool>();
  }
  std::string String(const std::string& key, const std::string& fallback) const {
    if (!Has(key)) return fallback;
    DRAPELAB_CHECK_INPUT(At(key).is_string(), what_ << ": " << Key(key) << ": expected a string");
    return At(key).get<std::string>();
  }
  Eigen::VectorXd Numbers(const std::string& key, const std::vector<int>& sizes) const {
    const Json& j = At(key);
    bool ok = j.is_array() &&
              std::find(sizes.begin(), sizes.end(), static_cast<int>(j.size())) != sizes.end();
    Eigen::VectorXd v(ok ? j.size() : 0);
    for (size_t k = 0; ok && k < j.size(); ++k) {
      ok = j[k].is_number() && std::isfinite(j[k].get<double>());
      if (ok) v[k] = j[k].get<double>();
    }
    std::ostringstream sizes_text;
    for (size_t k = 0; k < sizes.size(); ++k) sizes_text << (k ? " or " : "") << sizes[k];
    DRAPELAB_CHECK_INPUT(ok, what_ << ": " << Key(key) << ": expected an array of "
                                   << sizes_text.str() << " finite numbers");
    return v;
  }
  Vector3d Vec3(const std::string& key, const Vector3d& fallback) const {
    return Has(key) ? Vector3d(Numbers(key, {3})) : fallback;
  }
  Vector2d Vec2(const std::string& key, const Vector2d& fallback) const {
    return Has(key) ? Vector2d(Numbers(key, {2})) : fallback;
  }
  /// A colour given as [r, g, b] in [0, 1], returned in BGR order.
  Vector3d Rgb(const std::string& key, const Vector3d& fallback_bgr) const {
    if (!Has(key)) return fallback_bgr;
    const Vector3d rgb = Numbers(key, {3});
    DRAPELAB_CHECK_INPUT(rgb.minCoeff() >= 0 && rgb.maxCoeff() <= 1,
                         what_ << ": " << Key(key) << ": colour components must be in [0, 1]");
    return Vector3d(rgb[2], rgb[1], rgb[0]);
  }
  Reader Child(const std::string& key, std::vector<std::string> allowed) const {
    return Reader(At(key), Key(key), what_, std::move(allowed));
  }
  const std::string& what() const { return what_; }

 private:
  const Json& json_;
  std::string path_, what_;
};

Json ParseObject(const std::string& text, const std::string& what, const std::string& name) {
  if (text.empty()) return Json::object();
  try {
    return Json::parse(text);
  } catch (const Json::exception& e) {
    throw InputError(what + ": " + name + ": invalid JSON: " + e.what());
  }
}

Json RgbJson(const Vector3d& bgr) {
  return Json::array({bgr[2], bgr[1], bgr[0]});
}

Json PatternToJson(const Pattern& p) {
  Json stripes = Json::array();
  for (const Stripe& s : p.stripes)
    stripes.push_back({{"center_m", s.center_m}, {"width_m", s.width_m}});
  return {{"type", std::string(ToString(p.type))},
          {"grid", {p.grid.num_u, p.grid.num_v}},
          {"pitch_u_m", p.grid.pitch_u_m},
          {"pitch_v_m", p.grid.pitch_v_m},
          {"origin_m", {p.grid.origin_uv_m.x(), p.grid.origin_uv_m.y()}},
          {"line_width_m", p.line_width_m},
          {"yellow_grid", p.yellow_grid},
          {"yellow_line_width_m", p.yellow_line_width_m},
          {"stripe_direction", std::string(1, p.stripe_direction)},
          {"stripes", stripes},
          {"cloth_rgb", RgbJson(p.cloth_bgr)},
          {"line_rgb", RgbJson(p.line_bgr)},
          {"yellow_rgb", RgbJson(p.yellow_bgr)},
          {"dark_rgb", RgbJson(p.dark_bgr)},
          {"fluff",
           {{"amplitude", p.fluff.amplitude},
            {"cell_m", p.fluff.cell_m},
            {"octaves", p.fluff.octaves},
            {"seed", p.fluff.seed}}}};
}

Json MatrixJson(const Eigen::MatrixXd& m) {
  Json rows = Json::array();
  for (int r = 0; r < m.rows(); ++r) {
    Json row = Json::array();
    for (int c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    rows.push_back(row);
  }
  return rows;
}

Json CameraJson(const RigCamera& c) {
  return {{"K", MatrixJson(c.intrinsics.K)},
          {"distortion", MatrixJson(c.intrinsics.distortion.transpose())},
          {"R_camera_from_left", MatrixJson(c.camera_from_left.R)},
          {"t_camera_from_left_m", MatrixJson(c.camera_from_left.t.transpose())}};
}

Json RigJson(const StereoRig& rig) {
  Json j = {{"image_size_px", {rig.image_width, rig.image_height}},
            {"left", CameraJson(rig.left)},
            {"right", CameraJson(rig.right)},
            {"R_left_from_world", MatrixJson(rig.left_from_world.R)},
            {"t_left_from_world_m", MatrixJson(rig.left_from_world.t.transpose())}};
  if (rig.third) j["third"] = CameraJson(*rig.third);
  return j;
}

Json MaterialJson(const Material& m) {
  return {{"density_kg_m2", m.density_kg_m2}, {"stretch_u_N_m", m.stretch_u_N_m},
          {"stretch_v_N_m", m.stretch_v_N_m}, {"shear_N_m", m.shear_N_m},
          {"bend_u_Nm", m.bend_u_Nm},         {"bend_v_Nm", m.bend_v_Nm}};
}

/// Labels the mesh vertices that coincide with grid intersections (to 1e-9 m) with their ij.
void LabelGridVertices(const GridSpec& grid, ClothMesh* mesh) {
  mesh->ij.setConstant(mesh->num_vertices(), 2, -1);
  for (int k = 0; k < mesh->num_vertices(); ++k) {
    const double fi = (mesh->uv(k, 0) - grid.origin_uv_m.x()) / grid.pitch_u_m;
    const double fj = (mesh->uv(k, 1) - grid.origin_uv_m.y()) / grid.pitch_v_m;
    const long i = std::lround(fi), j = std::lround(fj);
    if (i < 0 || j < 0 || i >= grid.num_u || j >= grid.num_v) continue;
    if ((grid.RestUv(static_cast<int>(i), static_cast<int>(j)) -
         Vector2d(mesh->uv.row(k).transpose()))
            .norm() > 1e-9)
      continue;
    mesh->ij(k, 0) = static_cast<int32_t>(i);
    mesh->ij(k, 1) = static_cast<int32_t>(j);
  }
}

std::atomic<int> g_temp_dir_counter{0};  // unique temporary folder names within the process

/// Removes a temporary folder unless released.
class TempDirGuard {
 public:
  explicit TempDirGuard(std::filesystem::path path) : path_(std::move(path)) {}
  ~TempDirGuard() {
    if (!path_.empty()) {
      std::error_code ec;
      std::filesystem::remove_all(path_, ec);
    }
  }
  void Release() { path_.clear(); }

 private:
  std::filesystem::path path_;
};

bool IsSynthFileName(const std::string& name) {
  return name == "left.png" || name == "right.png" || name == "third.png" || name == "calib.yaml" ||
         name == "truth.h5";
}

}  // namespace

void SynthOptions::Check(const std::string& what) const {
  render.Check(what + ".render");
  std::string error;
  DRAPELAB_CHECK_INPUT(solver.IsValid(&error), what << ".solver: " << error);
}

Pattern ParsePattern(const std::string& pattern_json, const sim::ClothSpec& cloth,
                     const std::string& what) {
  const Json json = ParseObject(pattern_json, what, "pattern");
  const Reader r(json, "pattern", what,
                 {"type", "grid", "pitch_m", "pitch_u_m", "pitch_v_m", "origin_m", "line_width_m",
                  "yellow_grid", "yellow_line_width_m", "stripe_direction", "stripes", "cloth_rgb",
                  "line_rgb", "yellow_rgb", "dark_rgb", "fluff"});
  const PatternType type =
      PatternTypeFromString(r.String("type", "tea_towel"), what + ": pattern.type");
  DRAPELAB_CHECK_INPUT(!(r.Has("pitch_m") && (r.Has("pitch_u_m") || r.Has("pitch_v_m"))),
                       what << ": pattern: give pitch_m or pitch_u_m/pitch_v_m, not both");
  const double pitch = r.Number("pitch_m", 0.02);
  const double pitch_u = r.Number("pitch_u_m", pitch), pitch_v = r.Number("pitch_v_m", pitch);
  DRAPELAB_CHECK_INPUT(pitch_u > 0 && pitch_v > 0, what << ": pattern pitch must be positive");
  // Counts as doubles until they are known to be small: a cast of 1e10 to int is undefined, and
  // [100000, 100000] overflowed num_u·num_v and ran out of memory.
  double count_u = std::floor(cloth.width_m / pitch_u + 1e-9);
  double count_v = std::floor(cloth.height_m / pitch_v + 1e-9);
  std::string count_key = "pattern.pitch_m (the default grid fills the cloth)";
  if (r.Has("grid")) {
    const Eigen::VectorXd g = r.Numbers("grid", {2});
    DRAPELAB_CHECK_INPUT(g[0] == std::floor(g[0]) && g[1] == std::floor(g[1]) && g.minCoeff() >= 2,
                         what << ": pattern.grid: expected two integers ≥ 2, e.g. [21, 25]");
    count_u = g[0];
    count_v = g[1];
    count_key = "pattern.grid";
  }
  DRAPELAB_CHECK_INPUT(count_u * count_v <= static_cast<double>(kMaxPatternIntersections),
                       what << ": " << count_key << ": a " << count_u << " × " << count_v
                            << " grid has " << count_u * count_v << " intersections, more than the "
                            << kMaxPatternIntersections
                            << " synth renders (about 160 bytes of truth each)");
  const int num_u = static_cast<int>(count_u), num_v = static_cast<int>(count_v);
  const double line_width = r.Number("line_width_m", 0.002);
  Pattern p;
  p.type = type;
  p.grid.num_u = num_u;
  p.grid.num_v = num_v;
  p.grid.pitch_u_m = pitch_u;
  p.grid.pitch_v_m = pitch_v;
  p.grid.Validate(what + ": pattern.grid");
  // Default placement: centred on the cloth (equal margins), stripes in the u margins.
  const double margin_u = 0.5 * (cloth.width_m - (num_u - 1) * pitch_u);
  const double margin_v = 0.5 * (cloth.height_m - (num_v - 1) * pitch_v);
  p.grid.origin_uv_m = r.Vec2("origin_m", Vector2d(margin_u, margin_v));
  p.line_width_m = line_width;
  p.stripes.clear();
  const double free_v = margin_v - 0.5 * line_width;
  if (type == PatternType::kTeaTowel && free_v >= 0.004 && !r.Has("origin_m")) {
    p.stripes.push_back({0.4 * free_v, 0.6 * free_v});
    p.stripes.push_back({cloth.height_m - 0.4 * free_v, 0.6 * free_v});
  }
  p.yellow_grid = r.Bool("yellow_grid", type == PatternType::kTeaTowel);
  p.yellow_line_width_m = r.Number("yellow_line_width_m", p.yellow_line_width_m);
  const std::string dir = r.String("stripe_direction", "u");
  DRAPELAB_CHECK_INPUT(dir == "u" || dir == "v",
                       what << ": pattern.stripe_direction: expected \"u\" or \"v\"");
  p.stripe_direction = dir[0];
  if (r.Has("stripes")) {
    const Json& s = r.At("stripes");
    DRAPELAB_CHECK_INPUT(s.is_array(),
                         what << ": pattern.stripes: expected an array of {center_m, width_m}");
    p.stripes.clear();
    for (size_t k = 0; k < s.size(); ++k) {
      const Reader sr(s[k], "pattern.stripes[" + std::to_string(k) + "]", what,
                      {"center_m", "width_m"});
      DRAPELAB_CHECK_INPUT(sr.Has("center_m") && sr.Has("width_m"),
                           what << ": pattern.stripes[" << k << "]: needs center_m and width_m");
      p.stripes.push_back({sr.Number("center_m", 0), sr.Number("width_m", 0)});
    }
  }
  p.cloth_bgr = r.Rgb("cloth_rgb", p.cloth_bgr);
  p.line_bgr = r.Rgb("line_rgb", p.line_bgr);
  p.yellow_bgr = r.Rgb("yellow_rgb", p.yellow_bgr);
  p.dark_bgr = r.Rgb("dark_rgb", p.dark_bgr);
  if (r.Has("fluff")) {
    const Reader f = r.Child("fluff", {"amplitude", "cell_m", "octaves", "seed"});
    p.fluff.amplitude = f.Number("amplitude", p.fluff.amplitude);
    p.fluff.cell_m = f.Number("cell_m", p.fluff.cell_m);
    p.fluff.octaves = f.Integer("octaves", p.fluff.octaves);
    const int seed = f.Integer("seed", static_cast<int>(p.fluff.seed));
    DRAPELAB_CHECK_INPUT(seed >= 0, what << ": pattern.fluff.seed must be ≥ 0");
    p.fluff.seed = static_cast<uint64_t>(seed);
  }
  p.Validate(what + ": pattern");
  return p;
}

RigOptions ParseCameras(const std::string& cameras_json, const sim::Scene& scene,
                        RenderOptions* render, const std::string& what) {
  const Json json = ParseObject(cameras_json, what, "cameras");
  const Reader r(json, "cameras", what,
                 {"image_size_px", "focal_px", "principal_point_px", "distortion", "baseline_m",
                  "target_m", "eye_m", "distance_m", "up", "converge", "third_offset_m", "render"});
  RigOptions o;
  if (r.Has("image_size_px")) {
    const Eigen::VectorXd s = r.Numbers("image_size_px", {2});
    DRAPELAB_CHECK_INPUT(s[0] == std::floor(s[0]) && s[1] == std::floor(s[1]),
                         what << ": cameras.image_size_px: expected two integers [width, height]");
    o.image_width = static_cast<int>(s[0]);
    o.image_height = static_cast<int>(s[1]);
  }
  o.focal_px = r.Number("focal_px", o.focal_px);
  o.principal_point_px = r.Vec2("principal_point_px", o.principal_point_px);
  if (r.Has("distortion")) o.distortion = r.Numbers("distortion", {4, 5, 8});
  o.baseline_m = r.Number("baseline_m", o.baseline_m);
  const sim::Placement& pl = scene.placement;
  const Vector3d u_axis = pl.u_axis.normalized(), v_axis = pl.v_axis.normalized();
  const Vector3d centre =
      pl.origin_m + 0.5 * scene.cloth.width_m * u_axis + 0.5 * scene.cloth.height_m * v_axis;
  o.target_m = r.Vec3("target_m", centre);
  const double distance = r.Number("distance_m", 1.0);
  DRAPELAB_CHECK_INPUT(distance > 0, what << ": cameras.distance_m must be positive");
  DRAPELAB_CHECK_INPUT(!(r.Has("distance_m") && r.Has("eye_m")),
                       what << ": cameras: give eye_m or distance_m, not both");
  o.eye_m = r.Vec3("eye_m", o.target_m + distance * u_axis.cross(v_axis).normalized());
  o.up = r.Vec3("up", v_axis);
  o.converge = r.Bool("converge", false);
  if (r.Has("third_offset_m")) o.third_offset_m = r.Vec3("third_offset_m", Vector3d::Zero());
  if (r.Has("render") && render) {
    RenderOptions parsed = *render;  // *render stays untouched unless everything parses
    const Reader rr =
        r.Child("render",
                {"supersampling", "ambient", "key_intensity", "key_direction", "key_wrap",
                 "shadows", "shadow_softness_m", "background", "blur_sigma_px", "noise_sigma_dn"});
    parsed.supersampling = rr.Integer("supersampling", parsed.supersampling);
    parsed.ambient = rr.Number("ambient", parsed.ambient);
    parsed.key_intensity = rr.Number("key_intensity", parsed.key_intensity);
    parsed.key_direction_world = rr.Vec3("key_direction", parsed.key_direction_world);
    parsed.key_wrap = rr.Number("key_wrap", parsed.key_wrap);
    parsed.shadows = rr.Bool("shadows", parsed.shadows);
    parsed.shadow_softness_m = rr.Number("shadow_softness_m", parsed.shadow_softness_m);
    parsed.background = rr.Number("background", parsed.background);
    parsed.blur_sigma_px = rr.Number("blur_sigma_px", parsed.blur_sigma_px);
    parsed.noise_sigma_dn = rr.Number("noise_sigma_dn", parsed.noise_sigma_dn);
    parsed.Check(what + ": cameras.render");
    *render = parsed;
  }
  o.Validate(what + ": cameras");
  return o;
}

double EstimateSynthMemory_bytes(const Pattern& pattern, const RigOptions& rig,
                                 const RenderOptions& render) {
  const double kBytesPerPixelPerView = 32, kBytesPerIntersection = 256, kBase_bytes = 64e6;
  const int num_views = (rig.third_offset_m && render.render_third) ? 3 : 2;
  const double pixels = static_cast<double>(rig.image_width) * rig.image_height;
  const double intersections = static_cast<double>(pattern.grid.num_u) * pattern.grid.num_v;
  return kBase_bytes + kBytesPerPixelPerView * num_views * pixels +
         kBytesPerIntersection * intersections;
}

void CheckSynthMemory(const Pattern& pattern, const RigOptions& rig, const RenderOptions& render,
                      const std::string& what, double budget_bytes) {
  if (budget_bytes < 0) {
    const long pages = sysconf(_SC_PHYS_PAGES), page_bytes = sysconf(_SC_PAGE_SIZE);
    if (pages <= 0 || page_bytes <= 0) return;  // unknown: nothing to compare with
    budget_bytes = 0.5 * static_cast<double>(pages) * static_cast<double>(page_bytes);
  }
  const double need_bytes = EstimateSynthMemory_bytes(pattern, rig, render);
  if (need_bytes <= budget_bytes) return;
  const int num_views = (rig.third_offset_m && render.render_third) ? 3 : 2;
  const double images_bytes =
      32.0 * num_views * static_cast<double>(rig.image_width) * rig.image_height;
  const double grid_bytes = 256.0 * pattern.grid.num_u * static_cast<double>(pattern.grid.num_v);
  std::ostringstream s;
  s.precision(3);
  s << what << ": " << (images_bytes >= grid_bytes ? "cameras.image_size_px" : "pattern.grid")
    << ": synth would "
    << "need about " << need_bytes / 1e9 << " GB (" << num_views << " views of " << rig.image_width
    << "×" << rig.image_height << " px: " << images_bytes / 1e9 << " GB; " << pattern.grid.num_u
    << "×" << pattern.grid.num_v << " grid intersections: " << grid_bytes / 1e9
    << " GB), more than " << budget_bytes / 1e9
    << " GB (half of this machine's memory); render smaller images or a coarser grid";
  throw InputError(s.str());
}

SynthResult RenderDrape(const sim::Scene& scene, const ClothMesh& drape_world,
                        const SynthOptions& options) {
  options.Check();
  SynthResult result;
  result.scene = scene;
  result.pattern = ParsePattern(scene.pattern_json, scene.cloth);
  result.render_options = options.render;
  result.rig_options = ParseCameras(scene.cameras_json, scene, &result.render_options);
  CheckSynthMemory(result.pattern, result.rig_options, result.render_options);
  result.render_options.seed = options.seed;
  result.rig = MakeStereoRig(result.rig_options);
  result.drape_world = drape_world;
  result.drape_world.valid.setOnes(drape_world.num_vertices());
  LabelGridVertices(result.pattern.grid, &result.drape_world);
  result.render =
      RenderStereo(result.drape_world, result.pattern, result.rig, result.render_options);
  return result;
}

void CheckRenderSections(const sim::Scene& scene, const std::string& what) {
  // Only the sections the file has: without one, synth's defaults follow the cloth (a default
  // grid need not fit a cantilever strip, which no one renders).
  if (!scene.pattern_json.empty()) ParsePattern(scene.pattern_json, scene.cloth, what);
  RenderOptions render;
  if (!scene.cameras_json.empty()) ParseCameras(scene.cameras_json, scene, &render, what);
}

SynthResult SynthesizeDrape(const sim::Scene& scene, const SynthOptions& options) {
  options.Check();
  // Parse pattern/cameras before the (slower) solve so that bad input fails fast.
  RenderOptions render = options.render;
  const Pattern pattern = ParsePattern(scene.pattern_json, scene.cloth);
  const RigOptions rig = ParseCameras(scene.cameras_json, scene, &render);
  CheckSynthMemory(pattern, rig, render);
  DRAPELAB_CHECK_INPUT(scene.solve.mode == sim::SolveMode::kStatic,
                       "scene: solve.mode: synth drapes statically; got \""
                           << sim::ToString(scene.solve.mode) << "\"");
  sim::DrapeResult drape = sim::SolveDrape(scene, options.solver);
  if (options.require_converged && !drape.summary.IsSolutionUsable()) {
    throw FailureError("synth: the static drape did not converge: " + drape.summary.BriefReport());
  }
  SynthResult result = RenderDrape(scene, drape.mesh, options);
  result.solve_summary = drape.summary;
  return result;
}

void WriteSynthOutput(const std::filesystem::path& dir_in, const SynthResult& result) {
  namespace fs = std::filesystem;
  DRAPELAB_CHECK_INPUT(!dir_in.empty(), "synth: output folder is empty");
  const fs::path dir = fs::absolute(dir_in).lexically_normal();
  const fs::path parent = dir.has_filename() ? dir.parent_path() : dir.parent_path().parent_path();
  const fs::path name = dir.has_filename() ? dir.filename() : dir.parent_path().filename();
  const fs::path target = parent / name;
  std::error_code ec;
  DRAPELAB_CHECK_INPUT(fs::is_directory(parent, ec), target.string()
                                                         << ": output folder's parent '"
                                                         << parent.string() << "' does not exist");
  if (fs::exists(target, ec)) {
    DRAPELAB_CHECK_INPUT(fs::is_directory(target, ec), target.string()
                                                           << ": exists and is not a folder");
    for (const auto& entry : fs::directory_iterator(target)) {
      DRAPELAB_CHECK_INPUT(IsSynthFileName(entry.path().filename().string()),
                           target.string()
                               << ": folder holds '" << entry.path().filename().string()
                               << "', which synth did not write; refusing to replace it");
    }
  }
  const std::string stamp = std::to_string(::getpid()) + "-" + std::to_string(g_temp_dir_counter++);
  const fs::path temp =
      parent / std::string(".").append(name.string()).append(".tmp-").append(stamp);
  DRAPELAB_CHECK_INPUT(fs::create_directory(temp, ec), temp.string()
                                                           << ": cannot create: " << ec.message());
  TempDirGuard guard(temp);

  const StereoRender& r = result.render;
  auto write_png = [&](const std::string& file, const cv::Mat& image) {
    capture::WriteFileBytes(temp / file, capture::EncodePng(image, (target / file).string()));
  };
  write_png("left.png", r.left);
  write_png("right.png", r.right);
  if (!r.third.empty()) write_png("third.png", r.third);
  capture::WriteCalibrationYaml(temp / "calib.yaml", r.calibration);

  H5File file = H5File::Create(temp / "truth.h5");
  WriteMesh(file, r.mesh_in_left, "/mesh");
  file.WriteImage("/truth/depth", r.depth_left, "m");
  file.WriteImage("/truth/mask", r.mask_left, "1");
  const CornerTruth& c = r.corners;
  file.WriteMatrix("/truth/corners/ij", MatrixXiRow(c.ij), "1");
  file.WriteMatrix("/truth/corners/uv", MatrixXdRow(c.uv), "m");
  file.WriteMatrix("/truth/corners/xyz", MatrixXdRow(c.xyz), "m");
  file.WriteMatrix("/truth/corners/px_left", MatrixXdRow(c.px_left), "px");
  file.WriteVector("/truth/corners/visible_left", c.visible_left, "1");
  file.WriteMatrix("/truth/corners/px_right", MatrixXdRow(c.px_right), "px");
  file.WriteVector("/truth/corners/visible_right", c.visible_right, "1");
  file.WriteMatrix("/truth/corners/across_px_per_m_left", MatrixXdRow(c.across_px_per_m_left),
                   "px/m");
  file.WriteMatrix("/truth/corners/across_px_per_m_right", MatrixXdRow(c.across_px_per_m_right),
                   "px/m");
  if (c.px_third.rows() > 0) {
    file.WriteMatrix("/truth/corners/px_third", MatrixXdRow(c.px_third), "px");
    file.WriteVector("/truth/corners/visible_third", c.visible_third, "1");
    file.WriteMatrix("/truth/corners/across_px_per_m_third", MatrixXdRow(c.across_px_per_m_third),
                     "px/m");
  }
  const Material& m = result.scene.material;
  file.SetAttribute("/truth", "material", MaterialJson(m).dump());
  file.SetAttribute("/truth", "pattern", PatternToJson(result.pattern).dump());
  file.SetAttribute("/truth", "cameras", RigJson(result.rig).dump());
  file.SetAttribute("/truth", "scene", sim::SceneToJson(result.scene));
  file.SetAttribute("/truth", "solve", result.solve_summary.BriefReport());
  file.SetAttribute("/truth", "seed", static_cast<int64_t>(result.render_options.seed));
  file.SetAttribute("/truth", "density_kg_m2", m.density_kg_m2);
  file.SetAttribute("/truth", "stretch_u_N_m", m.stretch_u_N_m);
  file.SetAttribute("/truth", "stretch_v_N_m", m.stretch_v_N_m);
  file.SetAttribute("/truth", "shear_N_m", m.shear_N_m);
  file.SetAttribute("/truth", "bend_u_Nm", m.bend_u_Nm);
  file.SetAttribute("/truth", "bend_v_Nm", m.bend_v_Nm);
  file.SetAttribute(
      "/truth", "grid_pitch_m",
      std::vector<double>{result.pattern.grid.pitch_u_m, result.pattern.grid.pitch_v_m});
  file.Commit();

  // Swap the complete folder into place.
  fs::path backup;
  if (fs::exists(target, ec)) {
    backup = parent / std::string(".").append(name.string()).append(".old-").append(stamp);
    fs::rename(target, backup, ec);
    DRAPELAB_CHECK_INPUT(!ec, target.string() << ": cannot replace: " << ec.message());
  }
  fs::rename(temp, target, ec);
  if (ec) {
    if (!backup.empty()) fs::rename(backup, target);
    throw InputError(target.string() + ": cannot write output: " + ec.message());
  }
  guard.Release();
  if (!backup.empty()) fs::remove_all(backup, ec);
}

}  // namespace drapelab::datasets
