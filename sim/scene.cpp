#include "sim/scene.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>
#include <set>
#include <sstream>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "sim/obstacles.h"

namespace drapelab::sim {
namespace {

using Json = nlohmann::json;

int EditDistance(const std::string& a, const std::string& b) {
  std::vector<int> prev(b.size() + 1), cur(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) prev[j] = static_cast<int>(j);
  for (size_t i = 1; i <= a.size(); ++i) {
    cur[0] = static_cast<int>(i);
    for (size_t j = 1; j <= b.size(); ++j) {
      cur[j] =
          std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1)});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

/// Reads one JSON object, tracking which keys were used; unknown keys are errors.
class ObjectReader {
 public:
  ObjectReader(const Json& json, std::string path, const std::string& what,
               std::vector<std::string> allowed)
      : json_(json), path_(std::move(path)), what_(what), allowed_(std::move(allowed)) {
    DRAPELAB_CHECK_INPUT(json_.is_object(), what_ << ": " << Name() << ": expected a JSON object");
    for (const auto& [key, value] : json_.items()) {
      if (std::find(allowed_.begin(), allowed_.end(), key) != allowed_.end()) continue;
      std::string best;
      int best_distance = 1 << 30;
      for (const std::string& candidate : allowed_) {
        int d = EditDistance(key, candidate);
        // A key missing or mistyping its unit suffix: compare the part before the unit.
        if (candidate.rfind(key, 0) == 0 ||
            key.rfind(candidate.substr(0, candidate.find('_')), 0) == 0)
          d = std::min(d, 2);
        if (d < best_distance) best_distance = d, best = candidate;
      }
      std::ostringstream message;
      message << what_ << ": " << Key(key) << ": unknown key";
      if (!best.empty() && best_distance <= std::max<int>(3, static_cast<int>(key.size()) / 2)) {
        message << " (did you mean " << best << "?)";
      } else {
        message << " (allowed: ";
        for (size_t k = 0; k < allowed_.size(); ++k) message << (k ? ", " : "") << allowed_[k];
        message << ")";
      }
      throw InputError(message.str());
    }
  }

