// Every command refuses an output that is one of its inputs or another of its outputs, before any
// work, naming both options (core/atomic_file.h RequireSeparateOutputs); the commands whose own
// CLI tests live elsewhere are simulate (tests/sim), cusick (tests/measure), fit (tests/fit),
// capture (tests/capture) and maps (tests/datasets). Also measure's grid options out of range.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "capture/capture_types.h"
#include "datasets/h5_store.h"
#include "testing/test_utils.h"

namespace drapelab {
namespace {

namespace fs = std::filesystem;

std::string FileText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

std::string Quoted(const fs::path& path) {
  return testing::ShellQuote(path);
}

/// A small capture with a colour image and points (no grid to find: the checks come first).
fs::path WriteSmallCapture(const fs::path& dir) {
  capture::Capture cap;
  cap.color = cv::Mat(40, 60, CV_8UC3, cv::Scalar(200, 180, 160));
  cap.mask = cv::Mat(40, 60, CV_8UC1, cv::Scalar(1));
  cap.depth = cv::Mat(40, 60, CV_32FC1, cv::Scalar(1.0f));
  cap.points = cv::Mat(40, 60, CV_32FC3, cv::Scalar(0.0f, 0.0f, 1.0f));
  const fs::path path = dir / "cap.h5";
  auto file = datasets::H5File::Create(path);
  datasets::WriteCapture(file, cap);
  file.Commit();
  return path;
}

struct Case {
  std::string args, message;
};

/// Runs `drapelab <command><case.args>` for each case: exit 2, the message, and every file of
/// `kept` unchanged and no file of `absent` created.
void ExpectRefused(const std::string& command, const std::vector<Case>& cases,
                   const std::vector<fs::path>& kept, const std::vector<fs::path>& absent) {
  std::vector<std::string> before;
  for (const fs::path& path : kept) before.push_back(FileText(path));
  for (const Case& c : cases) {
    const auto r = testing::RunDrapelab(command + c.args);
    EXPECT_EQ(r.exit_code, 2) << command << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << command << c.args << "\n" << r.output;
    for (size_t k = 0; k < kept.size(); ++k)
      EXPECT_EQ(FileText(kept[k]), before[k]) << command << c.args << ": " << kept[k];
    for (const fs::path& path : absent)
      EXPECT_FALSE(fs::exists(path)) << command << c.args << ": " << path;
  }
}

// `measure --out` or `--overlay` the --capture exited 0 with the capture overwritten, and
// `--csv` the `--out` file lost the mesh.
TEST(OutputPaths, MeasureRefusesAnOutputThatIsAnInputOrAnotherOutput) {
  const fs::path dir = testing::TempDir();
  const fs::path cap = WriteSmallCapture(dir);
  std::ofstream(dir / "calib.yaml") << "not read";
  std::ofstream(dir / "right.png") << "not read";
  std::ofstream(dir / "overrides.json") << "{}";
  const fs::path mesh = dir / "mesh.h5", csv = dir / "corners.csv";
  const std::string measure = "measure --capture " + Quoted(cap) + " --grid 5x5 --pitch-mm 20";
  ExpectRefused(
      measure,
      {{" --out " + Quoted(cap), "--out is the same file as the --capture input"},
       {" --out " + Quoted(mesh) + " --overlay " + Quoted(cap),
        "--overlay is the same file as the --capture input"},
       {" --out " + Quoted(mesh) + " --csv " + Quoted(mesh),
        "--csv is the same file as the --out output"},
       {" --out " + Quoted(mesh) + " --csv " + Quoted(csv) + " --overlay " + Quoted(csv),
        "--overlay is the same file as the --csv output"},
       {" --calib " + Quoted(dir / "calib.yaml") + " --out " + Quoted(dir / "calib.yaml"),
        "--out is the same file as the --calib input"},
       {" --right " + Quoted(dir / "right.png") + " --calib " + Quoted(dir / "calib.yaml") +
            " --out " + Quoted(mesh) + " --overlay " + Quoted(dir / "right.png"),
        "--overlay is the same file as the --right input"},
       {" --overrides " + Quoted(dir / "overrides.json") + " --out " + Quoted(mesh) + " --csv " +
            Quoted(dir / "overrides.json"),
        "--csv is the same file as the --overrides input"},
       // An .obj heightfield writes its texture beside it.
       {" --out " + Quoted(mesh) + " --heightfield " + Quoted(dir / "h.obj") + " --overlay " +
            Quoted(dir / "h.png"),
        "--heightfield (its texture .png) is the same file as the --overlay output"},
       {" --out " + Quoted(mesh) + " --debug-dir " + Quoted(cap),
        "the --debug-dir output folder is the same path as the --capture input"},
       // --store-uv rewrites the capture on purpose, but no other output may be it.
       {" --store-uv --out " + Quoted(cap), "--out is the same file as the --capture input"}},
      {cap, dir / "calib.yaml", dir / "right.png", dir / "overrides.json"}, {mesh, csv});
}

// --grid-origin-mm -1e300 0 exited 0 with a mesh.h5 its own reader refuses ("every triangle has
// zero rest area"); so did a pitch of 1e-300 mm.
TEST(OutputPaths, MeasureRefusesAbsurdGridOriginsAndPitches) {
  const fs::path dir = testing::TempDir();
  const fs::path cap = WriteSmallCapture(dir);
  const fs::path mesh = dir / "mesh.h5";
  const std::string measure =
      "measure --capture " + Quoted(cap) + " --grid 5x5 --out " + Quoted(mesh);
  ExpectRefused(
      measure,
      {{" --pitch-mm 20 --grid-origin-mm -1e300,0", "--grid-origin-mm: expected finite values"},
       {" --pitch-mm 20 --grid-origin-mm 0,2e6", "--grid-origin-mm: expected finite values"},
       {" --pitch-mm 20 --grid-origin-mm nan,0", "--grid-origin-mm: expected finite values"},
       {" --pitch-mm 20 --grid-origin-mm 0,inf", "--grid-origin-mm: expected finite values"},
       {" --pitch-mm 1e-300", "--pitch-mm: expected a grid pitch of at least 0.01 mm"},
       {" --pitch-mm 20 --pitch-v-mm 1e-300",
        "--pitch-v-mm: expected a grid pitch of at least 0.01 mm"}},
      {cap}, {mesh});
}

TEST(OutputPaths, CalibrateRefusesAnOutputThatIsOneOfItsImages) {
  const fs::path dir = testing::TempDir();
  std::ofstream(dir / "left_1.png") << "not read";
  std::ofstream(dir / "right_1.png") << "not read";
  const std::string calibrate =
      "calibrate --left " + Quoted(dir / "left_*.png") + " --right " + Quoted(dir / "right_*.png");
  ExpectRefused(
      calibrate,
      {{" --out " + Quoted(dir / "left_1.png"), "--out is the same file as the --left input"},
       {" --out " + Quoted(dir / "right_1.png"), "--out is the same file as the --right input"}},
      {dir / "left_1.png", dir / "right_1.png"}, {});
}

TEST(OutputPaths, SynthAndDemoRefuseAnOutputFolderThatIsTheScene) {
  const fs::path dir = testing::TempDir();
  const fs::path scene = dir / "scene.json";
  fs::copy_file(testing::SourceDir() / "datasets" / "scenes" / "seed_top_edge.json", scene);
  ExpectRefused("synth --quiet --scene " + Quoted(scene),
                {{" --out " + Quoted(scene),
                  "the --out output folder is the same path as the --scene input"}},
                {scene}, {});
  ExpectRefused(
      "demo --scene " + Quoted(scene),
      {{" --out " + Quoted(scene), "the --out output folder is the same path as the --scene input"},
       {" --second-scene " + Quoted(scene) + " --out " + Quoted(scene),
        "the --out output folder is the same path as the --scene input"}},
      {scene}, {});
}

}  // namespace
}  // namespace drapelab
