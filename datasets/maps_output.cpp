#include "datasets/maps_output.h"

#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <system_error>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "capture/image_io.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/mesh_io.h"
#include "datasets/figures.h"
#include "datasets/h5_store.h"

namespace drapelab::datasets {

namespace {

struct MapSpec {
  std::string quantity, unit, title;
  const Eigen::VectorXd* values;
  ColorMapKind kind;
};

std::vector<MapSpec> MapSpecs(const sim::ClothMaps& maps) {
  std::vector<MapSpec> specs = {
      {"strain_u_pct", "%", "Strain along u (warp)", &maps.strain_u_pct, ColorMapKind::kDiverging},
      {"strain_v_pct", "%", "Strain along v (weft)", &maps.strain_v_pct, ColorMapKind::kDiverging},
      {"shear_deg", "deg", "Shear angle", &maps.shear_deg, ColorMapKind::kDiverging},
      {"curvature_u_1_m", "1/m", "Curvature along u", &maps.curvature_u_1_m,
       ColorMapKind::kDiverging},
      {"curvature_v_1_m", "1/m", "Curvature along v", &maps.curvature_v_1_m,
       ColorMapKind::kDiverging},
  };
  if (maps.stretch_energy_J_m2.size() > 0) {
    specs.push_back({"stretch_energy_J_m2", "J/m^2", "Stretch energy density",
                     &maps.stretch_energy_J_m2, ColorMapKind::kSequential});
    specs.push_back({"shear_energy_J_m2", "J/m^2", "Shear energy density", &maps.shear_energy_J_m2,
                     ColorMapKind::kSequential});
    specs.push_back({"bend_energy_J_m2", "J/m^2", "Bend energy density", &maps.bend_energy_J_m2,
                     ColorMapKind::kSequential});
  }
  return specs;
}

std::string Num(double v) {
  if (!std::isfinite(v)) return "nan";
  std::ostringstream s;
  s << std::setprecision(9) << v;
  return s.str();
}

}  // namespace

MapsOutputSummary WriteMapsOutput(const std::filesystem::path& out_dir, const ClothMesh& mesh,
                                  const sim::ClothMaps& maps, const MapsOutputOptions& options) {
  DRAPELAB_CHECK_INPUT(options.image.empty() == !options.camera.has_value(),
                       "maps: an overlay needs both the capture image and its camera");
  // A quantity without a single finite value has no statistics: refused before anything is
  // written, rather than a stats.csv row of NaN (one triangle, or every triangle listed twice,
  // gave NaN curvature statistics and exit 0).
  const std::vector<sim::MapStatistics> statistics = sim::ComputeAllStatistics(maps);
  for (const sim::MapStatistics& s : statistics) {
    if (s.count > 0) continue;
    const bool bending = s.quantity.rfind("curvature", 0) == 0 || s.quantity == "bend_energy_J_m2";
    std::ostringstream why;
    if (bending && maps.hinges.empty()) {
      why << "the mesh has no interior edge (an edge shared by two triangles), so it has no "
             "bending (a single triangle, or triangles that share no edge)";
    } else if (bending) {
      why << "none of its " << maps.hinges.size()
          << " interior edges has its four vertices measured (valid)";
    } else {
      why << "no triangle has three valid vertices and an area in 3D";
    }
    throw InputError((options.source.empty() ? std::string("maps") : options.source) + ": " +
                     s.quantity + " cannot be computed: " + why.str() + "; nothing was written");
  }
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  DRAPELAB_CHECK_INPUT(std::filesystem::is_directory(out_dir),
                       out_dir.string() << ": cannot create the output folder");
  const std::filesystem::path staging = out_dir / (".maps.tmp-" + std::to_string(::getpid()));
  std::filesystem::remove_all(staging, ec);
  std::filesystem::create_directories(staging);
  struct Cleanup {
    std::filesystem::path dir;
    ~Cleanup() {
      std::error_code e;
      std::filesystem::remove_all(dir, e);
    }
  } cleanup{staging};

  MapsOutputSummary summary;
  summary.statistics = statistics;
  const auto specs = MapSpecs(maps);

  // Pictures.
  for (const MapSpec& spec : specs) {
    const ColorScale scale = AutoScale(*spec.values, spec.kind, spec.title, spec.unit);
    capture::WritePng(staging / (spec.quantity + "_uv.png"),
                      RenderUvLayout(mesh, *spec.values, scale, options.uv_image_width_px));
    summary.files.push_back(spec.quantity + "_uv.png");
    if (options.camera) {
      capture::WritePng(
          staging / (spec.quantity + "_image.png"),
          RenderImageOverlay(options.image, mesh, *options.camera, *spec.values, scale));
      summary.files.push_back(spec.quantity + "_image.png");
    }
  }

  // PLY with per-face scalars and colours (strain along u).
  MeshAttributes attributes;
  for (const MapSpec& spec : specs)
    attributes.face_scalars.emplace_back(spec.quantity, *spec.values);
  attributes.vertex_scalars.emplace_back("curvature_u_1_m", maps.vertex_curvature_u_1_m);
  attributes.vertex_scalars.emplace_back("curvature_v_1_m", maps.vertex_curvature_v_1_m);
  {
    const ColorScale scale = AutoScale(maps.strain_u_pct, ColorMapKind::kDiverging, "", "%");
    attributes.face_colors.resize(mesh.num_triangles(), 3);
    for (int t = 0; t < mesh.num_triangles(); ++t) {
      const cv::Vec3b c = scale.Color(maps.strain_u_pct[t]);
      attributes.face_colors.row(t) << c[2], c[1], c[0];
    }
  }
  WritePly(staging / "maps.ply", mesh, attributes);
  summary.files.push_back("maps.ply");

  // stats.csv
  {
    std::ofstream csv(staging / "stats.csv");
    csv << "quantity,unit,mean,std,min,p05,p50,p95,max\n";
    for (const auto& s : summary.statistics) {
      csv << s.quantity << "," << s.unit << "," << Num(s.mean) << "," << Num(s.std) << ","
          << Num(s.min) << "," << Num(s.p05) << "," << Num(s.p50) << "," << Num(s.p95) << ","
          << Num(s.max) << "\n";
    }
    DRAPELAB_CHECK_INPUT(csv.good(), (out_dir / "stats.csv").string() << ": cannot write");
  }
  summary.files.push_back("stats.csv");

  // maps.h5
  {
    H5File file = H5File::Create(staging / "maps.h5");
    WriteMesh(file, mesh);
    for (const MapSpec& spec : specs)
      file.WriteVector("/maps/" + spec.quantity, *spec.values, spec.unit);
    file.WriteVector("/maps/curvature_u_raw_1_m", maps.curvature_u_raw_1_m, "1/m");
    file.WriteVector("/maps/curvature_v_raw_1_m", maps.curvature_v_raw_1_m, "1/m");
    file.WriteVector("/maps/vertex_curvature_u_1_m", maps.vertex_curvature_u_1_m, "1/m");
    file.WriteVector("/maps/vertex_curvature_v_1_m", maps.vertex_curvature_v_1_m, "1/m");
    MatrixXiRow hinges(static_cast<int>(maps.hinges.size()), 4);
    for (int e = 0; e < hinges.rows(); ++e) {
      hinges.row(e) << maps.hinges[e].v0, maps.hinges[e].v1, maps.hinges[e].v2, maps.hinges[e].v3;
    }
    file.WriteMatrix("/maps/hinges", hinges, "1");
    file.WriteVector("/maps/hinge_angle_rad", maps.hinge_angle_rad, "rad");
    file.WriteVector("/maps/hinge_curvature_u_1_m", maps.hinge_curvature_u_1_m, "1/m");
    file.WriteVector("/maps/hinge_curvature_v_1_m", maps.hinge_curvature_v_1_m, "1/m");
    if (!options.source.empty()) file.SetAttribute("/", "source", options.source);
    file.Commit();
  }
  summary.files.push_back("maps.h5");

  // Move the complete set into place.
  for (const std::string& name : summary.files) {
    std::filesystem::rename(staging / name, out_dir / name, ec);
    DRAPELAB_CHECK_INPUT(!ec, (out_dir / name).string() << ": cannot write: " << ec.message());
  }
  return summary;
}

Material ReadMaterialJson(const std::filesystem::path& path) {
  RequireReadableFile(path, "material file");
  nlohmann::json json;
  try {
    std::ifstream in(path);
    json = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path.string() + ": not valid JSON: " + e.what());
  }
  DRAPELAB_CHECK_INPUT(json.is_object(), path.string() << ": expected a JSON object");
  const nlohmann::json& m = json.contains("material") ? json["material"] : json;
  DRAPELAB_CHECK_INPUT(m.is_object(), path.string() << ": 'material' must be an object");
  Material material;
  for (const auto& [key, value] : m.items()) {
    DRAPELAB_CHECK_INPUT(value.is_number(), path.string()
                                                << ": material." << key << " must be a number");
    const double x = value.get<double>();
    if (key == "density_kg_m2") {
      material.density_kg_m2 = x;
      continue;
    }
    bool known = false;
    for (int k = 0; k < kNumMaterialParameters; ++k) {
      const auto p = static_cast<MaterialParameter>(k);
      if (key == KeyWithUnit(p)) {
        Set(material, p, x);
        known = true;
      }
    }
    DRAPELAB_CHECK_INPUT(known, path.string()
                                    << ": material." << key
                                    << ": unknown key (expected density_kg_m2, stretch_u_N_m, "
                                       "stretch_v_N_m, shear_N_m, bend_u_Nm, bend_v_Nm)");
  }
  material.Validate(path.string());
  return material;
}

}  // namespace drapelab::datasets
