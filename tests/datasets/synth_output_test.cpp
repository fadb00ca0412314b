// SynthesizeDrape / WriteSynthOutput / `drapelab synth`: scene parsing, the truth.h5 layout of
// DESIGN.md, consistency of every output with the others, atomic folder output.
#include <cmath>
#include <filesystem>
#include <fstream>

#include <Eigen/Core>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "capture/calibration_io.h"
#include "core/error.h"
#include "datasets/h5_store.h"
#include "datasets/synth.h"
#include "sim/scene.h"
#include "testing/test_utils.h"

namespace drapelab::datasets {
namespace {

namespace fs = std::filesystem;

/// A quick scene: coarse mesh, hung by the whole top edge, small images.
constexpr const char* kQuickScene = R"({
  "cloth": {"width_m": 0.42, "height_m": 0.50, "spacing_m": 0.02},
  "pins": [{"v_range_m": [0.5, 0.5], "offset_m": [0, 0, 0]},
           {"u_range_m": [0.42, 0.42], "v_range_m": [0.5, 0.5], "offset_m": [-0.04, 0, 0.03]}],
  "solve": {"mode": "static", "gradient_tolerance_N": 1e-8},
  "pattern": {"type": "tea_towel", "grid": [21, 25], "pitch_m": 0.02, "origin_m": [0.0, 0.0]},
  "cameras": {"image_size_px": [512, 384], "focal_px": 625, "distortion": [-0.05, 0.01, 0, 0, 0],
              "distance_m": 1.0, "render": {"supersampling": 1}}
})";

const SynthResult& QuickResult() {
  static const SynthResult result = [] {
    SynthOptions o;
    o.seed = 5;
    return SynthesizeDrape(sim::ParseScene(kQuickScene, "quick"), o);
  }();
  return result;
}

// The InputError ParsePattern gives for `json` (a pattern object read from s.json), or "no error".
std::string PatternMessage(const std::string& json) {
  try {
    ParsePattern(json, sim::ClothSpec{}, "s.json");
  } catch (const InputError& e) {
    return std::string(e.what());
  }
  return std::string("no error");
}

TEST(SynthPattern, DefaultsAreTheSeedTeaTowelFillingTheCloth) {
  const Pattern p = ParsePattern("", sim::ClothSpec{});
  EXPECT_EQ(p.type, PatternType::kTeaTowel);
  EXPECT_EQ(p.grid.num_u, 21);
  EXPECT_EQ(p.grid.num_v, 25);
  EXPECT_DOUBLE_EQ(p.grid.pitch_u_m, 0.02);
  EXPECT_NEAR(p.grid.origin_uv_m.x(), 0.01, 1e-12);
  EXPECT_NEAR(p.grid.origin_uv_m.y(), 0.01, 1e-12);
  EXPECT_EQ(p.stripes.size(), 2u);
}

TEST(SynthPattern, KeysAreParsedAndUnknownOrBadKeysAreErrors) {
  const Pattern p = ParsePattern(
      R"({"type": "checkerboard", "grid": [9, 11], "pitch_m": 0.03, "origin_m": [0.05, 0.06],
          "dark_rgb": [0.1, 0.2, 0.3], "fluff": {"amplitude": 0.1, "seed": 4}})",
      sim::ClothSpec{});
  EXPECT_EQ(p.type, PatternType::kCheckerboard);
  EXPECT_EQ(p.grid.num_u, 9);
  EXPECT_NEAR(p.grid.origin_uv_m.y(), 0.06, 1e-12);
  EXPECT_NEAR(p.dark_bgr[0], 0.3, 1e-12);  // RGB in the file, BGR inside
  EXPECT_EQ(p.fluff.seed, 4u);
  const auto message = PatternMessage;
  EXPECT_NE(message(R"({"pitch": 0.02})").find("pattern.pitch: unknown key"), std::string::npos);
  EXPECT_NE(message(R"({"type": "plaid"})").find("plaid"), std::string::npos);
  EXPECT_NE(message(R"({"grid": [21]})").find("pattern.grid"), std::string::npos);
  EXPECT_NE(message(R"({"line_width_m": 0.05})").find("line_width_m"), std::string::npos);
  EXPECT_NE(message(R"({"fluff": {"amp": 1}})").find("pattern.fluff.amp"), std::string::npos);
  EXPECT_NE(message(R"({"cloth_rgb": [2, 0, 0]})").find("cloth_rgb"), std::string::npos);
}

