// `drapelab cusick`: the bundled Cusick experiment synthesised, captured and measured through the
// command line; its outputs, exit codes and messages (DESIGN.md CLI contract). The accuracy
// against the simulated drape is drape_shadow_test's.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "capture/capture_types.h"
#include "datasets/h5_store.h"
#include "testing/test_utils.h"

namespace drapelab {
namespace {

namespace fs = std::filesystem;
using testing::RunDrapelab;
using testing::ShellQuote;

// One synthesised and captured Cusick drape for all tests of this file.
class CusickCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(testing::TempDir());
    const fs::path scene = testing::SourceDir() / "datasets" / "experiments" / "cusick.json";
    auto r = RunDrapelab("synth --quiet --scene " + ShellQuote(scene) + " --out " +
                         ShellQuote(*dir_ / "synth"));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    r = RunDrapelab("capture --left " + ShellQuote(*dir_ / "synth" / "left.png") + " --right " +
                    ShellQuote(*dir_ / "synth" / "right.png") + " --calib " + Calib() + " --out " +
                    ShellQuote(*dir_ / "cap.h5"));
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  static void TearDownTestSuite() { delete dir_; }
  static std::string Calib() { return ShellQuote(*dir_ / "synth" / "calib.yaml"); }
  static std::string Cap() { return ShellQuote(*dir_ / "cap.h5"); }
  static fs::path* dir_;
};
fs::path* CusickCli::dir_ = nullptr;

TEST_F(CusickCli, MeasuresTheDrapeAndWritesItsJsonAndPictures) {
  const fs::path out = *dir_ / "drape.json", picture = *dir_ / "shadow.png",
                 silhouette = *dir_ / "silhouette.png", profile = *dir_ / "profile.csv";
  const auto r =
      RunDrapelab("cusick --capture " + Cap() + " --calib " + Calib() + " --out " +
                  ShellQuote(out) + " --picture " + ShellQuote(picture) + " --silhouette " +
                  ShellQuote(silhouette) + " --profile " + ShellQuote(profile));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::printf("%s", r.output.c_str());
  EXPECT_NE(r.output.find("Cusick drape coefficient "), std::string::npos);
  EXPECT_NE(r.output.find("8 nodes"), std::string::npos);
  EXPECT_TRUE(fs::exists(picture));
  EXPECT_TRUE(fs::exists(silhouette));
  std::ifstream in(out);
  const nlohmann::json j = nlohmann::json::parse(in);
  const double dc = j.at("cusick_drape_coefficient");
  EXPECT_LE(j.at("cusick_drape_coefficient_lower").get<double>(), dc);
  EXPECT_GE(j.at("cusick_drape_coefficient_upper").get<double>(), dc);
  EXPECT_EQ(j.at("nodes").get<int>(), 8);
  EXPECT_NEAR(j.at("specimen_area_m2").get<double>(), M_PI * 0.15 * 0.15, 1e-12);
  EXPECT_NEAR(j.at("disk_area_m2").get<double>(), M_PI * 0.09 * 0.09, 1e-12);
  // DC = (A_s − A_d) / (A_D − A_d) from the file's own areas.
  EXPECT_NEAR(dc,
              (j.at("shadow_area_m2").get<double>() - j.at("disk_area_m2").get<double>()) /
                  (j.at("specimen_area_m2").get<double>() - j.at("disk_area_m2").get<double>()),
              1e-12);
  EXPECT_EQ(j.at("warning").get<std::string>(), "");
  // The profile: a header and 360 sectors, their radii between the JSON's minimum and maximum.
  std::ifstream pin(profile);
  std::string line;
  std::getline(pin, line);
  EXPECT_EQ(line, "angle_deg,radius_m");
  int sectors = 0;
  for (; std::getline(pin, line); ++sectors) {
    const double radius = std::stod(line.substr(line.find(',') + 1));
    EXPECT_GE(radius, j.at("radius_min_m").get<double>() - 1e-9);
    EXPECT_LE(radius, j.at("radius_max_m").get<double>() + 1e-9);
  }
  EXPECT_EQ(sectors, 360);

  // The capture's mask alone: a smaller silhouette, a smaller shadow.
  const fs::path mask_only = *dir_ / "mask_only.json";
  const auto m = RunDrapelab("cusick --capture-mask-only --capture " + Cap() + " --calib " +
                             Calib() + " --out " + ShellQuote(mask_only));
  ASSERT_EQ(m.exit_code, 0) << m.output;
  std::ifstream in2(mask_only);
  const nlohmann::json k = nlohmann::json::parse(in2);
  EXPECT_EQ(k.at("pixels_from_colour").get<int>(), 0);
  EXPECT_LT(k.at("shadow_area_m2").get<double>(), j.at("shadow_area_m2").get<double>());
}

// With the tester's scene, the bending rigidity whose drape has the measured DC. The capture was
// rendered from cusick.json's own drape (bend 1e-5 N·m): its interval must hold that.
TEST_F(CusickCli, EstimatesTheBendingRigidityWhoseDrapeHasTheMeasuredDc) {
  const fs::path out = *dir_ / "bending.json";
  const fs::path scene = testing::SourceDir() / "datasets" / "experiments" / "cusick.json";
  const auto r = RunDrapelab("cusick --capture " + Cap() + " --calib " + Calib() + " --fit-scene " +
                             ShellQuote(scene) + " --out " + ShellQuote(out));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::printf("%s", r.output.c_str());
  std::ifstream in(out);
  const nlohmann::json b = nlohmann::json::parse(in).at("bending_fit");
  const double truth = 1e-5;
  EXPECT_LE(b.at("factor_lower").get<double>() * 1e-5, truth);
  EXPECT_GE(b.at("factor_upper").get<double>() * 1e-5, truth);
  EXPECT_NEAR(b.at("bend_u_Nm").get<double>(), b.at("factor").get<double>() * 1e-5, 1e-15);
  EXPECT_FALSE(b.at("lower_at_bound").get<bool>());
  EXPECT_FALSE(b.at("upper_at_bound").get<bool>());
  // The drape at the estimate is folded (its node count need not be the measured drape's: the
  // drapes of nearby rigidities settle into 6 to 8 folds).
  EXPECT_GE(b.at("nodes_at_factor").get<int>(), 4);
  EXPECT_LE(b.at("nodes_at_factor").get<int>(), 10);
  EXPECT_NE(r.output.find("bending rigidity bend_u "), std::string::npos);
  // One specimen per rigidity (the default): one drape per rigidity solved, and no SD of its own.
  EXPECT_EQ(b.at("specimens").get<int>(), 1);
  EXPECT_EQ(b.at("dc_specimen_sd").get<double>(), 0.0);
  EXPECT_EQ(b.at("static_drapes").get<int>(), b.at("rigidities_solved").get<int>());
  ASSERT_EQ(b.at("specimens_at_factor").size(), 1u);
  EXPECT_EQ(b.at("specimens_at_factor")[0].at("dc").get<double>(),
            b.at("dc_at_factor").get<double>());
}

// The same capture measured with its printed grid: the disc's edge cuts the grid's border away,
// so `measure` needs the override file's anchor (the centre intersection (7, 7), whose pixel a
// user reads off the image). Every label must be right; a corner extrapolated onto the
// background beside a steep wall, labelled (4, 11), used to be the one wrong one.
TEST_F(CusickCli, MeasuresTheDiscsGridFromAnAnchor) {
  const auto truth = datasets::H5File::OpenRead(*dir_ / "synth" / "truth.h5");
  const auto ij = truth.ReadMatrixI("/truth/corners/ij", 2);
  const auto px = truth.ReadMatrixD("/truth/corners/px_left", 2);
  const auto visible = truth.ReadMatrixU8("/truth/corners/visible_left");
  int centre = -1;
  for (int k = 0; k < ij.rows(); ++k)
    if (ij(k, 0) == 7 && ij(k, 1) == 7) centre = k;
  ASSERT_GE(centre, 0);
  const fs::path overrides = *dir_ / "anchor.json";
  std::ofstream(overrides) << "{\"anchor\": {\"px\": [" << std::lround(px(centre, 0)) << ", "
                           << std::lround(px(centre, 1)) << "], \"ij\": [7, 7]}}";
  const fs::path csv = *dir_ / "disc_corners.csv";
  const auto r = RunDrapelab("measure --capture " + Cap() + " --grid 15x15 --pitch-mm 20 --out " +
                             ShellQuote(*dir_ / "disc_mesh.h5") + " --csv " + ShellQuote(csv) +
                             " --right " + ShellQuote(*dir_ / "synth" / "right.png") + " --calib " +
                             Calib() + " --overrides " + ShellQuote(overrides));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);  // header
  int corners = 0, within = 0, num_visible = 0;
  for (int k = 0; k < visible.rows(); ++k) num_visible += visible(k, 0) != 0;
  for (; std::getline(in, line); ++corners) {
    std::stringstream row(line);
    std::string cell[6];
    for (auto& c : cell) std::getline(row, c, ',');
    const int i = std::stoi(cell[0]), j = std::stoi(cell[1]);
    const double x = std::stod(cell[4]), y = std::stod(cell[5]);
    int k = -1;
    for (int q = 0; q < ij.rows(); ++q)
      if (ij(q, 0) == i && ij(q, 1) == j) k = q;
    ASSERT_GE(k, 0);
    const double e = std::hypot(x - px(k, 0), y - px(k, 1));
    within += e <= 1.0;
    // The pitch is 16–25 px here: a label one off lands at least that far from its truth.
    EXPECT_LT(e, 5.0) << "(" << i << ", " << j << ") is " << e << " px from its truth";
  }
  std::printf("the disc's grid: %d corners of %d visible intersections, %d within 1 px\n", corners,
              num_visible, within);
  EXPECT_GT(corners, num_visible / 2);
  // On the 8-node drape's steep walls squeezed cells are flooded from their neighbours across
  // faint lines; the retry at a lower depth in every basin splits them again
  // (SquareDetectionOptions::retry_h_minima_every_basin): 103 of 109 corners within 1 px, where
  // there were 97 of 103 without it.
  EXPECT_GE(within, 100);
}

