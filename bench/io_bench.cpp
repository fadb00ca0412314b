// I/O speed of the HDF5 store and mesh formats: a 1024×768 capture (cap.h5) and a 200×200-vertex
// mesh (mesh.h5, PLY). Files go to the system temporary folder; figures in bench/results/io.md.
#include <cmath>
#include <filesystem>
#include <random>
#include <unistd.h>

#include <benchmark/benchmark.h>
#include <opencv2/imgproc.hpp>

#include "core/cloth_mesh.h"
#include "core/mesh_io.h"
#include "datasets/h5_store.h"

namespace {

namespace fs = std::filesystem;
using drapelab::ClothMesh;
using drapelab::capture::Capture;

fs::path BenchDir() {
  const fs::path dir =
      fs::temp_directory_path() / ("drapelab_io_bench_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return dir;
}

// A capture that compresses like a real one: smooth depth, textured colour, a cloth mask.
Capture MakeCapture(int width, int height) {
  Capture cap;
  cap.color = cv::Mat(height, width, CV_8UC3);
  cv::randu(cap.color, 0, 255);
  cv::GaussianBlur(cap.color, cap.color, cv::Size(5, 5), 1.5);
  cap.depth = cv::Mat(height, width, CV_32FC1);
  cap.mask = cv::Mat::zeros(height, width, CV_8UC1);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      const bool cloth = std::abs(c - width / 2) < width / 3 && r > height / 8;
      cap.depth.at<float>(r, c) =
          cloth ? 0.9f + 0.05f * std::sin(0.02f * c) * std::cos(0.015f * r) : NAN;
      cap.mask.at<uint8_t>(r, c) = cloth ? 1 : 0;
    }
  }
  return cap;
}

ClothMesh MakeMesh(int n) {
  ClothMesh mesh = ClothMesh::FromGrid(n, n, 0.002, 0.002);
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 1e-3);
  for (int k = 0; k < mesh.num_vertices(); ++k) mesh.xyz(k, 2) = 0.8 + noise(rng);
  return mesh;
}

void BM_WriteCaptureH5(benchmark::State& state) {
  const Capture cap = MakeCapture(1024, 768);
  const fs::path path = BenchDir() / "cap.h5";
  for (auto _ : state) {
    auto file = drapelab::datasets::H5File::Create(path);
    drapelab::datasets::WriteCapture(file, cap);
    file.Commit();
  }
  state.counters["file_MB"] = fs::file_size(path) / 1e6;
  state.counters["raw_MB"] = 1024.0 * 768 * (3 + 4 + 1) / 1e6;
}
BENCHMARK(BM_WriteCaptureH5)->Unit(benchmark::kMillisecond);

void BM_ReadCaptureH5(benchmark::State& state) {
  const fs::path path = BenchDir() / "cap_read.h5";
  {
    auto file = drapelab::datasets::H5File::Create(path);
    drapelab::datasets::WriteCapture(file, MakeCapture(1024, 768));
    file.Commit();
  }
  for (auto _ : state) {
    const auto file = drapelab::datasets::H5File::OpenRead(path);
    benchmark::DoNotOptimize(drapelab::datasets::ReadCapture(file));
  }
}
BENCHMARK(BM_ReadCaptureH5)->Unit(benchmark::kMillisecond);

void BM_WriteMeshH5(benchmark::State& state) {
  const ClothMesh mesh = MakeMesh(200);
  const fs::path path = BenchDir() / "mesh.h5";
  for (auto _ : state) drapelab::datasets::WriteMeshFile(path, mesh);
  state.counters["file_MB"] = fs::file_size(path) / 1e6;
}
BENCHMARK(BM_WriteMeshH5)->Unit(benchmark::kMillisecond);

void BM_ReadMeshH5(benchmark::State& state) {
  const fs::path path = BenchDir() / "mesh_read.h5";
  drapelab::datasets::WriteMeshFile(path, MakeMesh(200));
  for (auto _ : state) benchmark::DoNotOptimize(drapelab::datasets::ReadMeshFile(path));
}
BENCHMARK(BM_ReadMeshH5)->Unit(benchmark::kMillisecond);

void BM_WritePly(benchmark::State& state) {
  const ClothMesh mesh = MakeMesh(200);
  drapelab::MeshWriteOptions options;
  options.ply_format =
      state.range(0) ? drapelab::PlyFormat::kBinaryLittleEndian : drapelab::PlyFormat::kAscii;
  const fs::path path = BenchDir() / "mesh.ply";
  for (auto _ : state) drapelab::WritePly(path, mesh, {}, options);
  state.counters["file_MB"] = fs::file_size(path) / 1e6;
  state.SetLabel(state.range(0) ? "binary" : "ascii");
}
BENCHMARK(BM_WritePly)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_ReadPly(benchmark::State& state) {
  drapelab::MeshWriteOptions options;
  options.ply_format =
      state.range(0) ? drapelab::PlyFormat::kBinaryLittleEndian : drapelab::PlyFormat::kAscii;
  const fs::path path = BenchDir() / "mesh_read.ply";
  drapelab::WritePly(path, MakeMesh(200), {}, options);
  for (auto _ : state) benchmark::DoNotOptimize(drapelab::ReadPly(path));
  state.SetLabel(state.range(0) ? "binary" : "ascii");
}
BENCHMARK(BM_ReadPly)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  std::error_code ec;
  fs::remove_all(BenchDir(), ec);
  return 0;
}
