// `drapelab fit` as a user runs it: scene.json + mesh.h5 → fit.json (DESIGN contract), progress per
// iteration on stderr, exit 1 when it does not converge, exit 2 for bad input.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <random>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "datasets/h5_store.h"
#include "fit/synthetic_measurement.h"
#include "sim/scene.h"
#include "sim/static_solver.h"
#include "testing/test_utils.h"

namespace drapelab {
namespace {

struct Files {
  std::filesystem::path scene, mesh, dir;
};

/// A cantilever measured with noise, and its scene with a wrong bending guess.
Files MakeCantileverFiles() {
  Files f;
  f.dir = testing::TempDir();
  sim::Scene scene =
      sim::LoadScene((testing::SourceDir() / "datasets/experiments/cantilever.json").string());
  const sim::DrapeResult truth = sim::SolveDrape(scene);
  fit::SyntheticMeasurementOptions m;
  m.grid.num_u = 30;
  m.grid.num_v = 5;
  m.grid.pitch_u_m = m.grid.pitch_v_m = 0.005;
  m.seed = 3;
  f.mesh = f.dir / "mesh.h5";
  datasets::WriteMeshFile(f.mesh, fit::MakeSyntheticMeasurement(truth.mesh, m));
  scene.material.bend_u_Nm = 2e-5;
  f.scene = f.dir / "scene.json";
  std::ofstream(f.scene) << sim::SceneToJson(scene);
  return f;
}

TEST(PipelineFit, FitsACantileverAndWritesFitJson) {
  const Files f = MakeCantileverFiles();
  const auto out = f.dir / "fit.json";
  const auto r = testing::RunDrapelab("fit --scene " + f.scene.string() + " --measured " +
                                      f.mesh.string() + " --params bend_u --out " + out.string() +
                                      " --report " + (f.dir / "report.txt").string() + " --png " +
                                      (f.dir / "report.png").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("fit: iter 1"), std::string::npos) << r.output;  // progress per iteration
  std::ifstream in(out);
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_TRUE(j["converged"].get<bool>());
  const double b = j["material"]["bend_u_Nm"].get<double>();
  EXPECT_NEAR(b, 5e-5, 0.05 * 5e-5);
  EXPECT_GT(j["std_error"]["bend_u_Nm"].get<double>(), 0.0);
  EXPECT_LT(j["rms_residual_m"].get<double>(), 0.01);
  EXPECT_TRUE(std::filesystem::file_size(f.dir / "report.png") > 1000);
  EXPECT_TRUE(std::filesystem::file_size(f.dir / "report.txt") > 100);
  EXPECT_TRUE(j["mismatch"].is_null()) << j["mismatch"];
}

// A mesh that is not a measurement of the scene (its vertices' positions shuffled): the optimiser
// stops on a bound with every residual large, which used to exit 0 as "converged".
TEST(PipelineFit, AMeshThatDoesNotMatchTheSceneExitsOne) {
  const Files f = MakeCantileverFiles();
  ClothMesh mesh = datasets::ReadMeshFile(f.mesh);
  std::vector<int> order(mesh.num_vertices());
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), std::mt19937(5));
  const MatrixX3d xyz = mesh.xyz;
  for (int k = 0; k < mesh.num_vertices(); ++k) mesh.xyz.row(k) = xyz.row(order[k]);
  const auto shuffled = f.dir / "shuffled.h5";
  datasets::WriteMeshFile(shuffled, mesh);
  const auto out = f.dir / "fit.json";
  const auto r = testing::RunDrapelab("fit --quiet --scene " + f.scene.string() + " --measured " +
                                      shuffled.string() + " --params bend_u --out " + out.string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("does not match the scene"), std::string::npos) << r.output;
  std::ifstream in(out);
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_TRUE(j["mismatch"].is_string()) << j.dump(1);
  EXPECT_NE(j["mismatch"].get<std::string>().find("shuffled.h5"), std::string::npos);
}