  bool Has(const std::string& key) const { return json_.contains(key); }
  const Json& At(const std::string& key) const { return json_.at(key); }
  std::string Key(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

  void Number(const std::string& key, double& out, double min_value = -INFINITY,
              bool strict_min = false) const {
    if (!Has(key)) return;
    const Json& v = json_.at(key);
    DRAPELAB_CHECK_INPUT(v.is_number(),
                         what_ << ": " << Key(key) << ": expected a number, got " << v.dump());
    const double x = v.get<double>();
    DRAPELAB_CHECK_INPUT(std::isfinite(x), what_ << ": " << Key(key) << ": must be finite");
    DRAPELAB_CHECK_INPUT(strict_min ? x > min_value : x >= min_value,
                         what_ << ": " << Key(key) << ": must be " << (strict_min ? "> " : "≥ ")
                               << min_value << ", got " << x);
    out = x;
  }
  void Integer(const std::string& key, int& out, int min_value) const {
    if (!Has(key)) return;
    const Json& v = json_.at(key);
    DRAPELAB_CHECK_INPUT(v.is_number_integer(),
                         what_ << ": " << Key(key) << ": expected an integer, got " << v.dump());
    const long long x = v.get<long long>();
    DRAPELAB_CHECK_INPUT(x >= min_value && x <= 1000000000LL, what_ << ": " << Key(key)
                                                                    << ": must be in [" << min_value
                                                                    << ", 1000000000], got " << x);
    out = static_cast<int>(x);
  }
  /// Components beyond ±max_abs are errors (kMaxSceneCoordinate_m for positions, m).
  template <int N>
  void Vector(const std::string& key, Eigen::Matrix<double, N, 1>& out,
              double max_abs = INFINITY) const {
    if (!Has(key)) return;
    const Json& v = json_.at(key);
    DRAPELAB_CHECK_INPUT(v.is_array() && v.size() == N, what_ << ": " << Key(key)
                                                              << ": expected an array of " << N
                                                              << " numbers, got " << v.dump());
    for (int k = 0; k < N; ++k) {
      DRAPELAB_CHECK_INPUT(v[k].is_number() && std::isfinite(v[k].get<double>()),
                           what_ << ": " << Key(key) << "[" << k << "]: expected a finite number");
      out[k] = v[k].get<double>();
      DRAPELAB_CHECK_INPUT(std::abs(out[k]) <= max_abs, what_ << ": " << Key(key) << "[" << k
                                                              << "]: must be within ±" << max_abs
                                                              << " m, got " << out[k]);
    }
  }
  /// A length or a coordinate (m): finite, at least min_value, at most kMaxSceneCoordinate_m.
  void Length(const std::string& key, double& out, double min_value, bool strict_min) const {
    Number(key, out, min_value, strict_min);
    DRAPELAB_CHECK_INPUT(out <= kMaxSceneCoordinate_m, what_ << ": " << Key(key) << ": " << out
                                                             << " m is too large (must be ≤ "
                                                             << kMaxSceneCoordinate_m << " m)");
  }
  std::string String(const std::string& key, const std::vector<std::string>& choices) const {
    const Json& v = json_.at(key);
    DRAPELAB_CHECK_INPUT(v.is_string(), what_ << ": " << Key(key) << ": expected a string");
    const std::string s = v.get<std::string>();
    if (std::find(choices.begin(), choices.end(), s) == choices.end()) {
      std::ostringstream message;
      message << what_ << ": " << Key(key) << ": unknown value \"" << s << "\" (expected ";
      for (size_t k = 0; k < choices.size(); ++k) message << (k ? ", " : "") << choices[k];
      message << ")";
      throw InputError(message.str());
    }
    return s;
  }
  std::string Name() const { return path_.empty() ? "top level" : path_; }

 private:
  const Json& json_;
  std::string path_;
  const std::string& what_;
  std::vector<std::string> allowed_;
};

Vector3d UnitVector(const ObjectReader& r, const std::string& key, const Vector3d& value,
                    const std::string& what) {
  const double len = value.norm();
  DRAPELAB_CHECK_INPUT(len > 1e-12, what << ": " << r.Key(key) << ": must be a non-zero vector");
  return value / len;
}

}  // namespace

std::string ToString(ObstacleType type) {
  switch (type) {
    case ObstacleType::kPlane:
      return "plane";
    case ObstacleType::kSphere:
      return "sphere";
    case ObstacleType::kBox:
      return "box";
    case ObstacleType::kDisk:
      return "disk";
  }
  return "unknown";
}

std::string ToString(SolveMode mode) {
  return mode == SolveMode::kStatic ? "static" : "dynamic";
}

Scene ParseScene(const std::string& text, const std::string& what) {
  Json root;
  try {
    root = Json::parse(text);
  } catch (const Json::exception& e) {  // syntax, and numbers out of range (1e999)
    throw InputError(what + ": invalid JSON: " + e.what());
  }
  Scene scene;
  const ObjectReader top(root, "", what,
                         {"cloth", "material", "placement", "pins", "gravity_m_s2", "obstacles",
                          "solve", "pattern", "cameras", "name", "description"});
  if (top.Has("cloth")) {
    const ObjectReader r(top.At("cloth"), "cloth", what,
                         {"width_m", "height_m", "spacing_m", "shape"});
    r.Length("width_m", scene.cloth.width_m, 0.0, true);
    r.Length("height_m", scene.cloth.height_m, 0.0, true);
    r.Length("spacing_m", scene.cloth.spacing_m, 0.0, true);
    DRAPELAB_CHECK_INPUT(
        scene.cloth.spacing_m <= std::min(scene.cloth.width_m, scene.cloth.height_m),
        what << ": cloth.spacing_m: must not exceed the cloth width and height");
    if (r.Has("shape"))
      scene.cloth.shape = r.String("shape", {"rectangle", "disc"}) == "disc"
                              ? ClothShape::kDisc
                              : ClothShape::kRectangle;
    if (scene.cloth.shape == ClothShape::kDisc) {
      DRAPELAB_CHECK_INPUT(
          std::abs(scene.cloth.width_m - scene.cloth.height_m) <= 1e-9 * scene.cloth.width_m,
          what << ": cloth.shape: a disc has one diameter: width_m (" << scene.cloth.width_m
               << ") and height_m (" << scene.cloth.height_m << ") must be equal");
      DRAPELAB_CHECK_INPUT(
          scene.cloth.spacing_m <= 0.25 * scene.cloth.width_m,
          what << ": cloth.spacing_m: a disc needs at least 4 spacings across its diameter");
    }
  }
  if (top.Has("material")) {
    const ObjectReader r(
        top.At("material"), "material", what,
        {"density_kg_m2", "stretch_u_N_m", "stretch_v_N_m", "shear_N_m", "bend_u_Nm", "bend_v_Nm"});
    Material& m = scene.material;
    r.Number("density_kg_m2", m.density_kg_m2, 0.0, true);
    // Stretch holds the cloth together: without it a hanging strip stretched from 0.145 to
    // 0.76 m and the solve stopped on its step tolerance. Shear and bending may be 0.
    r.Number("stretch_u_N_m", m.stretch_u_N_m, 0.0, true);
    r.Number("stretch_v_N_m", m.stretch_v_N_m, 0.0, true);
    r.Number("shear_N_m", m.shear_N_m, 0.0);
    r.Number("bend_u_Nm", m.bend_u_Nm, 0.0);
    r.Number("bend_v_Nm", m.bend_v_Nm, 0.0);
  }
  if (top.Has("placement")) {
    const ObjectReader r(
        top.At("placement"), "placement", what,
        {"origin_m", "u_axis", "v_axis", "fold", "imperfection_m", "imperfection_seed"});
    r.Length("imperfection_m", scene.placement.imperfection_m, 0.0, false);
    if (r.Has("imperfection_seed")) {
      int seed = 1;
      r.Integer("imperfection_seed", seed, 0);
      scene.placement.imperfection_seed = static_cast<unsigned>(seed);
    }
    r.Vector<3>("origin_m", scene.placement.origin_m, kMaxSceneCoordinate_m);
    r.Vector<3>("u_axis", scene.placement.u_axis);
    r.Vector<3>("v_axis", scene.placement.v_axis);
    scene.placement.u_axis = UnitVector(r, "u_axis", scene.placement.u_axis, what);
    scene.placement.v_axis = UnitVector(r, "v_axis", scene.placement.v_axis, what);
    DRAPELAB_CHECK_INPUT(scene.placement.u_axis.cross(scene.placement.v_axis).norm() > 1e-6,
                         what << ": placement: u_axis and v_axis must not be parallel");
    if (r.Has("fold")) {
      const ObjectReader f(r.At("fold"), "placement.fold", what,
                           {"corner_uv_m", "target_uv_m", "roll_radius_m"});
      DRAPELAB_CHECK_INPUT(f.Has("corner_uv_m") && f.Has("target_uv_m"),
                           what << ": placement.fold: needs corner_uv_m and target_uv_m");
      FoldSpec fold;
      f.Vector<2>("corner_uv_m", fold.corner_uv_m);
      f.Vector<2>("target_uv_m", fold.target_uv_m);
      f.Length("roll_radius_m", fold.roll_radius_m, 0.0, true);
      for (const auto& [key, uv] :
           {std::pair<const char*, Vector2d>{"corner_uv_m", fold.corner_uv_m},
            {"target_uv_m", fold.target_uv_m}}) {
        DRAPELAB_CHECK_INPUT(uv.x() >= 0 && uv.y() >= 0 && uv.x() <= scene.cloth.width_m &&
                                 uv.y() <= scene.cloth.height_m,
                             what << ": placement.fold." << key << ": must lie on the cloth, [0, "
                                  << scene.cloth.width_m << "] × [0, " << scene.cloth.height_m
                                  << "] m");
      }
      DRAPELAB_CHECK_INPUT(
          (fold.corner_uv_m - fold.target_uv_m).norm() > 2 * M_PI * fold.roll_radius_m,
          what << ": placement.fold: corner and target must be more than 2π·roll_radius_m apart");
      scene.placement.fold = fold;
    }
  }
  if (top.Has("pins")) {
    const Json& pins = top.At("pins");
    DRAPELAB_CHECK_INPUT(pins.is_array(), what << ": pins: expected an array of pin objects");
    for (size_t p = 0; p < pins.size(); ++p) {
      const std::string path = "pins[" + std::to_string(p) + "]";
      const ObjectReader r(pins[p], path, what, {"u_range_m", "v_range_m", "offset_m", "ij"});
      PinSpec pin;
      for (const char* key : {"u_range_m", "v_range_m"}) {
        if (!r.Has(key)) continue;
        Vector2d range;
        r.Vector<2>(key, range);
        DRAPELAB_CHECK_INPUT(range[0] <= range[1],
                             what << ": " << r.Key(key) << ": min must be ≤ max");
        (std::string(key) == "u_range_m" ? pin.u_range_m : pin.v_range_m) = range;
      }
      r.Vector<3>("offset_m", pin.offset_m, kMaxSceneCoordinate_m);
      if (r.Has("ij")) {
        const Json& ij = r.At("ij");
        DRAPELAB_CHECK_INPUT(ij.is_array() && !ij.empty(),
                             what << ": " << r.Key("ij") << ": expected [[i, j], ...]");
        for (size_t k = 0; k < ij.size(); ++k) {
          DRAPELAB_CHECK_INPUT(ij[k].is_array() && ij[k].size() == 2 &&
                                   ij[k][0].is_number_integer() && ij[k][1].is_number_integer() &&
                                   ij[k][0].get<int>() >= 0 && ij[k][1].get<int>() >= 0,
                               what << ": " << r.Key("ij") << "[" << k
                                    << "]: expected [i, j], non-negative integers");
          pin.ij.push_back({ij[k][0].get<int>(), ij[k][1].get<int>()});
        }
        DRAPELAB_CHECK_INPUT(
            !pin.u_range_m && !pin.v_range_m,
            what << ": " << path << ": give either ij or u_range_m/v_range_m, not both");
      }
      scene.pins.push_back(pin);
    }
  }
  top.Vector<3>("gravity_m_s2", scene.gravity_m_s2);
  if (top.Has("obstacles")) {
    const Json& obstacles = top.At("obstacles");
    DRAPELAB_CHECK_INPUT(obstacles.is_array(),
                         what << ": obstacles: expected an array of obstacle objects");
    for (size_t k = 0; k < obstacles.size(); ++k) {
      const std::string path = "obstacles[" + std::to_string(k) + "]";
      const Json& o = obstacles[k];
      DRAPELAB_CHECK_INPUT(o.is_object() && o.contains("type"),
                           what << ": " << path << ".type: missing");
      Obstacle obstacle;
      const std::string type = o.at("type").is_string() ? o.at("type").get<std::string>() : "";
      std::vector<std::string> keys;
      if (type == "plane") {
        obstacle.type = ObstacleType::kPlane;
        keys = {"type", "point_m", "normal"};
      } else if (type == "sphere") {
        obstacle.type = ObstacleType::kSphere;
        keys = {"type", "center_m", "radius_m"};
      } else if (type == "box") {
        obstacle.type = ObstacleType::kBox;
        keys = {"type", "min_m", "max_m"};
      } else if (type == "disk") {
        obstacle.type = ObstacleType::kDisk;
        keys = {"type", "center_m", "normal", "radius_m", "thickness_m"};
      } else {
        throw InputError(what + ": " + path + ".type: unknown obstacle type " +
                         o.at("type").dump() + " (expected plane, sphere, box or disk)");
      }
      const ObjectReader r(o, path, what, keys);
      for (const char* required : {"point_m", "normal", "center_m", "radius_m", "min_m", "max_m"}) {
        const bool needed = std::find(keys.begin(), keys.end(), required) != keys.end();
        DRAPELAB_CHECK_INPUT(!needed || r.Has(required), what << ": " << r.Key(required)
                                                              << ": missing (" << type
                                                              << " needs it)");
      }
      r.Vector<3>("point_m", obstacle.point_m, kMaxSceneCoordinate_m);
      r.Vector<3>("normal", obstacle.normal);
      r.Vector<3>("center_m", obstacle.center_m, kMaxSceneCoordinate_m);
      r.Length("radius_m", obstacle.radius_m, 0.0, true);
      r.Vector<3>("min_m", obstacle.min_m, kMaxSceneCoordinate_m);
      r.Vector<3>("max_m", obstacle.max_m, kMaxSceneCoordinate_m);
      r.Length("thickness_m", obstacle.thickness_m, 0.0, true);
      if (r.Has("normal")) obstacle.normal = UnitVector(r, "normal", obstacle.normal, what);
      ValidateObstacle(obstacle, what + ": " + path);
      scene.obstacles.push_back(obstacle);
    }
  }
  if (top.Has("solve")) {
    const ObjectReader r(top.At("solve"), "solve", what,
                         {"mode", "dt_s", "steps", "frame_every", "damping_mass_1_s",
                          "damping_stiffness_s", "contact_stiffness_N_m3", "contact_edge_samples",
                          "max_iterations", "gradient_tolerance_N"});
    SolveSpec& s = scene.solve;
    if (r.Has("mode"))
      s.mode = r.String("mode", {"static", "dynamic"}) == "static" ? SolveMode::kStatic
                                                                   : SolveMode::kDynamic;
    r.Number("dt_s", s.dt_s, 0.0, true);
    r.Integer("steps", s.steps, 1);
    r.Integer("frame_every", s.frame_every, 1);
    r.Number("damping_mass_1_s", s.damping_mass_1_s, 0.0);
    r.Number("damping_stiffness_s", s.damping_stiffness_s, 0.0);
    r.Number("contact_stiffness_N_m3", s.contact_stiffness_N_m3, 0.0, true);
    r.Integer("contact_edge_samples", s.contact_edge_samples, 0);
    DRAPELAB_CHECK_INPUT(
        s.contact_edge_samples <= 64,
        what << ": solve.contact_edge_samples: must be ≤ 64, got " << s.contact_edge_samples);
    r.Integer("max_iterations", s.max_iterations, 1);
    r.Number("gradient_tolerance_N", s.gradient_tolerance_N, 0.0);
  }
  if (top.Has("pattern")) {
    DRAPELAB_CHECK_INPUT(top.At("pattern").is_object(), what << ": pattern: expected an object");
    scene.pattern_json = top.At("pattern").dump();
  }
  if (top.Has("cameras")) {
    DRAPELAB_CHECK_INPUT(top.At("cameras").is_object() || top.At("cameras").is_array(),
                         what << ": cameras: expected an object");
    scene.cameras_json = top.At("cameras").dump();
  }
  return scene;
}

Scene LoadScene(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  DRAPELAB_CHECK_INPUT(in.good(), path << ": cannot open scene file");
  std::ostringstream text;
  text << in.rdbuf();
  DRAPELAB_CHECK_INPUT(!in.bad(), path << ": cannot read scene file");
  return ParseScene(text.str(), path);
}

std::string SceneToJson(const Scene& s) {
  auto vec = [](const auto& v) {
    Json a = Json::array();
    for (int k = 0; k < v.size(); ++k) a.push_back(v[k]);
    return a;
  };
  Json j;
  j["cloth"] = {{"width_m", s.cloth.width_m},
                {"height_m", s.cloth.height_m},
                {"spacing_m", s.cloth.spacing_m}};
  if (s.cloth.shape == ClothShape::kDisc) j["cloth"]["shape"] = "disc";
  const Material& m = s.material;
  j["material"] = {{"density_kg_m2", m.density_kg_m2}, {"stretch_u_N_m", m.stretch_u_N_m},
                   {"stretch_v_N_m", m.stretch_v_N_m}, {"shear_N_m", m.shear_N_m},
                   {"bend_u_Nm", m.bend_u_Nm},         {"bend_v_Nm", m.bend_v_Nm}};
  j["placement"] = {{"origin_m", vec(s.placement.origin_m)},
                    {"u_axis", vec(s.placement.u_axis)},
                    {"v_axis", vec(s.placement.v_axis)}};
  if (s.placement.imperfection_m > 0) {
    j["placement"]["imperfection_m"] = s.placement.imperfection_m;
    j["placement"]["imperfection_seed"] = s.placement.imperfection_seed;
  }
  if (s.placement.fold) {
    const FoldSpec& f = *s.placement.fold;
    j["placement"]["fold"] = {{"corner_uv_m", {f.corner_uv_m.x(), f.corner_uv_m.y()}},
                              {"target_uv_m", {f.target_uv_m.x(), f.target_uv_m.y()}},
                              {"roll_radius_m", f.roll_radius_m}};
  }
  j["pins"] = Json::array();
  for (const PinSpec& p : s.pins) {
    Json pin;
    if (p.u_range_m) pin["u_range_m"] = vec(*p.u_range_m);
    if (p.v_range_m) pin["v_range_m"] = vec(*p.v_range_m);
    pin["offset_m"] = vec(p.offset_m);
    if (!p.ij.empty()) {
      pin["ij"] = Json::array();
      for (const auto& ij : p.ij) pin["ij"].push_back({ij[0], ij[1]});
    }
    j["pins"].push_back(pin);
  }
  j["gravity_m_s2"] = vec(s.gravity_m_s2);
  j["obstacles"] = Json::array();
  for (const Obstacle& o : s.obstacles) {
    Json ob{{"type", ToString(o.type)}};
    switch (o.type) {
      case ObstacleType::kPlane:
        ob["point_m"] = vec(o.point_m), ob["normal"] = vec(o.normal);
        break;
      case ObstacleType::kSphere:
        ob["center_m"] = vec(o.center_m), ob["radius_m"] = o.radius_m;
        break;
      case ObstacleType::kBox:
        ob["min_m"] = vec(o.min_m), ob["max_m"] = vec(o.max_m);
        break;
      case ObstacleType::kDisk:
        ob["center_m"] = vec(o.center_m), ob["normal"] = vec(o.normal), ob["radius_m"] = o.radius_m;
        ob["thickness_m"] = o.thickness_m;
        break;
    }
    j["obstacles"].push_back(ob);
  }
  const SolveSpec& v = s.solve;
  j["solve"] = {{"mode", ToString(v.mode)},
                {"dt_s", v.dt_s},
                {"steps", v.steps},
                {"frame_every", v.frame_every},
                {"damping_mass_1_s", v.damping_mass_1_s},
                {"damping_stiffness_s", v.damping_stiffness_s},
                {"contact_stiffness_N_m3", v.contact_stiffness_N_m3},
                {"contact_edge_samples", v.contact_edge_samples},
                {"max_iterations", v.max_iterations},
                {"gradient_tolerance_N", v.gradient_tolerance_N}};
  if (!s.pattern_json.empty()) j["pattern"] = Json::parse(s.pattern_json);
  if (!s.cameras_json.empty()) j["cameras"] = Json::parse(s.cameras_json);
  return j.dump(2);
}

ClothMesh TrimToDisc(const ClothMesh& mesh, const Vector2d& centre_uv_m, double radius_m) {
  std::vector<int> kept_triangles;
  std::vector<int> new_index(mesh.num_vertices(), -1);
  int num_vertices = 0;
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    Vector2d centroid = Vector2d::Zero();
    for (int k = 0; k < 3; ++k) centroid += mesh.uv.row(mesh.triangles(t, k)).transpose() / 3;
    if ((centroid - centre_uv_m).norm() >= radius_m) continue;
    kept_triangles.push_back(t);
    for (int k = 0; k < 3; ++k) {
      const int v = mesh.triangles(t, k);
      if (new_index[v] < 0) new_index[v] = 0;  // used; numbered below in vertex order
    }
  }
  DRAPELAB_CHECK_INPUT(!kept_triangles.empty(),
                       "cloth: the disc of radius " << radius_m << " m holds no triangle");
  for (int v = 0; v < mesh.num_vertices(); ++v)
    if (new_index[v] >= 0) new_index[v] = num_vertices++;
  ClothMesh out;
  out.uv.resize(num_vertices, 2);
  out.xyz.resize(num_vertices, 3);
  out.valid.resize(num_vertices);
  out.ij.resize(num_vertices, 2);
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    const int n = new_index[v];
    if (n < 0) continue;
    Vector2d uv = mesh.uv.row(v).transpose();
    const double d = (uv - centre_uv_m).norm();
    if (d > radius_m) uv = centre_uv_m + (uv - centre_uv_m) * (radius_m / d);
    out.uv.row(n) = uv.transpose();
    out.xyz.row(n) = mesh.xyz.row(v);
    out.valid(n) = mesh.valid(v);
    out.ij.row(n) = mesh.ij.row(v);
  }
  out.triangles.resize(static_cast<int>(kept_triangles.size()), 3);
  for (size_t k = 0; k < kept_triangles.size(); ++k)
    for (int c = 0; c < 3; ++c)
      out.triangles(static_cast<int>(k), c) = new_index[mesh.triangles(kept_triangles[k], c)];
  return out;
}

