// `drapelab simulate`: outputs, exit codes and error messages (DESIGN.md CLI contract).
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <sys/stat.h>

#include "datasets/h5_store.h"
#include "testing/test_utils.h"

namespace drapelab {
namespace {

namespace fs = std::filesystem;

fs::path WriteScene(const fs::path& dir, const std::string& name, const std::string& solve,
                    const std::string& material_extra = "") {
  const fs::path path = dir / name;
  std::ofstream(path) << R"({"cloth": {"width_m": 0.2, "height_m": 0.2, "spacing_m": 0.02},
 "material": {"density_kg_m2": 0.2, "stretch_u_N_m": 50, "stretch_v_N_m": 50, "shear_N_m": 5,
              "bend_u_Nm": 1e-5, "bend_v_Nm": 1e-5)"
                      << material_extra << R"(},
 "placement": {"origin_m": [0, 0, 0], "u_axis": [1, 0, 0], "v_axis": [0, 1, 0.3]},
 "pins": [{"u_range_m": [0, 0], "v_range_m": [0.2, 0.2]}, {"u_range_m": [0.2, 0.2], "v_range_m": [0.2, 0.2]}],
 "gravity_m_s2": [0, -9.81, 0],
 "solve": )" << solve << "}";
  return path;
}

TEST(SimulateCli, StaticWritesResultCsvAndPly) {
  const fs::path dir = testing::TempDir();
  const fs::path scene = WriteScene(dir, "scene.json", R"({"mode": "static"})");
  const auto r = testing::RunDrapelab(
      "simulate --quiet --scene " + scene.string() + " --out " + (dir / "r.h5").string() +
      " --csv " + (dir / "v.csv").string() + " --ply " + (dir / "r.ply").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(fs::exists(dir / "r.h5"));
  EXPECT_TRUE(fs::exists(dir / "r.ply"));
  std::ifstream csv(dir / "v.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header, "u_m,v_m,x_m,y_m,z_m");
  int rows = 0;
  for (std::string line; std::getline(csv, line);) ++rows;
  EXPECT_EQ(rows, 11 * 11);
}

// On a drape tester (one disk obstacle) simulate reports the Cusick drape coefficient and stores
// it in result.h5; other scenes have none.
TEST(SimulateCli, ACusickDrapeReportsItsDrapeCoefficient) {
  const fs::path dir = testing::TempDir();
  const auto r = testing::RunDrapelab(
      "simulate --scene " +
      (testing::SourceDir() / "datasets" / "experiments" / "cusick.json").string() + " --out " +
      (dir / "cusick.h5").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const size_t at = r.output.find("Cusick drape coefficient ");
  ASSERT_NE(at, std::string::npos) << r.output;
  const double printed = std::stod(r.output.substr(at + 25));
  const auto file = datasets::H5File::OpenRead(dir / "cusick.h5");
  const double stored = file.GetAttributeDouble("/", "cusick_drape_coefficient");
  EXPECT_NEAR(printed, stored, 5e-4);
  EXPECT_GT(stored, 0.0);
  EXPECT_LT(stored, 1.0);
  // The 30 cm disc, meshed at 1 cm: within 2 % of π r².
  EXPECT_NEAR(file.GetAttributeDouble("/", "cusick_specimen_area_m2"), M_PI * 0.15 * 0.15,
              0.02 * M_PI * 0.15 * 0.15);
  EXPECT_NEAR(file.GetAttributeDouble("/", "cusick_disk_area_m2"), M_PI * 0.09 * 0.09, 1e-9);
  // The drape falls into eight nodes (as its render shows, docs/cusick.md).
  EXPECT_NE(r.output.find("; 8 nodes"), std::string::npos) << r.output;
  EXPECT_EQ(file.GetAttributeDouble("/", "cusick_nodes"), 8.0);
  // Without a disk: no coefficient.
  const fs::path scene = WriteScene(dir, "scene.json", R"({"mode": "static"})");
  const auto plain = testing::RunDrapelab("simulate --scene " + scene.string() + " --out " +
                                          (dir / "plain.h5").string());
  ASSERT_EQ(plain.exit_code, 0) << plain.output;
  EXPECT_EQ(plain.output.find("drape coefficient"), std::string::npos) << plain.output;
  EXPECT_FALSE(
      datasets::H5File::OpenRead(dir / "plain.h5").HasAttribute("/", "cusick_drape_coefficient"));
  // A disk larger than the specimen: the drape is written, without a coefficient.
  const fs::path big = dir / "big_disk.json";
  std::ofstream(big) << R"({"cloth": {"width_m": 0.1, "height_m": 0.1, "spacing_m": 0.02},
 "placement": {"origin_m": [-0.05, 0, 0.05], "u_axis": [1, 0, 0], "v_axis": [0, 0, -1]},
 "pins": [{"u_range_m": [0.04, 0.06], "v_range_m": [0.04, 0.06]}],
 "gravity_m_s2": [0, -9.81, 0],
 "obstacles": [{"type": "disk", "center_m": [0, -0.001, 0], "normal": [0, 1, 0],
                "radius_m": 0.09, "thickness_m": 0.005}],
 "solve": {"mode": "static"}})";
  const auto on_big = testing::RunDrapelab("simulate --scene " + big.string() + " --out " +
                                           (dir / "big.h5").string());
  ASSERT_EQ(on_big.exit_code, 0) << on_big.output;
  EXPECT_NE(on_big.output.find("no Cusick drape coefficient: drape coefficient: the specimen"),
            std::string::npos)
      << on_big.output;
  EXPECT_FALSE(
      datasets::H5File::OpenRead(dir / "big.h5").HasAttribute("/", "cusick_drape_coefficient"));
}

// From a flat, symmetric start the square mesh on the round disk keeps the solve in
// configurations with the mesh's four-fold symmetry, whose node counts are multiples of 4. With
// the bundled experiment's imperfection (placement.imperfection_m) the specimens of --repeats
// leave them.
TEST(SimulateCli, RepeatsACusickTestOnImperfectSpecimens) {
  const fs::path dir = testing::TempDir();
  std::ifstream in(testing::SourceDir() / "datasets" / "experiments" / "cusick.json");
  std::stringstream text;
  text << in.rdbuf();
  std::string json = text.str();
  const std::string imperfection = R"("imperfection_m": 1e-4)";
  ASSERT_NE(json.find(imperfection), std::string::npos);
  const fs::path symmetric = dir / "symmetric.json",
                 imperfect = testing::SourceDir() / "datasets" / "experiments" / "cusick.json";
  json.replace(json.find(imperfection), imperfection.size(), R"("imperfection_m": 0)");
  std::ofstream(symmetric) << json;

  const auto plain = testing::RunDrapelab("simulate --scene " + symmetric.string() + " --out " +
                                          (dir / "s.h5").string());
  ASSERT_EQ(plain.exit_code, 0) << plain.output;
  const double symmetric_nodes =
      datasets::H5File::OpenRead(dir / "s.h5").GetAttributeDouble("/", "cusick_nodes");
  EXPECT_EQ(std::fmod(symmetric_nodes, 4.0), 0.0) << symmetric_nodes << " nodes";

  const auto r = testing::RunDrapelab("simulate --scene " + imperfect.string() + " --out " +
                                      (dir / "r.h5").string() + " --repeats 3");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::printf("%s", r.output.c_str());
  EXPECT_NE(r.output.find("over 3 specimens (placement.imperfection_seed 1–3): DC "),
            std::string::npos)
      << r.output;
  const auto file = datasets::H5File::OpenRead(dir / "r.h5");
  const auto rows = file.ReadMatrixD("/cusick_repeats", 4);
  ASSERT_EQ(rows.rows(), 3);
  bool not_four_fold = false;
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(rows(k, 0), k + 1) << "seed";
    EXPECT_GT(rows(k, 1), 0.0);
    EXPECT_LT(rows(k, 1), 1.0);
    EXPECT_LT(rows(k, 3), 0.0) << "energy J";
    not_four_fold = not_four_fold || std::fmod(rows(k, 2), 4.0) != 0.0;
  }
  // The mean and SD of the DCs, as the report prints them.
  const double mean = (rows(0, 1) + rows(1, 1) + rows(2, 1)) / 3;
  EXPECT_NEAR(file.GetAttributeDouble("/cusick_repeats", "dc_mean"), mean, 1e-12);
  double sum2 = 0;
  for (int k = 0; k < 3; ++k) sum2 += (rows(k, 1) - mean) * (rows(k, 1) - mean);
  EXPECT_NEAR(file.GetAttributeDouble("/cusick_repeats", "dc_sd"), std::sqrt(sum2 / 2), 1e-12);
  // The first row is the drape the file holds.
  EXPECT_EQ(rows(0, 1), file.GetAttributeDouble("/", "cusick_drape_coefficient"));
  EXPECT_TRUE(not_four_fold) << "every imperfect specimen kept a four-fold symmetric drape";

  // Refused before any solve: repeats of the same start, and repeats of no drape test.
  const auto same = testing::RunDrapelab("simulate --scene " + symmetric.string() + " --out " +
                                         (dir / "x.h5").string() + " --repeats 2");
  EXPECT_EQ(same.exit_code, 2) << same.output;
  EXPECT_NE(same.output.find("needs placement.imperfection_m > 0"), std::string::npos)
      << same.output;
  const fs::path hang = WriteScene(dir, "hang.json", R"({"mode": "static"})");
  const auto no_disk = testing::RunDrapelab("simulate --scene " + hang.string() + " --out " +
                                            (dir / "y.h5").string() + " --repeats 2");
  EXPECT_EQ(no_disk.exit_code, 2) << no_disk.output;
  EXPECT_FALSE(fs::exists(dir / "x.h5"));
  EXPECT_FALSE(fs::exists(dir / "y.h5"));
}

