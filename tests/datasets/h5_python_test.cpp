// drapelab's HDF5 files and h5py agree (datasets/SCHEMA.md): files written by drapelab read in
// Python with the documented layout, and files written by h5py as documented read in drapelab.
// Skipped only when /usr/bin/python3 lacks h5py.
#include <cmath>
#include <cstdio>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/error.h"
#include "datasets/h5_store.h"
#include "testing/test_utils.h"

namespace drapelab::datasets {
namespace {

using drapelab::testing::TempDir;

using Result = drapelab::testing::CommandResult;
const auto Quote = drapelab::testing::ShellQuote;

Result RunPython(const std::filesystem::path& script, const std::string& args) {
  return drapelab::testing::RunShell("/usr/bin/python3 " + Quote(script) + " " + args);
}

bool PythonHasH5py() {
  return std::system("/usr/bin/python3 -c 'import h5py, numpy' >/dev/null 2>&1") == 0;
}

TEST(H5Python, DrapelabMeshAndCaptureReadInH5pyAsDocumented) {
  if (!PythonHasH5py()) GTEST_SKIP() << "/usr/bin/python3 has no h5py";
  const auto dir = TempDir();
  ClothMesh mesh = ClothMesh::FromGrid(4, 3, 0.02, 0.03);
  for (int k = 0; k < mesh.num_vertices(); ++k) mesh.xyz(k, 2) = 0.5 + 0.01 * k;
  mesh.valid(5) = 0;
  mesh.xyz.row(5).setConstant(std::nan(""));
  capture::Capture cap;
  cap.color = cv::Mat(6, 8, CV_8UC3, cv::Scalar(10, 20, 30));  // BGR in memory
  cap.depth = cv::Mat(6, 8, CV_32FC1, cv::Scalar(0.75));
  cap.depth.at<float>(1, 2) = std::nanf("");
  cap.mask = cv::Mat(6, 8, CV_8UC1, cv::Scalar(1));
  {
    H5File file = H5File::Create(dir / "cap.h5");
    WriteCapture(file, cap);
    WriteMesh(file, mesh);
    file.Commit();
  }
  std::ofstream(dir / "check.py") << R"(
import sys, h5py, numpy as np
with h5py.File(sys.argv[1], "r") as f:
    assert f.attrs["format"] == "drapelab", f.attrs["format"]
    assert f.attrs["version"] == 1
    uv, xyz = f["/mesh/uv"][...], f["/mesh/xyz"][...]
    valid, ij, tri = f["/mesh/valid"][...], f["/mesh/ij"][...], f["/mesh/triangles"][...]
    assert uv.shape == (12, 2) and uv.dtype == np.float64
    assert xyz.shape == (12, 3) and xyz.dtype == np.float64
    assert valid.dtype == np.uint8 and ij.dtype == np.int32 and tri.dtype == np.int32
    assert tri.shape == (12, 3)
    assert np.isnan(xyz[5]).all() and valid[5] == 0 and valid.sum() == 11
    assert abs(uv[7, 0] - 0.06) < 1e-15 and abs(uv[7, 1] - 0.03) < 1e-15
    assert tuple(ij[7]) == (3, 1)
    assert abs(xyz[7, 2] - 0.57) < 1e-15
    for name in ["uv", "xyz", "valid", "ij", "triangles"]:
        assert "units" in f["/mesh/" + name].attrs, name
    assert f["/mesh/xyz"].attrs["units"] == "m"
    rgb = f["/capture/color"][...]
    assert rgb.shape == (6, 8, 3) and rgb.dtype == np.uint8
    assert tuple(rgb[0, 0]) == (30, 20, 10), rgb[0, 0]   # RGB on disk
    assert f["/capture/color"].attrs["channel_order"] == "RGB"
    depth = f["/capture/depth"]
    assert depth.dtype == np.float32 and depth.attrs["units"] == "m"
    assert depth.compression == "gzip" and depth.chunks is not None and depth.shuffle
    assert np.isnan(depth[1, 2]) and depth[0, 0] == np.float32(0.75)
    assert f["/capture/mask"][...].sum() == 48
print("python ok")
)";
  const Result result = RunPython(dir / "check.py", Quote(dir / "cap.h5"));
  EXPECT_EQ(result.exit_code, 0) << result.output;
  EXPECT_EQ(result.output, "python ok\n");
}

TEST(H5Python, MeshWrittenByH5pyAsDocumentedReadsInDrapelab) {
  if (!PythonHasH5py()) GTEST_SKIP() << "/usr/bin/python3 has no h5py";
  const auto dir = TempDir();
  // The writing example of SCHEMA.md, with numpy's default int64 for the indices and bool valid.
  std::ofstream(dir / "write.py") << R"(
import sys, h5py, numpy as np
nu, nv = 3, 2
uv = np.array([[0.01 * i, 0.02 * j] for j in range(nv) for i in range(nu)])
xyz = np.column_stack([uv, np.full(len(uv), 0.4)])
xyz[4] = np.nan
valid = np.ones(len(uv), bool); valid[4] = False
ij = np.array([[i, j] for j in range(nv) for i in range(nu)])
tri = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
with h5py.File(sys.argv[1], "w") as f:
    f.attrs["format"] = "drapelab"
    f.attrs["version"] = 1
    for name, data, units in [("uv", uv, "m"), ("xyz", xyz, "m"),
                              ("valid", valid.astype(np.uint8), "1"),
                              ("ij", ij.astype(np.int32), "1"),
                              ("triangles", tri, "1")]:          # int64, as numpy makes it
        f.create_dataset("/mesh/" + name, data=data).attrs["units"] = units
    f["/bad/triangles"] = np.array([[0, 1, 2.5]])
    f["/bad/uv"] = uv
    f["/bad/xyz"] = xyz
)";
  const auto path = dir / "mine.h5";
  const Result result = RunPython(dir / "write.py", Quote(path));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  const ClothMesh mesh = ReadMeshFile(path);
  ASSERT_EQ(mesh.num_vertices(), 6);
  ASSERT_EQ(mesh.num_triangles(), 4);
  EXPECT_EQ(mesh.triangles(3, 1), 5);
  EXPECT_EQ(mesh.valid(4), 0);
  EXPECT_TRUE(std::isnan(mesh.xyz(4, 0)));
  EXPECT_EQ(mesh.uv(5, 0), 0.02);
  EXPECT_EQ(mesh.uv(5, 1), 0.02);
  EXPECT_EQ(mesh.xyz(5, 2), 0.4);
  EXPECT_EQ(mesh.ij(5, 0), 2);
  EXPECT_EQ(mesh.ij(5, 1), 1);
  // A float index is refused, naming the file, dataset and element.
  try {
    ReadMesh(H5File::OpenRead(path), "/bad");
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr(
                              path.string() +
                              ": dataset '/bad/triangles' element 2 = 2.5 is not an integer"));
  }
}