TEST(SynthCameras, DefaultsLookAtTheClothFromOneMetreAndBadKeysAreErrors) {
  sim::Scene scene;
  RenderOptions render;
  const RigOptions o = ParseCameras("", scene, &render);
  EXPECT_NEAR((o.target_m - Vector3d(0.21, 0.25, 0)).norm(), 0, 1e-12);
  EXPECT_NEAR((o.eye_m - Vector3d(0.21, 0.25, 1.0)).norm(), 0, 1e-12);
  EXPECT_THROW(ParseCameras(R"({"focal": 100})", scene, &render), InputError);
  EXPECT_THROW(ParseCameras(R"({"distortion": [0, 0, 0]})", scene, &render), InputError);
  EXPECT_THROW(ParseCameras(R"({"render": {"supersampling": 2}})", scene, &render), InputError);
  EXPECT_THROW(ParseCameras(R"({"eye_m": [0, 0, 1], "distance_m": 2})", scene, &render),
               InputError);
  const RigOptions c =
      ParseCameras(R"({"render": {"noise_sigma_dn": 0}, "converge": true})", scene, &render);
  EXPECT_TRUE(c.converge);
  EXPECT_EQ(render.noise_sigma_dn, 0.0);
}

TEST(SynthDrape, TruthIsConsistentAcrossMeshCornersAndCalibration) {
  const SynthResult& r = QuickResult();
  ASSERT_TRUE(r.solve_summary.IsSolutionUsable()) << r.solve_summary.BriefReport();
  const CornerTruth& c = r.render.corners;
  const ClothMesh& mesh = r.render.mesh_in_left;
  // With the grid origin at the cloth corner every intersection is a vertex of the 20 mm sim
  // mesh: /mesh carries its ij and the
  // same position as /truth/corners/xyz.
  int labelled = 0;
  double worst_xyz = 0, worst_px = 0;
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    if (mesh.ij(k, 0) < 0) continue;
    ++labelled;
    const int n = mesh.ij(k, 0) + 21 * mesh.ij(k, 1);
    worst_xyz = std::max(worst_xyz, (mesh.xyz.row(k) - c.xyz.row(n)).norm());
  }
  EXPECT_EQ(labelled, 21 * 25);
  EXPECT_LT(worst_xyz, 1e-12);
  for (int k = 0; k < c.size(); ++k) {
    Vector2d l, rr;
    ASSERT_TRUE(ProjectPoint(r.render.calibration.left, c.xyz.row(k).transpose(), &l));
    ASSERT_TRUE(ProjectPoint(
        r.render.calibration.right,
        r.render.calibration.R * c.xyz.row(k).transpose() + r.render.calibration.T, &rr));
    worst_px = std::max({worst_px, (l - c.px_left.row(k).transpose()).norm(),
                         (rr - c.px_right.row(k).transpose()).norm()});
  }
  EXPECT_LT(worst_px, 1e-9);
  // The top edge hangs where it was pinned: 1 m in front of the cameras.
  EXPECT_NEAR(c.xyz(21 * 24 + 10, 2), 1.0, 0.02);
}