TEST(SimulateCli, DynamicWritesFrames) {
  const fs::path dir = testing::TempDir();
  const fs::path scene = WriteScene(
      dir, "dyn.json", R"({"mode": "dynamic", "dt_s": 0.0333, "steps": 6, "frame_every": 3})");
  const auto r =
      testing::RunDrapelab("simulate --quiet --scene " + scene.string() + " --out " +
                           (dir / "d.h5").string() + " --ply-frames " + (dir / "frames").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(fs::exists(dir / "frames" / "frame_00000.ply"));
  EXPECT_TRUE(fs::exists(dir / "frames" / "frame_00002.ply"));  // steps 0, 3, 6
  EXPECT_FALSE(fs::exists(dir / "frames" / "frame_00003.ply"));
}

TEST(SimulateCli, ExactAndInexactStepsAgree) {
  const fs::path dir = testing::TempDir();
  const fs::path scene = WriteScene(
      dir, "dyn.json", R"({"mode": "dynamic", "dt_s": 0.0333, "steps": 6, "frame_every": 6})");
  for (const char* step : {"exact", "inexact"}) {
    const auto r =
        testing::RunDrapelab("simulate --step " + std::string(step) + " --scene " + scene.string() +
                             " --out " + (dir / (std::string(step) + ".h5")).string() + " --csv " +
                             (dir / (std::string(step) + ".csv")).string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
    // The report says how the steps were solved (exact: a factorization each).
    const std::string mode = "implicit Euler (" + std::string(step) + " step): 6 steps";
    EXPECT_NE(r.output.find(mode), std::string::npos) << r.output;
    if (std::string(step) == "exact") {
      EXPECT_NE(r.output.find("6 CHOLMOD factorizations"), std::string::npos) << r.output;
    }
  }
  // Same final vertices to well under a millimetre (6 steps of the swinging sheet).
  std::ifstream a(dir / "exact.csv"), b(dir / "inexact.csv");
  std::string la, lb;
  std::getline(a, la), std::getline(b, lb);  // headers
  double worst = 0.0;
  int rows = 0;
  while (std::getline(a, la) && std::getline(b, lb)) {
    std::stringstream sa(la), sb(lb);
    std::string fa, fb;
    for (int c = 0; c < 5 && std::getline(sa, fa, ',') && std::getline(sb, fb, ','); ++c)
      if (c >= 2) worst = std::max(worst, std::abs(std::stod(fa) - std::stod(fb)));
    ++rows;
  }
  EXPECT_GT(rows, 100);
  EXPECT_LT(worst, 1e-4) << "largest coordinate difference " << worst << " m";
  const auto bad = testing::RunDrapelab("simulate --step fast --scene " + scene.string() +
                                        " --out " + (dir / "bad.h5").string());
  EXPECT_EQ(bad.exit_code, 2) << bad.output;
  EXPECT_NE(bad.output.find("--step"), std::string::npos) << bad.output;
  EXPECT_FALSE(fs::exists(dir / "bad.h5"));
}

TEST(SimulateCli, AnUnwritableOutputStopsItBeforeTheSolve) {
  const fs::path dir = testing::TempDir();
  const fs::path scene = WriteScene(dir, "ok.json", R"({"mode": "static"})");
  const auto r = testing::RunDrapelab("simulate --quiet --scene " + scene.string() + " --out " +
                                      (dir / "r.h5").string() + " --ply " +
                                      (dir / "no_such" / "r.ply").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--ply output folder"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "r.h5"));  // was written before the PLY failed
}

// The scene's pattern and cameras sections are synth's, but one scene file serves every command:
// simulate checks them too (a bad one was accepted, and found only by synth).
TEST(SimulateCli, BadPatternOrCamerasSectionsAreExitTwoNamingTheKey) {
  const fs::path dir = testing::TempDir();
  const fs::path pattern =
      WriteScene(dir, "pattern.json", R"({"mode": "static"}, "pattern": {"pitch": 0.02})");
  auto r = testing::RunDrapelab("simulate --quiet --scene " + pattern.string() + " --out " +
                                (dir / "r.h5").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find(pattern.string() + ": pattern.pitch: unknown key"), std::string::npos)
      << r.output;
  const fs::path cameras =
      WriteScene(dir, "cameras.json", R"({"mode": "static"}, "cameras": {"focal_px": -3})");
  r = testing::RunDrapelab("simulate --quiet --scene " + cameras.string() + " --out " +
                           (dir / "r.h5").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("focal_px must be positive"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "r.h5"));
}

// The assembly uses one or two threads; a thread count out of [1, 1024] is refused by name (100000
// was accepted and ran on two).
TEST(SimulateCli, AThreadCountOutOfRangeIsRefusedByName) {
  const fs::path dir = testing::TempDir();
  const fs::path scene = WriteScene(dir, "ok.json", R"({"mode": "static"})");
  for (const std::string threads : {"0", "100000", "-2"}) {
    const auto r = testing::RunDrapelab("simulate --quiet --scene " + scene.string() + " --out " +
                                        (dir / "r.h5").string() + " --threads " + threads);
    EXPECT_EQ(r.exit_code, 2) << threads << ": " << r.output;
    EXPECT_NE(r.output.find("--threads"), std::string::npos) << r.output;
    EXPECT_FALSE(fs::exists(dir / "r.h5"));
  }
}

// Every frame is held in memory: a run that cannot hold them is refused before stepping (it used
// to step until memory ran out).
TEST(SimulateCli, TooManyFramesForTheMemoryIsRefusedUpFront) {
  const fs::path dir = testing::TempDir();
  const fs::path scene =
      WriteScene(dir, "long.json",
                 R"({"mode": "dynamic", "dt_s": 0.0333, "steps": 1000000000, "frame_every": 1})");
  const auto r = testing::RunDrapelab("simulate --quiet --scene " + scene.string() + " --out " +
                                      (dir / "l.h5").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("raise solve.frame_every"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "l.h5"));
}

TEST(SimulateCli, BadKeyIsExitTwoNamingTheKey) {
  const fs::path dir = testing::TempDir();
  const fs::path scene = WriteScene(dir, "bad.json", R"({"mode": "static"})", R"(, "bend_u": 1)");
  const auto r = testing::RunDrapelab("simulate --scene " + scene.string() + " --out " +
                                      (dir / "b.h5").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("material.bend_u: unknown key (did you mean bend_u_Nm?)"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(dir / "b.h5"));
}

TEST(SimulateCli, NonConvergenceIsExitOneAndWritesNothing) {
  const fs::path dir = testing::TempDir();
  const fs::path scene = WriteScene(dir, "hard.json", R"({"mode": "static", "max_iterations": 1})");
  const auto r = testing::RunDrapelab("simulate --scene " + scene.string() + " --out " +
                                      (dir / "h.h5").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("did not converge"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "h.h5"));
}

// Bad scenes that only parsing numbers or building the cloth finds: exit 2 naming the file. A
// number beyond double (1e999) used to be "internal error: [json.exception.out_of_range.406]" with
// exit 1; a pin range selecting no vertex and a cloth too large for its spacing did not name the
// file (and a 1e308 m cloth was "degenerate rest triangle").
TEST(SimulateCli, SceneErrorsFoundBuildingTheClothNameTheFile) {
  const fs::path dir = testing::TempDir();
  const struct {
    const char* name;
    const char* json;
    const char* message;
  } cases[] = {
      {"overflow.json", R"({"cloth": {"width_m": 1e999}})", "invalid JSON"},
      {"pins.json", R"({"cloth": {"width_m": 0.1, "height_m": 0.1, "spacing_m": 0.02},
        "pins": [{"u_range_m": [5, 6], "v_range_m": [5, 6]}]})",
       "pins[0]: the u/v ranges select no vertex"},
      {"huge.json", R"({"cloth": {"width_m": 1e308, "height_m": 0.1, "spacing_m": 0.02}})",
       "is too large"},
      {"fine.json", R"({"cloth": {"width_m": 100, "height_m": 100, "spacing_m": 0.001}})",
       "is too large"},
  };
  for (const auto& c : cases) {
    const fs::path scene = dir / c.name;
    std::ofstream(scene) << c.json;
    const auto r = testing::RunDrapelab("simulate --quiet --scene " + scene.string() + " --out " +
                                        (dir / "r.h5").string());
    EXPECT_EQ(r.exit_code, 2) << c.name << ": " << r.output;
    EXPECT_NE(r.output.find("drapelab: error: " + scene.string() + ": "), std::string::npos)
        << c.name << ": " << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.name << ": " << r.output;
    EXPECT_FALSE(fs::exists(dir / "r.h5")) << c.name;
  }
}

std::string FileText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// An output that is the scene, or another output, exited 0: the scene overwritten by result.h5,
// or one output lost. A fifo (like /dev/full, which printed "wrote /dev/full") was replaced by a
// regular file. Each is refused before the solve, naming both options.
TEST(SimulateCli, AnOutputThatIsTheSceneOrAnotherOutputIsRefused) {
  const fs::path dir = testing::TempDir();
  const fs::path scene = WriteScene(dir, "scene.json", R"({"mode": "static"})");
  const std::string scene_text = FileText(scene);
  fs::create_symlink(scene, dir / "link.json");
  ASSERT_EQ(::mkfifo((dir / "fifo").c_str(), 0600), 0);
  const fs::path out = dir / "r.h5";
  const struct {
    std::string args, message;
  } cases[] = {
      {"--out " + scene.string(), "--out is the same file as the --scene input"},
      {"--out " + (dir / "link.json").string(), "--out is the same file as the --scene input"},
      {"--out " + out.string() + " --csv " + scene.string(),
       "--csv is the same file as the --scene input"},
      {"--out " + out.string() + " --csv " + out.string(),
       "--csv is the same file as the --out output"},
      {"--out " + out.string() + " --csv " + (dir / "v.csv").string() + " --ply " +
           (dir / "v.csv").string(),
       "--ply is the same file as the --csv output"},
      {"--out " + (dir / "fifo").string(), "--out is a fifo, not a regular file"},
      {"--out " + out.string() + " --ply-frames " + scene.string(),
       "the --ply-frames output folder is the same path as the --scene input"},
  };
  for (const auto& c : cases) {
    const auto r =
        testing::RunDrapelab("simulate --quiet --scene " + scene.string() + " " + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.args << "\n" << r.output;
    EXPECT_EQ(FileText(scene), scene_text) << c.args;
    EXPECT_FALSE(fs::exists(out)) << c.args;
    EXPECT_FALSE(fs::exists(dir / "v.csv")) << c.args;
  }
  EXPECT_TRUE(fs::is_fifo(dir / "fifo"));
  EXPECT_TRUE(fs::is_symlink(dir / "link.json"));
}

}  // namespace
}  // namespace drapelab