TEST_F(CusickCli, BadInputExitsTwoNamingItAndWritesNothing) {
  const fs::path out = *dir_ / "bad.json";
  auto expect_refused = [&](const std::string& args, const std::string& says) {
    const auto r = RunDrapelab("cusick " + args + " --out " + ShellQuote(out));
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.output;
    EXPECT_NE(r.output.find(says), std::string::npos) << args << "\n" << r.output;
    EXPECT_FALSE(fs::exists(out)) << args;
  };
  expect_refused("--capture " + ShellQuote(*dir_ / "missing.h5") + " --calib " + Calib(),
                 "missing.h5");
  expect_refused("--capture " + Cap() + " --calib " + Calib() + " --specimen-diameter-mm 150",
                 "larger than the disk");
  expect_refused("--capture " + Cap() + " --calib " + Calib() + " --disk-diameter-mm -1",
                 "disk's diameter");
  expect_refused("--capture " + Cap(), "--calib");
  // A scene that is no drape tester, or another tester than the one measured.
  const fs::path hang = testing::SourceDir() / "datasets" / "scenes" / "seed_top_edge.json";
  expect_refused("--capture " + Cap() + " --calib " + Calib() + " --fit-scene " + ShellQuote(hang),
                 "exactly one disk");
  const fs::path cusick = testing::SourceDir() / "datasets" / "experiments" / "cusick.json";
  expect_refused("--capture " + Cap() + " --calib " + Calib() + " --fit-scene " +
                     ShellQuote(cusick) + " --specimen-diameter-mm 254",
                 "300 mm across, --specimen-diameter-mm says 254");
  // Several specimens per rigidity: only with a scene, and only from an imperfect start.
  expect_refused("--capture " + Cap() + " --calib " + Calib() + " --fit-specimens 3",
                 "--fit-specimens needs --fit-scene");
  expect_refused("--capture " + Cap() + " --calib " + Calib() + " --fit-scene " +
                     ShellQuote(cusick) + " --fit-specimens 0",
                 "--fit-specimens must be in [1, 20]");
  {
    nlohmann::json flat;
    std::ifstream(cusick) >> flat;
    flat["placement"]["imperfection_m"] = 0.0;
    const fs::path flat_path = *dir_ / "cusick_flat.json";
    std::ofstream(flat_path) << flat.dump(2);
    expect_refused("--capture " + Cap() + " --calib " + Calib() + " --fit-scene " +
                       ShellQuote(flat_path) + " --fit-specimens 3",
                   "needs an imperfect start");
  }
  // A file that is not HDF5.
  const fs::path junk = *dir_ / "junk.h5";
  std::ofstream(junk) << "not an HDF5 file";
  expect_refused("--capture " + ShellQuote(junk) + " --calib " + Calib(), "junk.h5");
  // A rectified capture has disparity only.
  auto r = RunDrapelab("capture --rectified --left " + ShellQuote(*dir_ / "synth" / "left.png") +
                       " --right " + ShellQuote(*dir_ / "synth" / "right.png") + " --out " +
                       ShellQuote(*dir_ / "rect.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  expect_refused("--capture " + ShellQuote(*dir_ / "rect.h5") + " --calib " + Calib(),
                 "no /capture/depth");
}

// An output that is the capture or the calibration, or another output, exited 0 with the input
// overwritten or an output lost; each is refused before the measurement, naming both options.
TEST_F(CusickCli, AnOutputThatIsAnInputOrAnotherOutputIsRefused) {
  const fs::path calib_copy = *dir_ / "calib_copy.yaml", cap_copy = *dir_ / "cap_copy.h5";
  fs::copy_file(*dir_ / "synth" / "calib.yaml", calib_copy, fs::copy_options::overwrite_existing);
  fs::copy_file(*dir_ / "cap.h5", cap_copy, fs::copy_options::overwrite_existing);
  const auto size_of_calib = fs::file_size(calib_copy), size_of_cap = fs::file_size(cap_copy);
  const std::string inputs =
      "cusick --capture " + ShellQuote(cap_copy) + " --calib " + ShellQuote(calib_copy);
  const fs::path out = *dir_ / "clash.json";
  const struct {
    std::string args, message;
  } cases[] = {
      {" --out " + ShellQuote(cap_copy), "--out is the same file as the --capture input"},
      {" --out " + ShellQuote(calib_copy), "--out is the same file as the --calib input"},
      {" --out " + ShellQuote(out) + " --picture " + ShellQuote(out),
       "--picture is the same file as the --out output"},
      {" --out " + ShellQuote(out) + " --silhouette " + ShellQuote(cap_copy),
       "--silhouette is the same file as the --capture input"},
      {" --out " + ShellQuote(out) + " --profile " + ShellQuote(out),
       "--profile is the same file as the --out output"},
  };
  for (const auto& c : cases) {
    const auto r = RunDrapelab(inputs + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.args << "\n" << r.output;
    EXPECT_EQ(fs::file_size(calib_copy), size_of_calib) << c.args;
    EXPECT_EQ(fs::file_size(cap_copy), size_of_cap) << c.args;
    EXPECT_FALSE(fs::exists(out)) << c.args;
  }
}

// --silhouette on a capture without its colour image wrote drape.json and --picture, then exited
// 2 without naming the file; it is refused once the capture is read, before any output.
TEST_F(CusickCli, ASilhouetteOfACaptureWithoutColourIsRefusedBeforeAnyOutput) {
  capture::Capture cap;
  {
    const auto file = datasets::H5File::OpenRead(*dir_ / "cap.h5");
    cap = datasets::ReadCapture(file);
  }
  cap.color = cv::Mat();
  const fs::path colourless = *dir_ / "colourless.h5";
  {
    auto file = datasets::H5File::Create(colourless);
    datasets::WriteCapture(file, cap);
    file.Commit();
  }
  const fs::path out = *dir_ / "colourless.json", picture = *dir_ / "colourless_shadow.png",
                 silhouette = *dir_ / "colourless_silhouette.png";
  const auto r = RunDrapelab("cusick --capture " + ShellQuote(colourless) + " --calib " + Calib() +
                             " --out " + ShellQuote(out) + " --picture " + ShellQuote(picture) +
                             " --silhouette " + ShellQuote(silhouette));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find(colourless.string() + ": no /capture/color"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("--silhouette"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(picture));
  EXPECT_FALSE(fs::exists(silhouette));
}

TEST_F(CusickCli, AFrameWithoutClothExitsOne) {
  // The capture's depth with no cloth in the image or the mask.
  capture::Capture cap;
  {
    const auto file = datasets::H5File::OpenRead(*dir_ / "cap.h5");
    cap = datasets::ReadCapture(file);
  }
  cap.color.setTo(cv::Scalar::all(12));
  cap.mask.setTo(0);
  {
    auto file = datasets::H5File::Create(*dir_ / "empty.h5");
    datasets::WriteCapture(file, cap);
    file.Commit();
  }
  const fs::path out = *dir_ / "empty.json";
  const auto r = RunDrapelab("cusick --capture " + ShellQuote(*dir_ / "empty.h5") + " --calib " +
                             Calib() + " --out " + ShellQuote(out));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("empty"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace drapelab
