// bench_measure: grid detection (all four stages) and the whole MeasureCapture on a 1024×768
// render of the 21×25 tea towel (datasets::MakeTestStereoScene, default options), and the grid
// detection on the bundled corner_fold scene, where the template fit places what the line fits
// leave.
#include <cmath>
#include <string>
#include <utility>

#include <benchmark/benchmark.h>

#include "capture/stereo.h"
#include "datasets/synth.h"
#include "datasets/test_scene.h"
#include "measure/drape_shadow.h"
#include "measure/measure_capture.h"
#include "sim/scene.h"

namespace {

const drapelab::datasets::TestStereoScene& Scene() {
  static const drapelab::datasets::TestStereoScene scene =
      drapelab::datasets::MakeTestStereoScene();
  return scene;
}

/// Times DetectGrid on the scene's left image with `options`.
void RunDetectGrid(benchmark::State& state,
                   const drapelab::measure::GridDetectionOptions& options) {
  const auto& r = Scene().render;
  const auto grid = Scene().pattern.grid;
  size_t corners = 0;
  for (auto _ : state) {
    const auto det = drapelab::measure::DetectGrid(r.left, r.mask_left, grid, options);
    corners = det.corners.size();
    benchmark::DoNotOptimize(corners);
  }
  state.counters["corners"] = static_cast<double>(corners);
}

void BM_DetectGrid(benchmark::State& state) {
  RunDetectGrid(state, {});
}
BENCHMARK(BM_DetectGrid)->Unit(benchmark::kMillisecond);

// The same without fold tracing (CornerOptions::trace_fold_lines): its cost as a same-run ratio.
void BM_DetectGridNoTrace(benchmark::State& state) {
  drapelab::measure::GridDetectionOptions o;
  o.corners.trace_fold_lines = false;
  RunDetectGrid(state, o);
}
BENCHMARK(BM_DetectGridNoTrace)->Unit(benchmark::kMillisecond);

// The same without the shading-flattened gradient refinement (CornerOptions::flatten_shading)
// and without bridging (trace_bridge_max_gap = 0): their cost as a same-run ratio.
void BM_DetectGridNoFlattenNoBridge(benchmark::State& state) {
  drapelab::measure::GridDetectionOptions o;
  o.corners.flatten_shading = false;
  o.corners.trace_bridge_max_gap = 0;
  RunDetectGrid(state, o);
}
BENCHMARK(BM_DetectGridNoFlattenNoBridge)->Unit(benchmark::kMillisecond);

void BM_DetectSquares(benchmark::State& state) {
  const auto& r = Scene().render;
  const auto grid = Scene().pattern.grid;
  for (auto _ : state)
    benchmark::DoNotOptimize(drapelab::measure::DetectSquares(r.left, r.mask_left, grid));
}
BENCHMARK(BM_DetectSquares)->Unit(benchmark::kMillisecond);

/// Times the whole stereo MeasureCapture of the scene with `options`.
void RunMeasureCaptureStereo(benchmark::State& state,
                             const drapelab::measure::MeasureOptions& options) {
  const auto& r = Scene().render;
  const auto grid = Scene().pattern.grid;
  drapelab::capture::Capture cap;
  cap.color = r.left;
  cap.mask = r.mask_left;
  cap.depth = r.depth_left;
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        drapelab::measure::MeasureCapture(cap, grid, r.right, &r.calibration, options));
  }
}

void BM_MeasureCaptureStereo(benchmark::State& state) {
  RunMeasureCaptureStereo(state, {});
}
BENCHMARK(BM_MeasureCaptureStereo)->Unit(benchmark::kMillisecond);

// The same without flattening and bridging (see BM_DetectGridNoFlattenNoBridge).
void BM_MeasureCaptureStereoNoFlattenNoBridge(benchmark::State& state) {
  drapelab::measure::MeasureOptions o;
  o.detection.corners.flatten_shading = false;
  o.detection.corners.trace_bridge_max_gap = 0;
  RunMeasureCaptureStereo(state, o);
}
BENCHMARK(BM_MeasureCaptureStereoNoFlattenNoBridge)->Unit(benchmark::kMillisecond);

// The same without placing right-only intersections in the left image
// (MeasureOptions::transfer_right_only): its cost as a same-run ratio (this scene has none to
// place, so this is the cost of looking).
void BM_MeasureCaptureStereoNoTransfer(benchmark::State& state) {
  drapelab::measure::MeasureOptions o;
  o.transfer_right_only = false;
  RunMeasureCaptureStereo(state, o);
}
BENCHMARK(BM_MeasureCaptureStereoNoTransfer)->Unit(benchmark::kMillisecond);

