// Capture stage speed: 1024×768 pair, 64 disparities, drapelab's default matcher with full
// validation vs plain OpenCV SGBM on the same pair (target: ≤ 1.5× plain SGBM).
// The pair is Middlebury Aloe (datasets/real/middlebury2006_aloe_opencv) resized to 1024×768,
// and the synthetic tea towel (datasets::MakeTestStereoScene: 1024×768, ~1 m, f = 1250 px,
// B = 12 cm), both the rectified matching alone and the whole ComputeCapture (rectify, match,
// validate, register to the original left image, segment).
#include <filesystem>

#include <benchmark/benchmark.h>
#include <opencv2/imgproc.hpp>

#include "capture/image_io.h"
#include "capture/segmentation.h"
#include "capture/stereo.h"
#include "datasets/synth.h"
#include "datasets/test_scene.h"
#include "sim/scene.h"

namespace {

using drapelab::capture::ComputeDisparityRectified;
using drapelab::capture::LeftRightCheck;
using drapelab::capture::MatcherPreset;
using drapelab::capture::StereoMatcherOptions;
namespace datasets = drapelab::datasets;

struct Pair {
  cv::Mat left, right;
};

const Pair& AloePair() {
  static const Pair pair = [] {
    // The source tree from this file's path (bench/capture_bench.cpp).
    const std::string dir = (std::filesystem::path(__FILE__).parent_path().parent_path() /
                             "datasets/real/middlebury2006_aloe_opencv/")
                                .string();
    Pair p;
    cv::resize(drapelab::capture::ReadImage(dir + "aloeL.jpg"), p.left, cv::Size(1024, 768), 0, 0,
               cv::INTER_AREA);
    cv::resize(drapelab::capture::ReadImage(dir + "aloeR.jpg"), p.right, cv::Size(1024, 768), 0, 0,
               cv::INTER_AREA);
    return p;
  }();
  return pair;
}

/// The synthetic tea towel render and its rectified pair.
struct Synthetic {
  datasets::TestStereoScene scene;
  cv::Mat left_rect, right_rect;
};

const Synthetic& TowelPair() {
  static const Synthetic s = [] {
    datasets::TestSceneOptions options;
    options.render.seed = 11;
    options.yaw_deg = 12.0;
    options.fold_angle_deg = 8.0;
    Synthetic t{datasets::MakeTestStereoScene(options), {}, {}};
    const drapelab::capture::Rectification r =
        drapelab::capture::ComputeRectification(t.scene.render.calibration);
    t.left_rect = drapelab::capture::RectifyImage(r, t.scene.render.left, false);
    t.right_rect = drapelab::capture::RectifyImage(r, t.scene.render.right, true);
    return t;
  }();
  return s;
}

// 64 disparities from 112 px: 0.86–1.34 m at f·B = 150 px·m (the cloth spans ≈ 0.9–1.1 m).
constexpr int kTowelMinDisparity = 112;

void RunTowel(benchmark::State& state, StereoMatcherOptions o) {
  const Synthetic& t = TowelPair();
  o.num_disparities = 64;
  o.min_disparity = kTowelMinDisparity;
  for (auto _ : state) {
    cv::Mat d = ComputeDisparityRectified(t.left_rect, t.right_rect, o);
    benchmark::DoNotOptimize(d.data);
  }
  state.SetLabel("synthetic 1024x768, 64 disparities");
}

void RunTowelCapture(benchmark::State& state, StereoMatcherOptions o) {
  const Synthetic& t = TowelPair();
  o.num_disparities = 64;
  o.min_disparity = kTowelMinDisparity;
  for (auto _ : state) {
    drapelab::capture::Capture c = drapelab::capture::ComputeCapture(
        t.scene.render.left, t.scene.render.right, t.scene.render.calibration, o);
    benchmark::DoNotOptimize(c.depth.data);
  }
  state.SetLabel("synthetic 1024x768, 64 disparities, whole capture");
}

/// datasets/scenes/rotated.json rendered (converging rig, 20 cm baseline, toed in 11.4°).
const drapelab::datasets::SynthResult& RotatedScene() {
  static const drapelab::datasets::SynthResult s = [] {
    const std::string path = (std::filesystem::path(__FILE__).parent_path().parent_path() /
                              "datasets/scenes/rotated.json")
                                 .string();
    return datasets::SynthesizeDrape(drapelab::sim::LoadScene(path));
  }();
  return s;
}

/// The whole ComputeCapture on the rotated scene with the capture command's default depth range
/// (0.6–2.0 m: disparities −165..138 px after rectification, 304 wide).
void RunRotatedCapture(benchmark::State& state, StereoMatcherOptions o) {
  const auto& r = RotatedScene().render;
  o.min_depth_m = 0.6;
  o.max_depth_m = 2.0;
  for (auto _ : state) {
    drapelab::capture::Capture c =
        drapelab::capture::ComputeCapture(r.left, r.right, r.calibration, o);
    benchmark::DoNotOptimize(c.depth.data);
  }
  state.SetLabel("rotated scene 1024x768, 0.6-2.0 m, whole capture");
}

// The cloth mask alone on the rotated scene's left image (SegmentCloth, with the renderer's depth
// for the growth step), with its hysteresis (default) and without (arg 0).
void BM_SegmentClothRotated(benchmark::State& state) {
  const auto& r = RotatedScene().render;
  drapelab::capture::SegmentationOptions o;
  if (state.range(0) == 0) o.hysteresis_ratio = 0;
  for (auto _ : state) {
    cv::Mat m = drapelab::capture::SegmentCloth(r.left, r.depth_left, o);
    benchmark::DoNotOptimize(m.data);
  }
  state.SetLabel(state.range(0) ? "rotated left 1024x768, with hysteresis" : "without hysteresis");
}

void Run(benchmark::State& state, StereoMatcherOptions o) {
  const Pair& p = AloePair();
  if (p.left.empty()) {
    state.SkipWithError("datasets/real/middlebury2006_aloe_opencv not found");
    return;
  }
  o.num_disparities = 64;
  o.min_disparity = 0;
  for (auto _ : state) {
    cv::Mat d = ComputeDisparityRectified(p.left, p.right, o);
    benchmark::DoNotOptimize(d.data);
  }
  state.SetLabel("1024x768, 64 disparities");
}

void BM_PlainOpenCvSgbm(benchmark::State& state) {
  Run(state, StereoMatcherOptions::FromPreset(MatcherPreset::kOpenCvSgbm));
}
void BM_DrapelabDefault(benchmark::State& state) {
  Run(state, StereoMatcherOptions::FromPreset(MatcherPreset::kSgbm));
}
void BM_DrapelabDefaultNoOrderCheck(benchmark::State& state) {
  // The default without the left/right order check (StereoMatcherOptions::check_pair_order).
  StereoMatcherOptions o = StereoMatcherOptions::FromPreset(MatcherPreset::kSgbm);
  o.check_pair_order = false;
  Run(state, o);
}
void BM_DrapelabFullValidation(benchmark::State& state) {
  // Default + texture validation switched on (every check of the preset active).
  StereoMatcherOptions o = StereoMatcherOptions::FromPreset(MatcherPreset::kSgbm);
  o.texture_threshold = 0.5;
  Run(state, o);
}
void BM_DrapelabRightMatcherCheck(benchmark::State& state) {
  StereoMatcherOptions o = StereoMatcherOptions::FromPreset(MatcherPreset::kSgbm);
  o.texture_threshold = 0.5;
  o.left_right_check = LeftRightCheck::kRightMatcher;
  Run(state, o);
}
void BM_DrapelabNoRidgeSuppression(benchmark::State& state) {
  StereoMatcherOptions o = StereoMatcherOptions::FromPreset(MatcherPreset::kSgbm);
  o.refine_subpixel = false;
  o.plane_fit_window_px = 0;
  Run(state, o);
}
void BM_DrapelabFullValidationNoRidgeSuppression(benchmark::State& state) {
  // Every validation (cost-volume LR, uniqueness, texture, speckle, median), no ridge suppression.
  StereoMatcherOptions o = StereoMatcherOptions::FromPreset(MatcherPreset::kSgbm);
  o.texture_threshold = 0.5;
  o.refine_subpixel = false;
  o.plane_fit_window_px = 0;
  Run(state, o);
}
void BM_Triclops(benchmark::State& state) {
  Run(state, StereoMatcherOptions::FromPreset(MatcherPreset::kTriclops));
}

void BM_TowelPlainOpenCvSgbm(benchmark::State& state) {
  RunTowel(state, StereoMatcherOptions::FromPreset(MatcherPreset::kOpenCvSgbm));
}
void BM_TowelDrapelabDefault(benchmark::State& state) {
  RunTowel(state, StereoMatcherOptions::FromPreset(MatcherPreset::kSgbm));
}
void BM_TowelCaptureDefault(benchmark::State& state) {
  RunTowelCapture(state, StereoMatcherOptions::FromPreset(MatcherPreset::kSgbm));
}
// Without the border padding (pad_borders, on by default since 13 Dec 2026): what it costs.
StereoMatcherOptions Unpadded() {
  StereoMatcherOptions o = StereoMatcherOptions::FromPreset(MatcherPreset::kSgbm);
  o.pad_borders = false;
  return o;
}
void BM_DrapelabDefaultUnpadded(benchmark::State& state) {
  Run(state, Unpadded());
}
void BM_TowelDrapelabDefaultUnpadded(benchmark::State& state) {
  RunTowel(state, Unpadded());
}
void BM_RotatedCaptureDefault(benchmark::State& state) {
  RunRotatedCapture(state, StereoMatcherOptions::FromPreset(MatcherPreset::kSgbm));
}
void BM_RotatedCaptureNoOrderCheck(benchmark::State& state) {
  StereoMatcherOptions o = StereoMatcherOptions::FromPreset(MatcherPreset::kSgbm);
  o.check_pair_order = false;
  RunRotatedCapture(state, o);
}
void BM_RotatedCaptureDefaultUnpadded(benchmark::State& state) {
  RunRotatedCapture(state, Unpadded());
}

BENCHMARK(BM_PlainOpenCvSgbm)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_DrapelabDefault)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_DrapelabFullValidation)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_DrapelabRightMatcherCheck)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_DrapelabNoRidgeSuppression)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_DrapelabFullValidationNoRidgeSuppression)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_Triclops)->Unit(benchmark::kMillisecond)->MinTime(2.0);
// The same with the CPU column = CPU time of the whole process (all threads): the ridge
// suppression and the median run on the OpenCV thread pool, which the default (main-thread)
// CPU column does not count.
BENCHMARK(BM_PlainOpenCvSgbm)
    ->Name("BM_PlainOpenCvSgbm_ProcessCpu")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_DrapelabDefault)
    ->Name("BM_DrapelabDefault_ProcessCpu")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_DrapelabNoRidgeSuppression)
    ->Name("BM_DrapelabNoRidgeSuppression_ProcessCpu")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