ClothMesh BuildRestMesh(const Scene& scene) {
  ClothMesh mesh =
      ClothMesh::FromRectangle(scene.cloth.width_m, scene.cloth.height_m, scene.cloth.spacing_m);
  if (scene.cloth.shape == ClothShape::kDisc) {
    const double r = 0.5 * scene.cloth.width_m;
    mesh = TrimToDisc(mesh, Vector2d(r, 0.5 * scene.cloth.height_m), r);
  }
  const Placement& p = scene.placement;
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    mesh.xyz.row(v) =
        (p.origin_m + mesh.uv(v, 0) * p.u_axis + mesh.uv(v, 1) * p.v_axis).transpose();
  }
  return mesh;
}

Vector3d PlacedPosition(const Placement& p, const Vector2d& uv_m) {
  Vector2d q = uv_m;
  double z = 0;
  if (p.fold) {
    const FoldSpec& f = *p.fold;
    const Vector2d p0 = 0.5 * (f.corner_uv_m + f.target_uv_m);
    const Vector2d m = (f.corner_uv_m - f.target_uv_m).normalized();  // towards the folded part
    const double r = f.roll_radius_m;
    const double s = (uv_m - p0).dot(m);  // distance beyond the fold line (rest), m
    if (s > 0) {
      const Vector2d foot = uv_m - s * m;
      if (s <= M_PI * r) {  // on the roll
        q = foot + r * std::sin(s / r) * m;
        z = r * (1 - std::cos(s / r));
      } else {  // laid back flat, mirrored
        q = foot - (s - M_PI * r) * m;
        z = 2 * r;
      }
    }
  }
  const Vector3d front = p.u_axis.cross(p.v_axis).normalized();
  return p.origin_m + q.x() * p.u_axis + q.y() * p.v_axis + z * front;
}