TEST(H5Python, CaptureWrittenByH5pyWithFloat64DepthReadsInDrapelab) {
  if (!PythonHasH5py()) GTEST_SKIP() << "/usr/bin/python3 has no h5py";
  const auto dir = TempDir();
  std::ofstream(dir / "write.py") << R"(
import sys, h5py, numpy as np
with h5py.File(sys.argv[1], "w") as f:
    f.attrs["format"] = "drapelab"
    f.attrs["version"] = 1
    rgb = np.zeros((4, 5, 3), np.uint8); rgb[..., 0] = 200   # pure red
    f["/capture/color"] = rgb
    f["/capture/depth"] = np.full((4, 5), 1.25)              # float64
    f["/capture/mask"] = np.ones((4, 5), np.uint8)
)";
  const auto path = dir / "cap.h5";
  ASSERT_EQ(RunPython(dir / "write.py", Quote(path)).exit_code, 0);
  const capture::Capture cap = ReadCapture(H5File::OpenRead(path));
  ASSERT_EQ(cap.color.type(), CV_8UC3);
  EXPECT_EQ(cap.color.at<cv::Vec3b>(2, 3), cv::Vec3b(0, 0, 200));  // BGR in memory
  ASSERT_EQ(cap.depth.type(), CV_32FC1);
  EXPECT_EQ(cap.depth.at<float>(3, 4), 1.25f);
  EXPECT_EQ(cv::countNonZero(cap.mask), 20);
}

}  // namespace
}  // namespace drapelab::datasets
