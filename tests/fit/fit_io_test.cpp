// fit.json and the text report: the DESIGN contract keys, nulls for undetermined parameters,
// instrument units, and the --params parser.
#include "fit/fit_io.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/units.h"
#include "datasets/h5_store.h"
#include "testing/test_utils.h"

namespace drapelab::fit {
namespace {

FitSummary ExampleSummary() {
  FitSummary s;
  s.converged = true;
  s.termination = "CONVERGENCE";
  s.material.shear_N_m = 42.0;
  s.material.bend_u_Nm = 2e-5;
  s.parameters = {MaterialParameter::kShear, MaterialParameter::kBendU,
                  MaterialParameter::kStretchU};
  ParameterEstimate shear{MaterialParameter::kShear, 50.0, 42.0, 2.1, 0.05, true};
  ParameterEstimate bend{MaterialParameter::kBendU, 1e-5, 2e-5, 4e-7, 0.02, true};
  ParameterEstimate stretch{MaterialParameter::kStretchU, 2000.0, 2000.0, 9e5, 450.0, false};
  s.estimates = {shear, bend, stretch};
  s.correlation = Eigen::Matrix3d::Identity();
  s.correlation(0, 1) = s.correlation(1, 0) = -0.3;
  s.rms_residual_m = 1.2e-3;
  s.iterations = 2;
  FitIteration it;
  it.cost = 1e-3;
  it.parameters_si = {50.0, 1e-5, 2000.0};
  s.history = {it, it};
  s.warnings = {"stretch_u is not determined by the data"};
  ExperimentFit e;
  e.name = "hang";
  e.num_measurements = 500;
  s.experiments = {e};
  return s;
}

TEST(FitJson, HasTheDesignKeysWithUnitsAndNullForUndetermined) {
  const FitSummary s = ExampleSummary();
  const nlohmann::json j = nlohmann::json::parse(FitSummaryToJson(s, FitOptions{}));
  EXPECT_DOUBLE_EQ(j["material"]["shear_N_m"].get<double>(), 42.0);
  EXPECT_DOUBLE_EQ(j["material"]["bend_u_Nm"].get<double>(), 2e-5);
  EXPECT_TRUE(j["material"].contains("density_kg_m2"));
  EXPECT_DOUBLE_EQ(j["std_error"]["shear_N_m"].get<double>(), 2.1);
  EXPECT_TRUE(j["std_error"]["stretch_u_N_m"].is_null());
  EXPECT_DOUBLE_EQ(j["rms_residual_m"].get<double>(), 1.2e-3);
  EXPECT_TRUE(j["converged"].get<bool>());
  EXPECT_FALSE(j["determined"]["stretch_u"].get<bool>());
  EXPECT_DOUBLE_EQ(j["correlation"]["matrix"][0][1].get<double>(), -0.3);
  EXPECT_EQ(j["cost_per_iteration"].size(), 2u);
  EXPECT_EQ(j["warnings"].size(), 1u);
  EXPECT_NEAR(j["kes"]["shear_gf_per_cm_deg"].get<double>(), units::SIShearToKes(42.0), 1e-12);
  EXPECT_NEAR(j["fast"]["bend_u_uNm"].get<double>(), 20.0, 1e-9);
}

TEST(FitJson, WritesAtomicallyAndNaNBecomesNull) {
  FitSummary s = ExampleSummary();
  s.estimates[0].std_error_si = std::numeric_limits<double>::quiet_NaN();
  const auto path = testing::TempDir() / "fit.json";
  WriteFitJson(path, s, FitOptions{});
  std::ifstream f(path);
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_TRUE(j["std_error"]["shear_N_m"].is_null());
  for (const auto& entry : std::filesystem::directory_iterator(path.parent_path()))
    EXPECT_EQ(entry.path().filename().string().find(".tmp"), std::string::npos) << entry.path();
}

TEST(FitReport, PrintsInstrumentUnitsAndRefusesAConfidentNumberForUndetermined) {
  const std::string text = FitReportText(ExampleSummary());
  EXPECT_NE(text.find("NOT DETERMINED"), std::string::npos) << text;
  EXPECT_NE(text.find("gf/cm/deg"), std::string::npos);
  EXPECT_NE(text.find("µN·m"), std::string::npos);
  EXPECT_NE(text.find("20 ± 0.4 µN·m"), std::string::npos) << text;  // 2e-5 N·m ± 4e-7 in FAST
  EXPECT_EQ(text.find("9e+05"), std::string::npos) << text;  // the meaningless SE is not printed
}

TEST(ParseParameterList, AcceptsNamesAndRejectsUnknownRepeatedOrEmpty) {
  const auto p = ParseParameterList("shear, bend_u,bend_v");
  ASSERT_EQ(p.size(), 3u);
  EXPECT_EQ(p[0], MaterialParameter::kShear);
  EXPECT_EQ(p[2], MaterialParameter::kBendV);
  EXPECT_THROW(ParseParameterList("shear,bend"), InputError);
  EXPECT_THROW(ParseParameterList("shear,shear"), InputError);
  EXPECT_THROW(ParseParameterList(""), InputError);
}

std::string FileText(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

/// A fit's inputs in a fresh folder: a small hang and a measured mesh of it (its rest shape).
struct FitInputs {
  std::filesystem::path dir, scene, measured;
};
FitInputs MakeFitInputs() {
  FitInputs in;
  in.dir = testing::TempDir();
  in.scene = in.dir / "scene.json";
  std::ofstream(in.scene) << R"({"cloth": {"width_m": 0.1, "height_m": 0.1, "spacing_m": 0.02},
 "placement": {"origin_m": [0, 0, 0], "u_axis": [1, 0, 0], "v_axis": [0, 1, 0]},
 "pins": [{"u_range_m": [0, 0.1], "v_range_m": [0.1, 0.1]}],
 "gravity_m_s2": [0, -9.81, 0], "solve": {"mode": "static"}})";
  in.measured = in.dir / "mesh.h5";
  datasets::WriteMeshFile(in.measured, ClothMesh::FromGrid(6, 6, 0.02, 0.02));
  return in;
}

// `fit --out` the --measured mesh or the --scene, and --report the --out file, exited 0 with the
// input (or fit.json) overwritten: refused before the fit, naming both options.
TEST(FitCli, AnOutputThatIsAnInputOrAnotherOutputIsRefused) {
  const FitInputs in = MakeFitInputs();
  const std::string scene_text = FileText(in.scene), mesh_text = FileText(in.measured);
  const std::string inputs =
      "fit --quiet --scene " + in.scene.string() + " --measured " + in.measured.string();
  const std::filesystem::path out = in.dir / "fit.json";
  const struct {
    std::string args, message;
  } cases[] = {
      {" --out " + in.measured.string(), "--out is the same file as the --measured input"},
      {" --out " + in.scene.string(), "--out is the same file as the --scene input"},
      {" --out " + out.string() + " --report " + out.string(),
       "--report is the same file as the --out output"},
      {" --out " + out.string() + " --png " + in.measured.string(),
       "--png is the same file as the --measured input"},
  };
  for (const auto& c : cases) {
    const auto r = testing::RunDrapelab(inputs + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.args << "\n" << r.output;
    EXPECT_EQ(FileText(in.scene), scene_text) << c.args;
    EXPECT_EQ(FileText(in.measured), mesh_text) << c.args;
    EXPECT_FALSE(std::filesystem::exists(out)) << c.args;
  }
}

// --max-iterations 0 ran and exited 1 ("not converged"); --loss-scale-mm inf was refused as
// "fit options: loss_scale_m must be positive", an option the command does not have.
TEST(FitCli, OptionsOutOfRangeAreRefusedByTheirName) {
  const FitInputs in = MakeFitInputs();
  const std::string common = "fit --quiet --scene " + in.scene.string() + " --measured " +
                             in.measured.string() + " --out " + (in.dir / "fit.json").string();
  const struct {
    std::string args, message;
  } cases[] = {
      {" --max-iterations 0", "--max-iterations must be at least 1, got 0"},
      {" --max-iterations -3", "--max-iterations must be at least 1, got -3"},
      {" --loss-scale-mm inf", "--loss-scale-mm must be a positive finite number, got inf"},
      {" --loss-scale-mm nan", "--loss-scale-mm must be a positive finite number"},
      {" --loss-scale-mm 0", "--loss-scale-mm must be a positive finite number, got 0"},
      {" --max-relative-se nan", "--max-relative-se must be positive"},
  };
  for (const auto& c : cases) {
    const auto r = testing::RunDrapelab(common + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.args << "\n" << r.output;
    EXPECT_FALSE(std::filesystem::exists(in.dir / "fit.json")) << c.args;
  }
}

}  // namespace
}  // namespace drapelab::fit