Eigen::VectorXd ImperfectionDisplacements(const Placement& placement, int num_vertices) {
  Eigen::VectorXd d = Eigen::VectorXd::Zero(num_vertices);
  if (!(placement.imperfection_m > 0)) return d;
  std::mt19937 rng(placement.imperfection_seed);
  // Uniform in (0, 1) from the generator's raw 32 bits (specified by the standard, unlike
  // std::normal_distribution's output), then Box–Muller.
  auto uniform = [&rng] { return (static_cast<double>(rng()) + 0.5) / 4294967296.0; };
  for (int v = 0; v < num_vertices; v += 2) {
    const double r = std::sqrt(-2.0 * std::log(uniform())), a = 2.0 * M_PI * uniform();
    d[v] = placement.imperfection_m * r * std::cos(a);
    if (v + 1 < num_vertices) d[v + 1] = placement.imperfection_m * r * std::sin(a);
  }
  return d;
}

ClothMesh BuildPlacedMesh(const Scene& scene) {
  ClothMesh mesh = BuildRestMesh(scene);
  if (!scene.placement.fold) return mesh;
  for (int v = 0; v < mesh.num_vertices(); ++v)
    mesh.xyz.row(v) = PlacedPosition(scene.placement, mesh.uv.row(v).transpose()).transpose();
  return mesh;
}

}  // namespace drapelab::sim
