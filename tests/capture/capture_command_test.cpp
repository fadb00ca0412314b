// `drapelab capture` and `drapelab devices` end to end on a synthetic render written to disk,
// plus the sources, export and device helpers.
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "capture/calibration_io.h"
#include "capture/devices.h"
#include "capture/export.h"
#include "capture/sources.h"
#include "capture/stereo.h"
#include "capture/video_plugin.h"
#include "core/error.h"
#include "datasets/h5_store.h"
#include "datasets/test_scene.h"
#include "testing/test_utils.h"

namespace drapelab::capture {
namespace {

TEST(CaptureCommand, SyntheticPairToCapH5AndExport) {
  const auto dir = testing::TempDir();
  datasets::TestSceneOptions options;
  options.render.seed = 3;
  options.yaw_deg = -10;
  const datasets::TestStereoScene scene = datasets::MakeTestStereoScene(options);
  cv::imwrite((dir / "left.png").string(), scene.render.left);
  cv::imwrite((dir / "right.png").string(), scene.render.right);
  WriteCalibrationYaml(dir / "calib.yaml", scene.render.calibration);
  const auto r = testing::RunDrapelab(
      "capture --left '" + (dir / "left.png").string() + "' --right '" +
      (dir / "right.png").string() + "' --calib '" + (dir / "calib.yaml").string() + "' --out '" +
      (dir / "cap.h5").string() + "' --export '" + (dir / "export").string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const Capture cap = datasets::ReadCapture(datasets::H5File::OpenRead(dir / "cap.h5"));
  ASSERT_EQ(cap.depth.size(), scene.render.left.size());
  // Colour stored RGB, read back BGR = the left image.
  EXPECT_EQ(cv::norm(cap.color, scene.render.left, cv::NORM_INF), 0.0);
  // Depth on the original left grid vs truth, over the truth cloth.
  std::vector<double> err;
  long cloth = 0;
  for (int y = 0; y < cap.depth.rows; ++y)
    for (int x = 0; x < cap.depth.cols; ++x) {
      if (!scene.render.mask_left.at<uchar>(y, x)) continue;
      ++cloth;
      const float z = cap.depth.at<float>(y, x);
      if (std::isfinite(z)) err.push_back(std::abs(z - scene.render.depth_left.at<float>(y, x)));
    }
  std::nth_element(err.begin(), err.begin() + err.size() / 2, err.end());
  EXPECT_LT(err[err.size() / 2], 1.5e-3);
  EXPECT_GT(static_cast<double>(err.size()) / cloth, 0.95);
  // The log gives the cloth's median depth (a depth range that misses the cloth shows there).
  std::vector<float> z_true;
  for (int y = 0; y < cap.depth.rows; ++y)
    for (int x = 0; x < cap.depth.cols; ++x)
      if (scene.render.mask_left.at<uchar>(y, x))
        z_true.push_back(scene.render.depth_left.at<float>(y, x));
  std::nth_element(z_true.begin(), z_true.begin() + z_true.size() / 2, z_true.end());
  const size_t at = r.output.find(", its depth ");
  ASSERT_NE(at, std::string::npos) << r.output;
  EXPECT_NEAR(std::stod(r.output.substr(at + 12)), z_true[z_true.size() / 2], 0.01) << r.output;
  // Export files.
  const cv::Mat depth_tiff = cv::imread((dir / "export/depth.tiff").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(depth_tiff.type(), CV_32FC1);
  cv::Mat diff;
  cv::absdiff(depth_tiff, cap.depth, diff);
  diff.setTo(0, cap.depth != cap.depth);
  EXPECT_EQ(cv::norm(diff, cv::NORM_INF), 0.0);
  const cv::Mat mask_png = cv::imread((dir / "export/mask.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(cv::countNonZero(mask_png), cv::countNonZero(cap.mask));
  const cv::Mat color_png = cv::imread((dir / "export/color.png").string(), cv::IMREAD_COLOR);
  EXPECT_EQ(cv::norm(color_png, scene.render.left, cv::NORM_INF), 0.0);
  const cv::Mat bar = cv::imread((dir / "export/depth_color.png").string(), cv::IMREAD_COLOR);
  EXPECT_GT(bar.cols, cap.depth.cols);  // the colour bar is beside the map
  std::ifstream ply(dir / "export/points.ply", std::ios::binary);
  std::string line;
  long vertices = -1;
  while (std::getline(ply, line) && line != "end_header")
    if (line.rfind("element vertex ", 0) == 0) vertices = std::stol(line.substr(15));
  EXPECT_EQ(vertices, cv::countNonZero(cap.depth == cap.depth));
  EXPECT_EQ(r.output.find("cloth mask is empty"), std::string::npos) << r.output;
}

// Dark frames (the lens cap on, or the light off): the capture is written, but it says that no
// cloth was found (it used to report "0 pixels" in passing, with exit 0 and no warning).
TEST(CaptureCommand, AnEmptyClothMaskIsWarnedAbout) {
  const auto dir = testing::TempDir();
  const datasets::TestStereoScene scene = datasets::MakeTestStereoScene();
  cv::Mat left(scene.render.left.size(), CV_8UC3), right(scene.render.left.size(), CV_8UC3);
  cv::randu(left, cv::Scalar::all(0), cv::Scalar::all(8));
  cv::randu(right, cv::Scalar::all(0), cv::Scalar::all(8));
  cv::imwrite((dir / "left.png").string(), left);
  cv::imwrite((dir / "right.png").string(), right);
  WriteCalibrationYaml(dir / "calib.yaml", scene.render.calibration);
  const auto r = testing::RunDrapelab("capture --left '" + (dir / "left.png").string() +
                                      "' --right '" + (dir / "right.png").string() + "' --calib '" +
                                      (dir / "calib.yaml").string() + "' --out '" +
                                      (dir / "cap.h5").string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("cloth mask: 0 pixels"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("warning: the cloth mask is empty"), std::string::npos) << r.output;
}

TEST(CaptureCommand, BadInputsExitTwoWithoutOutput) {
  const auto dir = testing::TempDir();
  auto r =
      testing::RunDrapelab("capture --left nope.png --right nope2.png --calib nope.yaml --out '" +
                           (dir / "cap.h5").string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("nope.yaml"), std::string::npos) << r.output;
  r = testing::RunDrapelab("capture --left a.png --right b.png --preset magic --calib x.yaml");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("magic"), std::string::npos) << r.output;
  // An 8×8 pair (it used to be "matched": 100 % valid, exit 0).
  const cv::Mat tiny(8, 8, CV_8UC3, cv::Scalar(90, 120, 150));
  cv::imwrite((dir / "tl.png").string(), tiny);
  cv::imwrite((dir / "tr.png").string(), tiny);
  r = testing::RunDrapelab("capture --rectified --left " + (dir / "tl.png").string() + " --right " +
                           (dir / "tr.png").string() + " --out " + (dir / "cap.h5").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("too small to match"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir / "cap.h5"));
}

// An output that is one of the inputs (an image, a pattern's match, the calibration, the mask) or
// the other output is refused before the matching, naming both options, and nothing is written.
TEST(CaptureCommand, AnOutputThatIsAnInputOrTheOtherOutputIsRefused) {
  const auto dir = testing::TempDir();
  const cv::Mat image(48, 64, CV_8UC3, cv::Scalar(90, 120, 150));
  cv::imwrite((dir / "left_1.png").string(), image);
  cv::imwrite((dir / "right_1.png").string(), image);
  std::ofstream(dir / "calib.yaml") << "not read";
  std::ofstream(dir / "mask.png") << "not read";
  const auto left_size = std::filesystem::file_size(dir / "left_1.png");
  const std::string q = "'";
  const std::string calib = " --calib '" + (dir / "calib.yaml").string() + q;
  const std::string pair = " --left '" + (dir / "left_1.png").string() + "' --right '" +
                           (dir / "right_1.png").string() + q;
  const struct {
    std::string args, message;
  } cases[] = {
      {pair + calib + " --out '" + (dir / "left_1.png").string() + q,
       "--out is the same file as the --left input"},
      {" --left '" + (dir / "left_*.png").string() + "' --right '" +
           (dir / "right_*.png").string() + q + calib + " --out '" +
           (dir / "right_1.png").string() + q,
       "--out is the same file as the --right input"},
      {pair + calib + " --out '" + (dir / "calib.yaml").string() + q,
       "--out is the same file as the --calib input"},
      {pair + calib + " --mask '" + (dir / "mask.png").string() + "' --out '" +
           (dir / "mask.png").string() + q,
       "--out is the same file as the --mask input"},
      {pair + calib + " --out '" + (dir / "cap.h5").string() + "' --export '" +
           (dir / "cap.h5").string() + q,
       "the --export output folder is the same path as the --out output"},
      {pair + calib + " --out '" + (dir / "cap.h5").string() + "' --export '" +
           (dir / "left_1.png").string() + q,
       "the --export output folder is the same path as the --left input"},
  };
  for (const auto& c : cases) {
    const auto r = testing::RunDrapelab("capture" + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.args << "\n" << r.output;
    EXPECT_EQ(std::filesystem::file_size(dir / "left_1.png"), left_size) << c.args;
    EXPECT_EQ(std::filesystem::file_size(dir / "calib.yaml"), 8u) << c.args;
    EXPECT_EQ(std::filesystem::file_size(dir / "mask.png"), 8u) << c.args;
    EXPECT_FALSE(std::filesystem::exists(dir / "cap.h5")) << c.args;
  }
}

// Matcher options that were taken for "not given" (a negative --num-disparities or --block-size,
// a NaN --texture-threshold, --depth-range 0,0: exit 0 with the default range), that threw out of
// the command (--depth-range e,2 and an overlong --camera number: "internal error: stod/stoi",
// exit 1), or that search beyond the image (--min-disparity 2000: an empty capture, exit 0).
TEST(CaptureCommand, NonsenseMatcherOptionsExitTwoNamingTheOption) {
  const auto dir = testing::TempDir();
  cv::Mat noise(64, 64, CV_8UC3);
  cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::imwrite((dir / "l.png").string(), noise);
  cv::imwrite((dir / "r.png").string(), noise);
  const std::string pair =
      " --left " + (dir / "l.png").string() + " --right " + (dir / "r.png").string();
  const std::string out = " --out " + (dir / "cap.h5").string();
  const struct {
    std::string args, message;
  } cases[] = {
      {"--rectified" + pair + " --num-disparities -16", "num_disparities must be in [1, 1024]"},
      {"--rectified" + pair + " --block-size -5", "block_size must be odd"},
      {"--rectified" + pair + " --texture-threshold nan", "--texture-threshold"},
      {"--rectified" + pair + " --texture-threshold inf", "--texture-threshold"},
      {"--rectified" + pair + " --num-disparities 16 --min-disparity 2000",
       "lies beyond the 64 px wide image"},
      {"--calib nope.yaml" + pair + " --depth-range 0,0", "--depth-range '0,0'"},
      {"--calib nope.yaml" + pair + " --depth-range e,2", "--depth-range 'e,2'"},
      {"--calib nope.yaml" + pair + " --depth-range 0.6,1e999", "--depth-range '0.6,1e999'"},
      {"--rectified --camera 99999999999,1", "--camera '99999999999,1'"},
      {"--rectified" + pair + " --mask-hysteresis 1", "--mask-hysteresis: expected a fraction"},
  };
  for (const auto& c : cases) {
    const auto r = testing::RunDrapelab("capture " + c.args + out);
    EXPECT_EQ(r.exit_code, 2) << c.args << ": " << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.args << ": " << r.output;
    EXPECT_FALSE(std::filesystem::exists(dir / "cap.h5")) << c.args;
  }
}

// Left and right swapped: refused with a message saying so (it used to write a capture with a
// cloth mask of 4 % of the image instead of 36 %, and exit 0).
TEST(CaptureCommand, SwappedPairExitsTwoSayingSo) {
  const auto dir = testing::TempDir();
  const datasets::TestStereoScene scene = datasets::MakeTestStereoScene({});
  cv::imwrite((dir / "left.png").string(), scene.render.left);
  cv::imwrite((dir / "right.png").string(), scene.render.right);
  capture::WriteCalibrationYaml(dir / "calib.yaml", scene.render.calibration);
  const auto r = testing::RunDrapelab(
      "capture --left " + (dir / "right.png").string() + " --right " + (dir / "left.png").string() +
      " --calib " + (dir / "calib.yaml").string() + " --out " + (dir / "cap.h5").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("look swapped"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir / "cap.h5"));
}

TEST(CaptureCommand, RectifiedMiddleburyWritesDisparity) {
  const auto dir = testing::TempDir();
  const auto d = testing::SourceDir() / "datasets/real/middlebury2001_tsukuba";
  const auto r = testing::RunDrapelab(
      "capture --left '" + (d / "left.png").string() + "' --right '" + (d / "right.png").string() +
      "' --rectified --num-disparities 32 --out '" + (dir / "cap.h5").string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto file = datasets::H5File::OpenRead(dir / "cap.h5");
  EXPECT_TRUE(file.Exists("/capture/disparity"));
  const cv::Mat disp = file.ReadImage("/capture/disparity");
  EXPECT_EQ(disp.size(), cv::Size(384, 288));
  // Ground truth ×16: the median absolute error over known pixels is well below a pixel.
  const cv::Mat gt = cv::imread((d / "groundtruth.png").string(), cv::IMREAD_GRAYSCALE);
  std::vector<float> e;
  for (int y = 0; y < gt.rows; ++y)
    for (int x = 0; x < gt.cols; ++x)
      if (gt.at<uchar>(y, x) && std::isfinite(disp.at<float>(y, x)))
        e.push_back(std::abs(disp.at<float>(y, x) - gt.at<uchar>(y, x) / 16.0f));
  std::nth_element(e.begin(), e.begin() + e.size() / 2, e.end());
  EXPECT_LT(e[e.size() / 2], 0.5f);
}

TEST(CaptureCommand, ImageSequenceIsProcessedFrameByFrameWithProgress) {
  const auto dir = testing::TempDir();
  const auto d = testing::SourceDir() / "datasets/real/middlebury2001_tsukuba";
  for (int i = 1; i <= 2; ++i) {
    std::filesystem::copy_file(d / "left.png", dir / ("left" + std::to_string(i) + ".png"));
    std::filesystem::copy_file(d / "right.png", dir / ("right" + std::to_string(i) + ".png"));
  }
  const auto r = testing::RunDrapelab("capture --left '" + (dir / "left*.png").string() +
                                      "' --right '" + (dir / "right*.png").string() +
                                      "' --rectified --num-disparities 32 --out '" +
                                      (dir / "cap_{frame}.h5").string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("2/2"), std::string::npos) << r.output;  // progress bar
  EXPECT_TRUE(std::filesystem::exists(dir / "cap_000000.h5"));
  EXPECT_TRUE(std::filesystem::exists(dir / "cap_000001.h5"));
}

TEST(Sources, SideBySideVideoSplitsHalvesAndCountsFrames) {
  const auto dir = testing::TempDir();
  const auto path = (dir / "sbs.avi").string();
  cv::VideoWriter w(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10, cv::Size(128, 48));
  ASSERT_TRUE(w.isOpened());
  for (int i = 0; i < 3; ++i) {
    cv::Mat f(48, 128, CV_8UC3, cv::Scalar(0, 0, 0));
    f(cv::Rect(64, 0, 64, 48)).setTo(cv::Scalar(255, 255, 255));  // right half white
    w.write(f);
  }
  w.release();
  auto source = OpenSideBySideVideo(path);
  StereoFrame frame;
  int n = 0;
  while (source->Next(&frame)) {
    EXPECT_EQ(frame.left.size(), cv::Size(64, 48));
    EXPECT_LT(cv::mean(frame.left)[0], 20);
    EXPECT_GT(cv::mean(frame.right)[0], 235);
    ++n;
  }
  EXPECT_EQ(n, 3);
  EXPECT_THROW(OpenSideBySideVideo((dir / "missing.avi").string()), InputError);
}

TEST(Sources, ImagePairsWithThirdView) {
  const auto dir = testing::TempDir();
  for (int i = 1; i <= 2; ++i) {
    cv::Mat m(20, 30, CV_8UC1, cv::Scalar(10 * i));
    cv::imwrite((dir / ("L" + std::to_string(i) + ".png")).string(), m);
    cv::imwrite((dir / ("R" + std::to_string(i) + ".png")).string(), m);
    cv::imwrite((dir / ("T" + std::to_string(i) + ".png")).string(), m);
  }
  auto s = OpenImagePairs((dir / "L*.png").string(), (dir / "R*.png").string(),
                          (dir / "T*.png").string());
  EXPECT_EQ(s->FrameCount(), 2);
  StereoFrame f;
  ASSERT_TRUE(s->Next(&f));
  EXPECT_EQ(f.left.type(), CV_8UC3);
  EXPECT_FALSE(f.third.empty());
  ASSERT_TRUE(s->Next(&f));
  EXPECT_EQ(f.left.at<cv::Vec3b>(0, 0)[0], 20);
  EXPECT_FALSE(s->Next(&f));
}

/// Writes a `frames`-frame MJPG video of constant grey `level`, w×h px.
std::string WriteGreyVideo(const std::filesystem::path& path, int frames, int w, int h, int level) {
  cv::VideoWriter writer(path.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10,
                         cv::Size(w, h));
  EXPECT_TRUE(writer.isOpened());
  for (int i = 0; i < frames; ++i) writer.write(cv::Mat(h, w, CV_8UC3, cv::Scalar::all(level)));
  return path.string();
}

/// A /dev/video index with no device node, and the next one also free.
int AbsentCameraIndex() {
  for (int i = 60;; ++i)
    if (!std::filesystem::exists("/dev/video" + std::to_string(i)) &&
        !std::filesystem::exists("/dev/video" + std::to_string(i + 1)))
      return i;
}

// There is no camera on the build machine: the live-camera source (grab both, then
// retrieve; size check; frame limit) is exercised on video files through OpenCapturePair,
// the function OpenCameras hands its opened /dev/video captures to.
TEST(Sources, CameraPathGrabsPairsFromAnyCapture) {
  const auto dir = testing::TempDir();
  const std::string l = WriteGreyVideo(dir / "l.avi", 4, 64, 48, 40);
  const std::string r = WriteGreyVideo(dir / "r.avi", 4, 64, 48, 200);
  auto limited = OpenCapturePair(l, r, "l.avi", "r.avi", 3);
  EXPECT_EQ(limited->FrameCount(), 3);
  EXPECT_NE(limited->Describe().find("l.avi"), std::string::npos);
  StereoFrame f;
  int n = 0;
  while (limited->Next(&f)) {
    EXPECT_EQ(f.index, n);
    EXPECT_EQ(f.left.type(), CV_8UC3);
    EXPECT_EQ(f.left.size(), cv::Size(64, 48));
    EXPECT_NEAR(cv::mean(f.left)[0], 40, 8);
    EXPECT_NEAR(cv::mean(f.right)[0], 200, 8);
    ++n;
  }
  EXPECT_EQ(n, 3);  // stopped by max_frames, one frame left in the files
  auto unlimited = OpenCapturePair(l, r, "l", "r", 0);
  EXPECT_EQ(unlimited->FrameCount(), -1);
  n = 0;
  while (unlimited->Next(&f)) ++n;
  EXPECT_EQ(n, 4);  // until a capture stops

  const std::string small = WriteGreyVideo(dir / "small.avi", 2, 32, 48, 90);
  auto mismatched = OpenCapturePair(l, small, "l.avi", "small.avi", 0);
  try {
    mismatched->Next(&f);
    ADD_FAILURE() << "different frame sizes accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("small.avi (32×48)"), std::string::npos) << e.what();
  }
  EXPECT_EQ(testing::InputErrorMessage([&] { OpenCapturePair("", r, "a", "b", 1); }),
            "a: no capture source given");
  const std::string nothing = (dir / "nothing.avi").string();
  EXPECT_EQ(testing::InputErrorMessage([&] { OpenCapturePair(l, nothing, "l", "n", 1); }),
            "n: cannot open '" + nothing + "' as a capture");

  // Side-by-side camera path: halves of each frame.
  const std::string sbs = WriteGreyVideo(dir / "sbs.avi", 3, 128, 48, 120);
  auto side = OpenCaptureSideBySide(sbs, "sbs.avi", 2);
  n = 0;
  while (side->Next(&f)) {
    EXPECT_EQ(f.left.size(), cv::Size(64, 48));
    EXPECT_EQ(f.right.size(), cv::Size(64, 48));
    ++n;
  }
  EXPECT_EQ(n, 2);
  EXPECT_EQ(testing::InputErrorMessage([&] { OpenCaptureSideBySide("", "none", 1); }),
            "none: no capture source given");
  // All of it ran in the plugin, loaded from the build tree next to the drapelab executable.
  EXPECT_EQ(LoadedVideoPluginPath(), testing::Executable().parent_path() / "drapelab_video.so");
}

TEST(Sources, MissingCameraIsAnInputErrorNamingTheNode) {
  const int i = AbsentCameraIndex();
  const std::string node = "no camera at /dev/video" + std::to_string(i);
  CameraSourceOptions o;
  o.left_index = i;
  o.right_index = i + 1;
  for (int right : {i + 1, -1}) {  // a pair, then one side-by-side device
    o.right_index = right;
    try {
      OpenCameras(o);
      ADD_FAILURE() << "opened a camera that does not exist";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(node), std::string::npos) << e.what();
    }
  }
  o.right_index = o.left_index;
  EXPECT_THROW(OpenCameras(o), InputError);
}

TEST(CaptureCommand, MissingCameraExitsTwoNamingTheNode) {
  const auto dir = testing::TempDir();
  StereoCalibration c;
  c.image_width = 64;
  c.image_height = 48;
  c.left.K << 50, 0, 32, 0, 50, 24, 0, 0, 1;
  c.right.K = c.left.K;
  c.T = Vector3d(-0.1, 0, 0);
  WriteCalibrationYaml(dir / "calib.yaml", c);
  const int i = AbsentCameraIndex();
  for (const std::string& cams :
       {std::to_string(i) + "," + std::to_string(i + 1), std::to_string(i)}) {
    const auto r = testing::RunDrapelab("capture --camera " + cams + " --frames 1 --calib '" +
                                        (dir / "calib.yaml").string() + "' --out '" +
                                        (dir / "cap.h5").string() + "'");
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_NE(r.output.find("no camera at /dev/video" + std::to_string(i)), std::string::npos)
        << r.output;
    EXPECT_FALSE(std::filesystem::exists(dir / "cap.h5"));
  }
}

// The CLI reads videos through the plugin (drapelab_video.so next to it, capture/video_plugin.h).
TEST(CaptureCommand, SideBySideVideoThroughThePlugin) {
  const auto dir = testing::TempDir();
  datasets::TestSceneOptions options;
  options.render.seed = 3;
  const datasets::TestStereoScene scene = datasets::MakeTestStereoScene(options);
  WriteCalibrationYaml(dir / "calib.yaml", scene.render.calibration);
  cv::Mat sbs;
  cv::hconcat(scene.render.left, scene.render.right, sbs);
  {
    cv::VideoWriter w((dir / "sbs.avi").string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10,
                      sbs.size());
    ASSERT_TRUE(w.isOpened());
    for (int i = 0; i < 2; ++i) w.write(sbs);
  }
  const auto r = testing::RunDrapelab("capture --sbs-video '" + (dir / "sbs.avi").string() +
                                      "' --calib '" + (dir / "calib.yaml").string() + "' --out '" +
                                      (dir / "cap_{frame}.h5").string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("2/2"), std::string::npos) << r.output;
  const Capture cap = datasets::ReadCapture(datasets::H5File::OpenRead(dir / "cap_000001.h5"));
  EXPECT_EQ(cap.color.size(), scene.render.left.size());
  EXPECT_TRUE(std::filesystem::exists(dir / "cap_000000.h5"));
}

TEST(Sources, VideoPluginIsLookedForNextToTheExecutableThenInTheTreeThenInstalled) {
  ASSERT_EQ(::setenv("DRAPELAB_VIDEO_PLUGIN", "some/where.so", 1), 0);
  EXPECT_EQ(VideoPluginCandidates(),
            std::vector<std::filesystem::path>{std::filesystem::current_path() / "some/where.so"});
  ASSERT_EQ(::unsetenv("DRAPELAB_VIDEO_PLUGIN"), 0);
  const std::vector<std::filesystem::path> c = VideoPluginCandidates();
  // This test program runs from build/tests/; the plugin is built in build/apps/.
  const auto here = std::filesystem::read_symlink("/proc/self/exe").parent_path();
  ASSERT_GE(c.size(), 4u);
  EXPECT_EQ(c[0], here / "drapelab_video.so");
  EXPECT_EQ(c[1].filename(), "drapelab_video.so");
  EXPECT_EQ(c[1].parent_path().filename(), "drapelab");  // <libdir>/drapelab from <bindir>
  EXPECT_EQ(c[2], testing::Executable().parent_path() / "drapelab_video.so");
  EXPECT_EQ(c[3].parent_path().filename(), "drapelab");
}

TEST(CaptureCommand, MissingVideoPluginExitsOneNamingTheFileTried) {
  const auto dir = testing::TempDir();
  const std::string video = WriteGreyVideo(dir / "sbs.avi", 2, 128, 48, 100);
  std::ofstream(dir / "not_a_library.so") << "text\n";
  for (const std::string plugin : {"none.so", "not_a_library.so"}) {
    const auto r =
        testing::RunShell("DRAPELAB_VIDEO_PLUGIN=" + testing::ShellQuote(dir / plugin) + " " +
                          testing::ShellQuote(testing::Executable()) + " capture --sbs-video '" +
                          video + "' --rectified --out '" + (dir / "cap.h5").string() + "'");
    EXPECT_EQ(r.exit_code, 1) << r.output;
    EXPECT_NE(r.output.find("drapelab: failed: video files, cameras and images in formats other "
                            "than PNG and JPEG are read through drapelab's video plugin "
                            "drapelab_video.so"),
              std::string::npos)
        << r.output;
    EXPECT_NE(r.output.find((dir / plugin).string() +
                            (plugin == "none.so" ? ": no such file" : ": cannot be loaded: ")),
              std::string::npos)
        << r.output;
    EXPECT_NE(r.output.find("set DRAPELAB_VIDEO_PLUGIN to the plugin's path"), std::string::npos)
        << r.output;
    EXPECT_FALSE(std::filesystem::exists(dir / "cap.h5"));
  }
}

TEST(Devices, KnownStereoCamerasAreNamed) {
  EXPECT_NE(KnownStereoCameraName(0x2b03, 0xf780).find("ZED 2"), std::string::npos);
  EXPECT_NE(KnownStereoCameraName(0x8086, 0x0b07).find("D435"), std::string::npos);
  EXPECT_NE(KnownStereoCameraName(0x1e10, 0x1234).find("Point Grey"), std::string::npos);
  EXPECT_EQ(KnownStereoCameraName(0x046d, 0x0825), "");  // a plain Logitech webcam
  EXPECT_EQ(KnownStereoCameraName(0x8086, 0x1234), "");  // other Intel hardware
}

TEST(Devices, CommandReportsAndExitsZero) {
  const auto r = testing::RunDrapelab("devices");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("V4L2 nodes:"), std::string::npos) << r.output;
  const DeviceReport report = ListVideoDevices();
  if (!report.any_camera()) {
    EXPECT_NE(r.output.find("no cameras found"), std::string::npos) << r.output;
  }
  DeviceReport empty;
  EXPECT_NE(FormatDeviceReport(empty).find("no cameras found"), std::string::npos);
  DeviceReport denied;
  V4l2Node node;
  node.path = "/dev/video0";
  node.error = "permission denied (add yourself to the 'video' group)";
  denied.v4l2.push_back(node);
  EXPECT_NE(FormatDeviceReport(denied).find("permission denied"), std::string::npos);
}

}  // namespace
}  // namespace drapelab::capture