TEST(SynthOutput, WritesTheDesignLayoutAndReadsBack) {
  const SynthResult& r = QuickResult();
  const fs::path dir = testing::TempDir() / "synth_out";
  WriteSynthOutput(dir, r);
  for (const char* name : {"left.png", "right.png", "calib.yaml", "truth.h5"}) {
    EXPECT_TRUE(fs::is_regular_file(dir / name)) << name;
  }
  // Nothing else (no temporary folder left beside it).
  int siblings = 0;
  for (const auto& e : fs::directory_iterator(dir.parent_path()))
    siblings += e.path().filename().string().find("synth_out") != std::string::npos;
  EXPECT_EQ(siblings, 1);

  const cv::Mat left = cv::imread((dir / "left.png").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(left.empty());
  EXPECT_EQ(cv::norm(left, r.render.left, cv::NORM_INF), 0.0);

  const StereoCalibration calib = capture::ReadCalibrationYaml(dir / "calib.yaml");
  EXPECT_EQ(calib.image_width, 512);
  EXPECT_LT((calib.left.K - r.render.calibration.left.K).norm(), 1e-9);
  EXPECT_LT((calib.T - r.render.calibration.T).norm(), 1e-12);
  EXPECT_LT((calib.left.distortion - r.render.calibration.left.distortion).norm(), 1e-12);

  const H5File file = H5File::OpenRead(dir / "truth.h5");
  const ClothMesh mesh = ReadMesh(file, "/mesh");
  EXPECT_LT(testing::MaxAbsDiff(mesh.xyz, r.render.mesh_in_left.xyz), 1e-12);
  EXPECT_EQ(testing::MaxAbsDiff(mesh.ij, r.render.mesh_in_left.ij), 0.0);
  const cv::Mat depth = file.ReadImage("/truth/depth");
  ASSERT_EQ(depth.type(), CV_32FC1);
  EXPECT_EQ(depth.rows, 384);
  const cv::Mat mask = file.ReadImage("/truth/mask");
  ASSERT_EQ(mask.type(), CV_8UC1);
  EXPECT_EQ(cv::countNonZero(mask), cv::countNonZero(r.render.mask_left));
  const int n = 21 * 25;
  EXPECT_EQ(file.ReadMatrixI("/truth/corners/ij", 2).rows(), n);
  EXPECT_LT(testing::MaxAbsDiff(file.ReadMatrixD("/truth/corners/uv", 2), r.render.corners.uv),
            1e-15);
  EXPECT_LT(testing::MaxAbsDiff(file.ReadMatrixD("/truth/corners/xyz", 3), r.render.corners.xyz),
            1e-15);
  EXPECT_LT(
      testing::MaxAbsDiff(file.ReadMatrixD("/truth/corners/px_left", 2), r.render.corners.px_left),
      1e-12);
  EXPECT_LT(testing::MaxAbsDiff(file.ReadMatrixD("/truth/corners/px_right", 2),
                                r.render.corners.px_right),
            1e-12);
  EXPECT_EQ(file.ReadMatrixU8("/truth/corners/visible_left", 1).rows(), n);
  EXPECT_EQ(file.ReadMatrixU8("/truth/corners/visible_right", 1).rows(), n);
  EXPECT_LT(testing::MaxAbsDiff(file.ReadMatrixD("/truth/corners/across_px_per_m_left", 2),
                                r.render.corners.across_px_per_m_left),
            1e-9);
  EXPECT_LT(testing::MaxAbsDiff(file.ReadMatrixD("/truth/corners/across_px_per_m_right", 2),
                                r.render.corners.across_px_per_m_right),
            1e-9);
  EXPECT_NEAR(file.GetAttributeDouble("/truth", "bend_u_Nm"), r.scene.material.bend_u_Nm, 1e-20);
  EXPECT_NE(file.GetAttributeString("/truth", "pattern").find("tea_towel"), std::string::npos);
  EXPECT_NE(file.GetAttributeString("/truth", "cameras").find("R_left_from_world"),
            std::string::npos);
}

TEST(SynthOutput, ReplacesItsOwnOutputButNotForeignFolders) {
  const SynthResult& r = QuickResult();
  const fs::path dir = testing::TempDir() / "replace";
  WriteSynthOutput(dir, r);
  WriteSynthOutput(dir, r);  // its own output: replaced
  EXPECT_TRUE(fs::is_regular_file(dir / "truth.h5"));
  std::ofstream(dir / "notes.txt") << "mine";
  EXPECT_THROW(WriteSynthOutput(dir, r), InputError);
  EXPECT_TRUE(fs::is_regular_file(dir / "notes.txt"));
  EXPECT_THROW(WriteSynthOutput(testing::TempDir() / "no_such_parent" / "out", r), InputError);
}

TEST(SynthCli, BadInputExitsWithCode2NamingTheFileAndKey) {
  const fs::path dir = testing::TempDir();
  const fs::path scene = dir / "bad_pattern.json";
  std::ofstream(scene) << R"({"pattern": {"pitch": 0.02}})";
  const auto bad =
      testing::RunDrapelab("synth --scene " + scene.string() + " --out " + (dir / "o").string());
  EXPECT_EQ(bad.exit_code, 2) << bad.output;
  EXPECT_NE(bad.output.find("bad_pattern.json"), std::string::npos) << bad.output;
  EXPECT_NE(bad.output.find("pattern.pitch"), std::string::npos) << bad.output;
  EXPECT_FALSE(fs::exists(dir / "o"));
  const auto missing = testing::RunDrapelab("synth --scene " + (dir / "missing.json").string() +
                                            " --out " + (dir / "o").string());
  EXPECT_EQ(missing.exit_code, 2) << missing.output;
  // A pin range that selects no vertex is found building the cloth; it used to be reported
  // without the file ("drapelab: error: pins[0]: ...").
  const fs::path pins = dir / "pins_off_the_cloth.json";
  std::ofstream(pins) << R"({"cloth": {"width_m": 0.1, "height_m": 0.1, "spacing_m": 0.02},
    "pins": [{"u_range_m": [5, 6], "v_range_m": [5, 6]}]})";
  const auto off =
      testing::RunDrapelab("synth --scene " + pins.string() + " --out " + (dir / "o").string());
  EXPECT_EQ(off.exit_code, 2) << off.output;
  EXPECT_NE(off.output.find(pins.string() + ": pins[0]: the u/v ranges select no vertex"),
            std::string::npos)
      << off.output;
  EXPECT_FALSE(fs::exists(dir / "o"));
  // A negative --supersampling was taken for the default (exit 0).
  const fs::path good = dir / "good.json";
  std::ofstream(good) << R"({"cloth": {"width_m": 0.1, "height_m": 0.1, "spacing_m": 0.02},
    "pins": [{"v_range_m": [0.1, 0.1]}]})";
  const auto ss = testing::RunDrapelab("synth --scene " + good.string() +
                                       " --supersampling -3 --out " + (dir / "o").string());
  EXPECT_EQ(ss.exit_code, 2) << ss.output;
  EXPECT_NE(ss.output.find("supersampling must be odd in [1, 7], got -3"), std::string::npos)
      << ss.output;
  EXPECT_FALSE(fs::exists(dir / "o"));
  // A negative seed was taken as 2⁶⁴ − 1, one past 2⁶⁴ − 1 wrapped round (both exit 0).
  for (const std::string seed : {"-1", "18446744073709551616"}) {
    const auto bad_seed = testing::RunDrapelab("synth --scene " + good.string() + " --seed " +
                                               seed + " --out " + (dir / "o").string());
    EXPECT_EQ(bad_seed.exit_code, 2) << bad_seed.output;
    EXPECT_NE(bad_seed.output.find("--seed: expected a whole number from 0 to "
                                   "18446744073709551615, got '" +
                                   seed + "'"),
              std::string::npos)
        << bad_seed.output;
    EXPECT_FALSE(fs::exists(dir / "o"));
  }
}

