// Calibration on the real OpenCV 9×6 stereo pairs (datasets/real/opencv_stereo_calib_9x6,
// 25 mm squares as assumed by the published left_intrinsics.yml: fx = fy = 535.916 px).
#include "capture/calibrate.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/calibration_io.h"
#include "core/error.h"
#include "testing/test_utils.h"

namespace drapelab::capture {
namespace {

std::filesystem::path DataDir() {
  return testing::SourceDir() / "datasets/real/opencv_stereo_calib_9x6";
}

constexpr double kPublishedFx = 535.916;

TEST(Calibrate, PairsByNumberAndRefusesMissingPartner) {
  const auto pairs = PairFiles(ExpandGlob((DataDir() / "left*.jpg").string()),
                               ExpandGlob((DataDir() / "right*.jpg").string()));
  ASSERT_EQ(pairs.size(), 13u);
  EXPECT_EQ(pairs[9].first.filename(), "left11.jpg");
  EXPECT_EQ(pairs[9].second.filename(), "right11.jpg");
  EXPECT_THROW(PairFiles({"a/left01.png", "a/left02.png"}, {"b/right01.png", "b/right03.png"}),
               InputError);
  EXPECT_THROW(ExpandGlob((DataDir() / "nothing*.png").string()), InputError);
}

TEST(Calibrate, RealOpenCvPairsMeetPublishedIntrinsics) {
  const auto pairs = PairFiles(ExpandGlob((DataDir() / "left*.jpg").string()),
                               ExpandGlob((DataDir() / "right*.jpg").string()));
  CalibrationOptions options;  // 9x6, 25 mm
  CalibrationSummary summary;
  const StereoCalibration c = CalibrateStereo(pairs, options, &summary);
  EXPECT_LT(summary.stereo_rms_px, 1.0);
  EXPECT_LT(summary.left_rms_px, 1.0);
  EXPECT_NEAR(c.left.K(0, 0), kPublishedFx, 0.01 * kPublishedFx);
  EXPECT_NEAR(c.left.K(1, 1), kPublishedFx, 0.01 * kPublishedFx);
  EXPECT_GE(summary.num_used, 10);
  // The baseline at 25 mm squares is about 83.6 mm (SOURCES.md cross-check), right camera at −x.
  EXPECT_NEAR(c.baseline_m(), 0.0836, 0.002);
  EXPECT_LT(c.T.x(), 0);
  for (const auto& v : summary.views) {
    if (v.used) {
      EXPECT_LT(std::max(v.left_error_px, v.right_error_px), 1.0) << v.left_name;
    } else {
      EXPECT_FALSE(v.refused_reason.empty()) << v.left_name;
    }
  }
}

TEST(Calibrate, ViewWithoutBoardIsRefusedWithReason) {
  const auto dir = testing::TempDir();
  auto pairs = PairFiles(ExpandGlob((DataDir() / "left0*.jpg").string()),
                         ExpandGlob((DataDir() / "right0*.jpg").string()));
  // Replace one right image by a blurred, flat copy: no chessboard can be found.
  cv::Mat blank(480, 640, CV_8UC1, cv::Scalar(128));
  cv::imwrite((dir / "right_blank.png").string(), blank);
  pairs[3].second = dir / "right_blank.png";
  CalibrationSummary summary;
  CalibrateStereo(pairs, CalibrationOptions{}, &summary);
  EXPECT_FALSE(summary.views[3].used);
  EXPECT_NE(summary.views[3].refused_reason.find("not found in the right image"), std::string::npos)
      << summary.views[3].refused_reason;
}

TEST(Calibrate, TooFewViewsIsFailureListingReasons) {
  auto pairs = PairFiles(ExpandGlob((DataDir() / "left01.jpg").string()),
                         ExpandGlob((DataDir() / "right01.jpg").string()));
  CalibrationOptions options;
  options.board_cols = 8;  // wrong board: never found
  options.board_rows = 5;
  try {
    CalibrateStereo(pairs, options, nullptr);
    FAIL();
  } catch (const FailureError& e) {
    EXPECT_NE(std::string(e.what()).find("left01.jpg"), std::string::npos) << e.what();
  }
}

TEST(Calibrate, CommandWritesCalibYamlReadableBack) {
  const auto dir = testing::TempDir();
  const auto result = testing::RunDrapelab(
      "calibrate --left '" + (DataDir() / "left*.jpg").string() + "' --right '" +
      (DataDir() / "right*.jpg").string() + "' --board 9x6 --square-mm 25 --out '" +
      (dir / "calib.yaml").string() + "'");
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("left01.jpg"), std::string::npos);
  const StereoCalibration c = ReadCalibrationYaml(dir / "calib.yaml");
  EXPECT_NEAR(c.left.K(0, 0), kPublishedFx, 0.01 * kPublishedFx);
  EXPECT_EQ(c.image_width, 640);
  // Bad board string → exit 2.
  EXPECT_EQ(testing::RunDrapelab("calibrate --left x --right y --board 9by6").exit_code, 2);
  // A number beyond int used to throw out of the command ("internal error: stoi", exit 1).
  const auto overlong = testing::RunDrapelab(
      "calibrate --left x --right y --board 99999999999x6 "
      "--out '" +
      (dir / "c2.yaml").string() + "'");
  EXPECT_EQ(overlong.exit_code, 2) << overlong.output;
  EXPECT_NE(overlong.output.find("--board '99999999999x6'"), std::string::npos) << overlong.output;
}

}  // namespace
}  // namespace drapelab::capture