// Synthetic tea towel: plain SGBM and the default on the rectified pair, and the whole
// capture with the default (whole-process CPU).
BENCHMARK(BM_TowelPlainOpenCvSgbm)
    ->Name("BM_TowelPlainOpenCvSgbm_ProcessCpu")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_TowelDrapelabDefault)
    ->Name("BM_TowelDrapelabDefault_ProcessCpu")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_TowelCaptureDefault)
    ->Name("BM_TowelCaptureDefault_ProcessCpu")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

// The order check's cost: the default with check_pair_order off, on Aloe.
BENCHMARK(BM_DrapelabDefaultNoOrderCheck)
    ->Name("BM_DrapelabDefaultNoOrderCheck_ProcessCpu")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

// The border padding's cost: the same with pad_borders off (Aloe, towel, rotated capture).
BENCHMARK(BM_DrapelabDefaultUnpadded)
    ->Name("BM_DrapelabDefaultUnpadded_ProcessCpu")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_TowelDrapelabDefaultUnpadded)
    ->Name("BM_TowelDrapelabDefaultUnpadded_ProcessCpu")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_RotatedCaptureDefault)
    ->Name("BM_RotatedCaptureDefault_ProcessCpu")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_RotatedCaptureDefaultUnpadded)
    ->Name("BM_RotatedCaptureDefaultUnpadded_ProcessCpu")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
// The order check on a converging rig (both orders rectified and correlated).
BENCHMARK(BM_RotatedCaptureNoOrderCheck)
    ->Name("BM_RotatedCaptureNoOrderCheck_ProcessCpu")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

BENCHMARK(BM_SegmentClothRotated)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->MinTime(1.0);

}  // namespace

BENCHMARK_MAIN();