// One right-to-left transfer (TransferRightCornerToLeft): the right camera's ray through a right
// corner against the left depth map, for every true right corner of the scene in turn.
void BM_TransferRightCornerToLeft(benchmark::State& state) {
  const auto& r = Scene().render;
  const drapelab::measure::MeasureOptions o;
  size_t k = 0, placed = 0, tried = 0;
  for (auto _ : state) {
    const drapelab::Vector2d px_right = r.corners.px_right.row(k).transpose();
    k = (k + 1) % r.corners.px_right.rows();
    drapelab::Vector3d xyz;
    drapelab::Vector2d px_left;
    placed += drapelab::measure::TransferRightCornerToLeft(r.depth_left, r.calibration, px_right, o,
                                                           &xyz, &px_left);
    ++tried;
  }
  state.counters["placed_fraction"] = tried ? double(placed) / double(tried) : 0.0;
}
BENCHMARK(BM_TransferRightCornerToLeft)->Unit(benchmark::kMicrosecond);

// The dense (u,v) raster of MeasureCapture alone (DenseUv): every cloth pixel inside a square
// whose four corners were found, from the left detection's corners.
void BM_DenseUv(benchmark::State& state) {
  const auto& r = Scene().render;
  const auto grid = Scene().pattern.grid;
  const auto corners = drapelab::measure::DetectGrid(r.left, r.mask_left, grid).corners;
  cv::Mat uv;
  for (auto _ : state) {
    uv = drapelab::measure::DenseUv(grid, corners, r.left.size(), r.mask_left);
    benchmark::DoNotOptimize(uv.data);
  }
  size_t valid = 0;
  for (int y = 0; y < uv.rows; ++y)
    for (int x = 0; x < uv.cols; ++x) valid += std::isfinite(uv.at<cv::Vec2f>(y, x)[0]);
  state.counters["pixels"] = static_cast<double>(valid);
}
BENCHMARK(BM_DenseUv)->Unit(benchmark::kMillisecond);

}  // namespace

// corner_fold (datasets/scenes/corner_fold.json, seed 1): a corner folded over the front, 473
// visible intersections; the template fit has candidates here (none on the default scene).
const drapelab::datasets::SynthResult& CornerFold() {
  static const drapelab::datasets::SynthResult synth = [] {
    drapelab::datasets::SynthOptions o;
    o.seed = 1;
    return drapelab::datasets::SynthesizeDrape(
        drapelab::sim::LoadScene(std::string(DRAPELAB_SOURCE_DIR) +
                                 "/datasets/scenes/corner_fold.json"),
        o);
  }();
  return synth;
}

void RunDetectGridCornerFold(benchmark::State& state, bool template_fit) {
  const auto& s = CornerFold();
  drapelab::measure::GridDetectionOptions options;
  options.corners.template_fit.enabled = template_fit;
  options.corners.template_fit.refine_border = template_fit;
  size_t corners = 0;
  for (auto _ : state) {
    const auto det =
        drapelab::measure::DetectGrid(s.render.left, s.render.mask_left, s.pattern.grid, options);
    corners = det.corners.size();
    benchmark::DoNotOptimize(corners);
  }
  state.counters["corners"] = static_cast<double>(corners);
}
void BM_DetectGridCornerFold(benchmark::State& state) {
  RunDetectGridCornerFold(state, true);
}
BENCHMARK(BM_DetectGridCornerFold)->Unit(benchmark::kMillisecond);
void BM_DetectGridCornerFoldNoTemplate(benchmark::State& state) {
  RunDetectGridCornerFold(state, false);
}
BENCHMARK(BM_DetectGridCornerFoldNoTemplate)->Unit(benchmark::kMillisecond);

// The Cusick drape coefficient of the bundled Cusick experiment (datasets/experiments/cusick.json)
// seen from above at 1 m, from its SGBM capture (made once): the flat top's plane, the colour
// silhouette, the shadow of ~120 000 pixel triangles in 0.5 mm cells and the interval.
void BM_CusickFromCapture(benchmark::State& state) {
  static const auto data = [] {
    const drapelab::datasets::SynthResult synth =
        drapelab::datasets::SynthesizeDrape(drapelab::sim::LoadScene(
            std::string(DRAPELAB_SOURCE_DIR) + "/datasets/experiments/cusick.json"));
    drapelab::capture::StereoMatcherOptions o;
    o.min_depth_m = 0.6;
    o.max_depth_m = 2.0;
    return std::make_pair(drapelab::capture::ComputeCapture(synth.render.left, synth.render.right,
                                                            synth.render.calibration, o),
                          synth.render.calibration);
  }();
  double dc = 0;
  for (auto _ : state) {
    dc = drapelab::measure::CusickDrapeFromCapture(data.first, &data.second).coefficient;
    benchmark::DoNotOptimize(dc);
  }
  state.counters["DC"] = dc;
  state.SetLabel("1024x768, the 30 cm disc at 1 m");
}
BENCHMARK(BM_CusickFromCapture)->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