TEST(PipelineFit, ExitsOneWhenTheFitDoesNotConvergeAndTwoOnBadInput) {
  const Files f = MakeCantileverFiles();
  const auto out = f.dir / "fit1.json";
  const auto r1 = testing::RunDrapelab("fit --quiet --scene " + f.scene.string() + " --measured " +
                                       f.mesh.string() +
                                       " --params bend_u --max-iterations 1 --out " + out.string());
  EXPECT_EQ(r1.exit_code, 1) << r1.output;
  EXPECT_NE(r1.output.find("did not converge"), std::string::npos) << r1.output;
  const auto r2 =
      testing::RunDrapelab("fit --scene " + f.scene.string() + " --measured " + f.mesh.string() +
                           " --params bend --out " + (f.dir / "x.json").string());
  EXPECT_EQ(r2.exit_code, 2) << r2.output;
  const auto r3 = testing::RunDrapelab("fit --scene " + f.scene.string() + " --measured " +
                                       (f.dir / "missing.h5").string() + " --out " +
                                       (f.dir / "y.json").string());
  EXPECT_EQ(r3.exit_code, 2) << r3.output;
  EXPECT_FALSE(std::filesystem::exists(f.dir / "x.json"));
  EXPECT_FALSE(std::filesystem::exists(f.dir / "y.json"));
  // An unwritable report picture: found before the fit, with fit.json not written (it used to
  // be written first, and the command then failed on the picture).
  const auto r4 = testing::RunDrapelab("fit --quiet --scene " + f.scene.string() + " --measured " +
                                       f.mesh.string() + " --params bend_u --out " +
                                       (f.dir / "z.json").string() + " --png " +
                                       (f.dir / "no_such" / "report.png").string());
  EXPECT_EQ(r4.exit_code, 2) << r4.output;
  EXPECT_NE(r4.output.find("--png output folder"), std::string::npos) << r4.output;
  EXPECT_FALSE(std::filesystem::exists(f.dir / "z.json"));
  // A mesh of a larger grid (pitch ×4): most of it lies off the simulated cloth. The fit used to
  // run on the few vertices left and exit 0 (corner_fold's 21×25 mesh with this scene: 12 of 442).
  ClothMesh larger = datasets::ReadMeshFile(f.mesh);
  larger.uv *= 4.0;
  datasets::WriteMeshFile(f.dir / "larger.h5", larger);
  const auto r5 = testing::RunDrapelab("fit --quiet --scene " + f.scene.string() + " --measured " +
                                       (f.dir / "larger.h5").string() + " --params bend_u --out " +
                                       (f.dir / "w.json").string());
  EXPECT_EQ(r5.exit_code, 2) << r5.output;
  EXPECT_NE(r5.output.find("valid measured vertices lie outside the simulated cloth"),
            std::string::npos)
      << r5.output;
  EXPECT_FALSE(std::filesystem::exists(f.dir / "w.json"));
}

// A pin range that selects no vertex of the cloth: exit 2 naming the scene file and the pin's
// index in it (it was reported without the file, with the index among the range pins only).
TEST(PipelineFit, APinRangeOffTheClothNamesTheSceneAndThePin) {
  const Files f = MakeCantileverFiles();
  nlohmann::json scene = nlohmann::json::parse(std::ifstream(f.scene));
  scene["pins"] = nlohmann::json::parse(R"([{"ij": [[0, 0]]}, {"u_range_m": [5, 6]}])");
  const auto bad = f.dir / "pins_off.json";
  std::ofstream(bad) << scene.dump();
  const auto r = testing::RunDrapelab("fit --quiet --scene " + bad.string() + " --measured " +
                                      f.mesh.string() + " --params bend_u --out " +
                                      (f.dir / "p.json").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find(bad.string() + ": pins[1]: the u/v ranges select no vertex"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(std::filesystem::exists(f.dir / "p.json"));
}

}  // namespace
}  // namespace drapelab