TEST(SynthScenes, BundledScenesParse) {
  for (const char* name : {"seed_top_edge", "two_corner", "corner_fold", "rotated"}) {
    const fs::path path =
        testing::SourceDir() / "datasets" / "scenes" / (std::string(name) + ".json");
    const sim::Scene scene = sim::LoadScene(path.string());
    RenderOptions render;
    const Pattern p = ParsePattern(scene.pattern_json, scene.cloth, path.string());
    EXPECT_EQ(p.grid.num_u, 21) << name;
    EXPECT_EQ(p.grid.num_v, 25) << name;
    EXPECT_NO_THROW(MakeStereoRig(ParseCameras(scene.cameras_json, scene, &render, path.string())))
        << name;
  }
}

TEST(SynthPattern, AGridTooLargeToRenderIsRefusedNamingTheKey) {
  // [100000, 100000] overflowed num_u·num_v and synth was killed by the OOM killer.
  const auto message = PatternMessage;
  const std::string huge = message(R"({"grid": [100000, 100000]})");
  EXPECT_NE(huge.find("s.json: pattern.grid: a 100000 × 100000 grid has 1e+10 intersections, "
                      "more than the 4000000"),
            std::string::npos)
      << huge;
  EXPECT_NE(message(R"({"grid": [2147483647, 3]})").find("pattern.grid"), std::string::npos);
  // The default grid fills the cloth at the pitch: a 1 µm pitch is refused by that key.
  const std::string fine =
      message(R"({"pitch_m": 1e-6, "line_width_m": 1e-7, "yellow_line_width_m": 1e-7})");
  EXPECT_NE(fine.find("s.json: pattern.pitch_m"), std::string::npos) << fine;
  EXPECT_EQ(message(R"({"grid": [2000, 2000], "pitch_m": 0.0002, "line_width_m": 5e-5,
                        "yellow_line_width_m": 5e-5})"),
            "no error");
  Pattern p;
  p.grid.num_u = p.grid.num_v = 100000;
  EXPECT_THROW(p.Validate("pattern"), InputError);
  // SynthesizeDrape refuses the scene before its solve.
  sim::Scene scene = sim::ParseScene(kQuickScene, "quick");
  scene.pattern_json = R"({"grid": [100000, 100000]})";
  EXPECT_THROW(SynthesizeDrape(scene), InputError);
}

TEST(SynthMemory, ImagesAndGridsBeyondTheMemoryBudgetAreRefusedBeforeTheWork) {
  const Pattern pattern = ParsePattern("", sim::ClothSpec{});
  const sim::Scene scene;
  RenderOptions render;
  RigOptions rig = ParseCameras("", scene, &render);
  // The seed's 1024×768 pair: measured peak 80 MB.
  EXPECT_LT(EstimateSynthMemory_bytes(pattern, rig, render), 200e6);
  EXPECT_NO_THROW(CheckSynthMemory(pattern, rig, render, "s.json", 200e6));
  rig.image_width = rig.image_height = 16384;  // the largest image RigOptions allows
  EXPECT_GT(EstimateSynthMemory_bytes(pattern, rig, render), 16e9);
  try {
    CheckSynthMemory(pattern, rig, render, "s.json", 8e9);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("s.json: cameras.image_size_px: synth would need about"),
              std::string::npos)
        << e.what();
  }
  rig = ParseCameras("", scene, &render);
  Pattern fine = pattern;
  fine.grid.num_u = fine.grid.num_v = 2000;
  try {
    CheckSynthMemory(fine, rig, render, "s.json", 0.5e9);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("s.json: pattern.grid: synth would need"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace drapelab::datasets
