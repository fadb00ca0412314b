// Capture stage speed: 1024×768 pair, 64 disparities, drapelab's default matcher with full
// validation vs plain OpenCV SGBM on the same pair (target: ≤ 1.5× plain SGBM).
// The pair is Middlebury Aloe (datasets/real/middlebury2006_aloe_opencv) resized to 1024×768.
#include <filesystem>

#include <benchmark/benchmark.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/stereo.h"

namespace {

using drapelab::capture::ComputeDisparityRectified;
using drapelab::capture::LeftRightCheck;
using drapelab::capture::MatcherPreset;
using drapelab::capture::StereoMatcherOptions;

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
    cv::resize(cv::imread(dir + "aloeL.jpg"), p.left, cv::Size(1024, 768), 0, 0, cv::INTER_AREA);
    cv::resize(cv::imread(dir + "aloeR.jpg"), p.right, cv::Size(1024, 768), 0, 0, cv::INTER_AREA);
    return p;
  }();
  return pair;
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

}  // namespace

BENCHMARK_MAIN();
