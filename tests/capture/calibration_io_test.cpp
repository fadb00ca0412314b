#include "capture/calibration_io.h"

#include <fstream>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "core/error.h"
#include "testing/test_utils.h"

namespace drapelab::capture {
namespace {

StereoCalibration MakeCalibration() {
  StereoCalibration c;
  c.image_width = 640;
  c.image_height = 480;
  c.left.K << 535.9, 0, 342.3, 0, 535.1, 235.6, 0, 0, 1;
  c.left.distortion.resize(5);
  c.left.distortion << -0.27, 0.05, 0.001, -0.0002, 0.1;
  c.right.K << 530.1, 0, 330.7, 0, 529.8, 241.2, 0, 0, 1;
  c.right.distortion.resize(5);
  c.right.distortion << -0.26, 0.04, -0.001, 0.0003, 0.02;
  c.R = Eigen::AngleAxisd(0.01, Vector3d(0.2, 1.0, 0.1).normalized()).toRotationMatrix();
  c.T = Vector3d(-0.0998, 0.0012, -0.0003);
  return c;
}

TEST(CalibrationIo, RoundTripIsExact) {
  const auto dir = testing::TempDir();
  const StereoCalibration c = MakeCalibration();
  CalibrationYamlReport report;
  report.rms_px = 0.41;
  report.board = "9x6";
  report.square_size_m = 0.025;
  report.view_names = {"left01.jpg", "left02.jpg"};
  report.view_left_error_px = {0.3, 0.4};
  report.view_right_error_px = {0.35, 0.45};
  report.refused_views = {"left03.jpg: chessboard not found in the right image"};
  WriteCalibrationYaml(dir / "calib.yaml", c, report);
  const StereoCalibration r = ReadCalibrationYaml(dir / "calib.yaml");
  EXPECT_EQ(r.image_width, 640);
  EXPECT_EQ(r.image_height, 480);
  EXPECT_LT(testing::MaxAbsDiff(r.left.K, c.left.K), 1e-12);
  EXPECT_LT(testing::MaxAbsDiff(r.right.K, c.right.K), 1e-12);
  EXPECT_LT(testing::MaxAbsDiff(r.left.distortion, c.left.distortion), 1e-15);
  EXPECT_LT(testing::MaxAbsDiff(r.right.distortion, c.right.distortion), 1e-15);
  EXPECT_LT(testing::MaxAbsDiff(r.R, c.R), 1e-15);
  EXPECT_LT(testing::MaxAbsDiff(r.T, c.T), 1e-15);
  // No temporary left behind.
  int files = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir)) ++files;
  EXPECT_EQ(files, 1);
}

TEST(CalibrationIo, ReadsOpenCvWrittenFile) {
  const auto dir = testing::TempDir();
  std::ofstream(dir / "c.yaml") << R"(%YAML:1.0
---
image_width: 640
image_height: 480
K1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]
D1: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
K2: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]
D2: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
R: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1., 0., 0., 0., 1., 0., 0., 0., 1. ]
T: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -0.1, 0., 0. ]
)";
  const StereoCalibration r = ReadCalibrationYaml(dir / "c.yaml");
  EXPECT_DOUBLE_EQ(r.left.K(0, 0), 500.0);
  EXPECT_DOUBLE_EQ(r.T.x(), -0.1);
  EXPECT_DOUBLE_EQ(r.baseline_m(), 0.1);
}

TEST(CalibrationIo, MissingKeyNamesFileAndKey) {
  const auto dir = testing::TempDir();
  std::ofstream(dir / "bad.yaml") << "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n";
  try {
    ReadCalibrationYaml(dir / "bad.yaml");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.yaml"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("K1"), std::string::npos) << e.what();
  }
}

TEST(CalibrationIo, GarbageAndMissingFileAreInputErrors) {
  const auto dir = testing::TempDir();
  std::ofstream(dir / "garbage.yaml") << "{{{ not yaml :::\n\x01\x02";
  EXPECT_THROW(ReadCalibrationYaml(dir / "garbage.yaml"), InputError);
  EXPECT_THROW(ReadCalibrationYaml(dir / "nope.yaml"), InputError);
}

TEST(CalibrationIo, RefusesToWriteInvalidCalibration) {
  const auto dir = testing::TempDir();
  StereoCalibration c = MakeCalibration();
  c.T.setZero();
  EXPECT_THROW(WriteCalibrationYaml(dir / "c.yaml", c), InputError);
  EXPECT_FALSE(std::filesystem::exists(dir / "c.yaml"));
}

}  // namespace
}  // namespace drapelab::capture
