#include "datasets/h5_store.h"

#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/error.h"
#include "testing/test_utils.h"

namespace drapelab::datasets {
namespace {

using drapelab::testing::MaxAbsDiff;
using drapelab::testing::TempDir;
using ::testing::HasSubstr;

using drapelab::testing::InputErrorMessage;

// Files in `dir` (to check that failed writes leave nothing, not even temporaries).
std::vector<std::string> FilesIn(const std::filesystem::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    names.push_back(entry.path().filename().string());
  }
  return names;
}

ClothMesh MeasuredLikeMesh() {
  ClothMesh mesh = ClothMesh::FromGrid(5, 4, 0.02, 0.025, Vector2d(0.01, -0.03));
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.01);
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    mesh.xyz.row(k) << mesh.uv(k, 0) + noise(rng), -mesh.uv(k, 1), 0.8 + noise(rng);
  }
  // A measured mesh has missing corners: invalid, NaN positions, not a grid intersection.
  mesh.valid(3) = 0;
  mesh.xyz.row(3).setConstant(std::numeric_limits<double>::quiet_NaN());
  mesh.ij.row(7) << -1, -1;
  return mesh;
}

TEST(H5Store, MeshRoundTripsExactlyWithNaNForInvalidVertices) {
  const auto path = TempDir() / "mesh.h5";
  const ClothMesh mesh = MeasuredLikeMesh();
  WriteMeshFile(path, mesh);
  const ClothMesh back = ReadMeshFile(path);
  EXPECT_EQ(MaxAbsDiff(back.uv, mesh.uv), 0.0);
  EXPECT_EQ(MaxAbsDiff(back.ij, mesh.ij), 0.0);
  EXPECT_EQ(MaxAbsDiff(back.triangles, mesh.triangles), 0.0);
  EXPECT_EQ(MaxAbsDiff(back.valid, mesh.valid), 0.0);
  ASSERT_EQ(back.xyz.rows(), mesh.xyz.rows());
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    if (mesh.valid(k)) {
      EXPECT_EQ((back.xyz.row(k) - mesh.xyz.row(k)).cwiseAbs().maxCoeff(), 0.0) << "vertex " << k;
    } else {
      EXPECT_TRUE(std::isnan(back.xyz(k, 0))) << "vertex " << k;
    }
  }
}

TEST(H5Store, MeshFileHasSchemaAttributesUnitsAndDesignLayout) {
  const auto path = TempDir() / "mesh.h5";
  WriteMeshFile(path, MeasuredLikeMesh());
  const H5File file = H5File::OpenRead(path);
  EXPECT_EQ(file.GetAttributeString("/", "format"), "drapelab");
  EXPECT_EQ(file.GetAttributeDouble("/", "version"), kSchemaVersion);
  std::map<std::string, H5Entry> by_path;
  for (const auto& e : file.List()) by_path[e.path] = e;
  ASSERT_TRUE(by_path.count("/mesh"));
  EXPECT_TRUE(by_path["/mesh"].is_group);
  const std::vector<std::tuple<std::string, std::vector<uint64_t>, std::string, std::string>>
      expected = {{"/mesh/uv", {20, 2}, "float64", "m"},
                  {"/mesh/xyz", {20, 3}, "float64", "m"},
                  {"/mesh/valid", {20}, "uint8", "1"},
                  {"/mesh/ij", {20, 2}, "int32", "1"},
                  {"/mesh/triangles", {24, 3}, "int32", "1"}};
  for (const auto& [p, shape, dtype, units] : expected) {
    ASSERT_TRUE(by_path.count(p)) << p;
    EXPECT_FALSE(by_path[p].is_group) << p;
    EXPECT_EQ(by_path[p].shape, shape) << p;
    EXPECT_EQ(by_path[p].dtype, dtype) << p;
    EXPECT_EQ(by_path[p].units, units) << p;
  }
  // Depth first and sorted by name.
  std::vector<std::string> order;
  for (const auto& e : file.List()) order.push_back(e.path);
  EXPECT_EQ(order, (std::vector<std::string>{"/", "/mesh", "/mesh/ij", "/mesh/triangles",
                                             "/mesh/uv", "/mesh/valid", "/mesh/xyz"}));
}

TEST(H5Store, ImagesOfEverySupportedTypeRoundTripAndAreChunkedCompressed) {
  const auto dir = TempDir();
  const auto path = dir / "images.h5";
  std::mt19937 rng(3);
  std::vector<std::pair<std::string, cv::Mat>> images;
  for (int type : {CV_8UC1, CV_8UC3, CV_32FC1, CV_32FC3, CV_64FC1}) {
    cv::Mat image(37, 53, type);
    cv::randu(image, 0, 200);
    images.emplace_back("/images/type" + std::to_string(type), image);
  }
  images[2].second.at<float>(5, 6) = std::numeric_limits<float>::quiet_NaN();
  {
    H5File file = H5File::Create(path);
    for (const auto& [p, image] : images) file.WriteImage(p, image, "px");
    // A non-continuous view (region of interest) is written as its own pixels.
    file.WriteImage("/images/roi", images[1].second(cv::Rect(3, 4, 10, 7)), "1");
    file.Commit();
  }
  const H5File file = H5File::OpenRead(path);
  for (const auto& [p, image] : images) {
    const cv::Mat back = file.ReadImage(p);
    ASSERT_EQ(back.type(), image.type()) << p;
    ASSERT_EQ(back.size(), image.size()) << p;
    cv::Mat a = image.reshape(1), b = back.reshape(1);
    a.setTo(0, a != a);  // NaN == NaN for this comparison
    b.setTo(0, b != b);
    EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0) << p;
  }
  EXPECT_TRUE(std::isnan(file.ReadImage(images[2].first).at<float>(5, 6)));
  const cv::Mat roi = file.ReadImage("/images/roi");
  EXPECT_EQ(cv::norm(roi, images[1].second(cv::Rect(3, 4, 10, 7)), cv::NORM_INF), 0.0);
  for (const auto& e : file.List()) {
    if (e.path == "/images/type" + std::to_string(CV_8UC3)) {
      EXPECT_EQ(e.shape, (std::vector<uint64_t>{37, 53, 3}));
      EXPECT_EQ(e.units, "px");
    }
  }
}

TEST(H5Store, CompressionShrinksASmoothImage) {
  const auto path = TempDir() / "smooth.h5";
  cv::Mat depth(480, 640, CV_32FC1);
  for (int r = 0; r < depth.rows; ++r) {
    for (int c = 0; c < depth.cols; ++c) depth.at<float>(r, c) = 1.0f + 0.001f * (r / 10);
  }
  H5File file = H5File::Create(path);
  file.WriteImage("/depth", depth, "m");
  file.Commit();
  const auto raw_bytes = depth.total() * depth.elemSize();
  EXPECT_LT(std::filesystem::file_size(path), raw_bytes / 10);
}

TEST(H5Store, AttributesOfEveryKindRoundTrip) {
  const auto path = TempDir() / "attrs.h5";
  {
    H5File file = H5File::Create(path);
    file.WriteMatrix("/a/b/data", MatrixXdRow(MatrixXdRow::Constant(2, 3, 1.5)), "N/m");
    file.SetAttribute("/a", "name", std::string("warp ✓"));
    file.SetAttribute("/a/b/data", "pitch_m", 0.02);
    file.SetAttribute("/a/b/data", "count", int64_t{-42});
    file.SetAttribute("/", "origin_m", std::vector<double>{0.1, -0.2, 3.0});
    file.SetAttribute("/a", "name", std::string("replaced"));  // overwrite
    file.Commit();
  }
  const H5File file = H5File::OpenRead(path);
  EXPECT_EQ(file.GetAttributeString("/a", "name"), "replaced");
  EXPECT_EQ(file.GetAttributeDouble("/a/b/data", "pitch_m"), 0.02);
  EXPECT_EQ(file.GetAttributeDouble("/a/b/data", "count"), -42.0);
  EXPECT_EQ(file.GetAttributeString("/a/b/data", "units"), "N/m");
  EXPECT_EQ(file.GetAttributeDoubles("/", "origin_m"), (std::vector<double>{0.1, -0.2, 3.0}));
  EXPECT_TRUE(file.HasAttribute("/a/b/data", "count"));
  EXPECT_FALSE(file.HasAttribute("/a/b/data", "nothing"));
  EXPECT_FALSE(file.HasAttribute("/missing", "count"));
  EXPECT_THAT(InputErrorMessage([&] { file.GetAttributeDouble("/a", "nothing"); }),
              HasSubstr("attribute 'nothing' not found on '/a'"));
  EXPECT_THAT(InputErrorMessage([&] { file.GetAttributeDouble("/a", "name"); }),
              HasSubstr("expected a number"));
  EXPECT_THAT(InputErrorMessage([&] { file.GetAttributeString("/a/b/data", "pitch_m"); }),
              HasSubstr("expected a string"));
  EXPECT_TRUE(file.Exists("/a/b"));
  EXPECT_TRUE(file.Exists("a/b/data"));
  EXPECT_FALSE(file.Exists("/a/c/data"));
}

TEST(H5Store, MatricesAndVectorsRoundTripWithShapeChecks) {
  const auto path = TempDir() / "m.h5";
  MatrixXdRow d(3, 2);
  d << 1, 2, 3, 4, 5, 6.25;
  MatrixXiRow i(2, 3);
  i << -1, 0, 1, 2147483647, -2147483647 - 1, 7;
  MatrixXu8Row u(1, 4);
  u << 0, 1, 254, 255;
  Eigen::VectorXd v(3);
  v << 0.5, -0.5, 1e-300;
  {
    H5File file = H5File::Create(path);
    file.WriteMatrix("/d", d, "m");
    file.WriteMatrixF32("/f", d, "m");
    file.WriteMatrix("/i", i, "1");
    file.WriteMatrix("/u", u, "1");
    file.WriteVector("/v", v, "s");
    file.WriteMatrix("/empty", MatrixXiRow(0, 3), "1");
    file.Commit();
  }
  const H5File file = H5File::OpenRead(path);
  EXPECT_EQ(MaxAbsDiff(file.ReadMatrixD("/d", 2), d), 0.0);
  EXPECT_EQ(MaxAbsDiff(file.ReadMatrixD("/f"), d), 0.0);  // exactly representable in float32
  EXPECT_EQ(MaxAbsDiff(file.ReadMatrixI("/i", 3), i), 0.0);
  EXPECT_EQ(MaxAbsDiff(file.ReadMatrixU8("/u"), u), 0.0);
  EXPECT_EQ(MaxAbsDiff(file.ReadMatrixD("/v", 1), MatrixXdRow(v)), 0.0);
  EXPECT_EQ(file.ReadMatrixI("/empty", 3).rows(), 0);
  EXPECT_EQ(MaxAbsDiff(file.ReadMatrixI("/u"), u.cast<int32_t>()), 0.0);  // converts integer types
  EXPECT_THAT(InputErrorMessage([&] { file.ReadMatrixD("/d", 3); }),
              HasSubstr("'/d' has shape (3, 2), expected 3 columns"));
  EXPECT_THAT(InputErrorMessage([&] { file.ReadMatrixI("/d"); }),
              HasSubstr("element 5 = 6.25 is not an integer"));
  EXPECT_THAT(InputErrorMessage([&] { file.ReadMatrixU8("/i"); }),
              HasSubstr("is not an integer in the range of uint8"));
  EXPECT_THAT(InputErrorMessage([&] { file.ReadMatrixD("/nothing"); }),
              HasSubstr(path.string() + ": dataset '/nothing' not found"));
}

TEST(H5Store, AnyEigenMatrixOrExpressionIsWrittenWithItsScalarType) {
  const auto path = TempDir() / "eigen.h5";
  MatrixX3d xyz(2, 3);
  xyz << 1, 2, 3, 4, 5, 6;
  MatrixX2i ij(2, 2);
  ij << -1, 0, 7, 8;
  Eigen::MatrixXf f = Eigen::MatrixXf::Constant(2, 2, 0.5f);  // column-major
  {
    H5File file = H5File::Create(path);
    file.WriteMatrix("/xyz", xyz, "m");
    file.WriteMatrix("/twice", 2.0 * xyz, "m");
    file.WriteMatrix("/ij", ij, "1");
    file.WriteMatrix("/f", f, "1");
    file.WriteMatrix("/u8", VectorXu8::Constant(3, 9), "1");
    file.Commit();
  }
  const H5File file = H5File::OpenRead(path);
  EXPECT_EQ(MaxAbsDiff(file.ReadMatrixD("/xyz", 3), xyz), 0.0);
  EXPECT_EQ(MaxAbsDiff(file.ReadMatrixD("/twice", 3), 2.0 * xyz), 0.0);
  EXPECT_EQ(MaxAbsDiff(file.ReadMatrixI("/ij", 2), ij), 0.0);
  EXPECT_EQ(MaxAbsDiff(file.ReadMatrixU8("/u8", 1), VectorXu8::Constant(3, 9)), 0.0);
  std::map<std::string, std::string> dtypes;
  for (const auto& e : file.List()) dtypes[e.path] = e.dtype;
  EXPECT_EQ(dtypes["/xyz"], "float64");
  EXPECT_EQ(dtypes["/f"], "float32");
  EXPECT_EQ(dtypes["/ij"], "int32");
  EXPECT_EQ(dtypes["/u8"], "uint8");
}

TEST(H5Store, CaptureRoundTripsWithColorStoredAsRgb) {
  const auto path = TempDir() / "cap.h5";
  capture::Capture cap;
  cap.color = cv::Mat(24, 32, CV_8UC3, cv::Scalar(10, 20, 30));  // B=10, G=20, R=30
  cap.color.at<cv::Vec3b>(2, 3) = cv::Vec3b(1, 2, 3);
  cap.depth = cv::Mat(24, 32, CV_32FC1, cv::Scalar(0.75));
  cap.depth.at<float>(0, 0) = std::numeric_limits<float>::quiet_NaN();
  cap.mask = cv::Mat(24, 32, CV_8UC1, cv::Scalar(1));
  cap.points = cv::Mat(24, 32, CV_32FC3, cv::Scalar(0.1, -0.2, 0.75));
  {
    H5File file = H5File::Create(path);
    WriteCapture(file, cap);
    file.Commit();
  }
  const H5File file = H5File::OpenRead(path);
  // On disk the channel order is RGB (DESIGN.md cap.h5) ...
  const cv::Mat rgb = file.ReadImage("/capture/color");
  EXPECT_EQ(rgb.at<cv::Vec3b>(0, 0), cv::Vec3b(30, 20, 10));
  EXPECT_EQ(rgb.at<cv::Vec3b>(2, 3), cv::Vec3b(3, 2, 1));
  EXPECT_EQ(file.GetAttributeString("/capture/depth", "units"), "m");
  EXPECT_EQ(file.GetAttributeString("/capture/points", "units"), "m");
  EXPECT_FALSE(file.Exists("/capture/disparity"));
  // ... and in memory BGR again.
  const capture::Capture back = ReadCapture(file);
  EXPECT_EQ(cv::norm(back.color, cap.color, cv::NORM_INF), 0.0);
  EXPECT_TRUE(std::isnan(back.depth.at<float>(0, 0)));
  EXPECT_EQ(back.depth.at<float>(5, 5), 0.75f);
  EXPECT_EQ(cv::norm(back.mask, cap.mask, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(back.points, cap.points, cv::NORM_INF), 0.0);
  EXPECT_TRUE(back.disparity.empty());
}

// A chunk larger than its dataset (one flipped bit in the layout message of a real cap.h5 made
// /capture/color's chunk rows 8277 for 768 rows) is refused, naming the dataset: H5Dread used to
// write past the image's buffer and crash inside libhdf5.
TEST(H5Store, AChunkLargerThanItsDatasetIsRefusedNotRead) {
  const auto path = TempDir() / "cap.h5";
  capture::Capture cap;
  cap.color = cv::Mat(100, 80, CV_8UC3, cv::Scalar(10, 20, 30));
  {
    H5File file = H5File::Create(path);
    WriteCapture(file, cap);
    file.Commit();
  }
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  // The chunked layout message ends with the chunk's dimensions and the element size, each a
  // little-endian uint32: (rows, 80, 3, 1) for the colour image.
  auto u32 = [&](size_t at) {
    uint32_t v = 0;
    for (int k = 3; k >= 0; --k) v = (v << 8) | static_cast<uint8_t>(bytes[at + k]);
    return v;
  };
  std::vector<size_t> found;
  for (size_t at = 0; at + 16 <= bytes.size(); ++at)
    if (u32(at + 4) == 80 && u32(at + 8) == 3 && u32(at + 12) == 1 && u32(at) >= 1 &&
        u32(at) <= 100)
      found.push_back(at);
  ASSERT_EQ(found.size(), 1u) << "the colour image's chunk dimensions were not found once";
  bytes[found[0] + 1] = static_cast<char>(bytes[found[0] + 1] | 0x20);  // rows + 8192
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out << bytes;
  }
  const H5File file = H5File::OpenRead(path);
  const std::string message = InputErrorMessage([&] { file.ReadImage("/capture/color"); });
  EXPECT_THAT(message, HasSubstr("/capture/color"));
  EXPECT_THAT(message, HasSubstr("but chunks"));
}

TEST(H5Store, CaptureWithMismatchedImagesIsRejectedAndLeavesNoFile) {
  const auto dir = TempDir();
  capture::Capture cap;
  cap.color = cv::Mat(24, 32, CV_8UC3, cv::Scalar(0));
  cap.depth = cv::Mat(24, 31, CV_32FC1, cv::Scalar(1));
  EXPECT_THAT(InputErrorMessage([&] {
                H5File file = H5File::Create(dir / "cap.h5");
                WriteCapture(file, cap);
                file.Commit();
              }),
              HasSubstr("capture depth is 31×24 but the other images are 32×24"));
  cap.depth = cv::Mat(24, 32, CV_64FC1, cv::Scalar(1));
  EXPECT_THAT(InputErrorMessage([&] {
                H5File file = H5File::Create(dir / "cap.h5");
                WriteCapture(file, cap);
              }),
              HasSubstr("capture depth must be CV_32FC1"));
  EXPECT_TRUE(FilesIn(dir).empty());
}

TEST(H5Store, CreateWithoutCommitLeavesNothingBehind) {
  const auto dir = TempDir();
  {
    H5File file = H5File::Create(dir / "out.h5");
    file.WriteMatrix("/x", MatrixXdRow(MatrixXdRow::Ones(2, 2)), "m");
    EXPECT_FALSE(std::filesystem::exists(dir / "out.h5"));  // only the temporary exists
    EXPECT_EQ(FilesIn(dir).size(), 1u);
  }
  EXPECT_TRUE(FilesIn(dir).empty());
  // An exception in the middle of writing is the same case.
  EXPECT_THROW(
      {
        H5File file = H5File::Create(dir / "out.h5");
        WriteMesh(file, ClothMesh::FromGrid(3, 3, 0.01, 0.01));
        throw InputError("simulated failure while writing");
      },
      InputError);
  EXPECT_TRUE(FilesIn(dir).empty());
}

TEST(H5Store, CommitReplacesAnExistingFileAtomically) {
  const auto path = TempDir() / "mesh.h5";
  WriteMeshFile(path, ClothMesh::FromGrid(3, 3, 0.01, 0.01));
  {
    H5File file = H5File::Create(path);
    WriteMesh(file, ClothMesh::FromGrid(4, 2, 0.01, 0.01));
    // Until Commit, readers still see the old, complete file.
    EXPECT_EQ(ReadMeshFile(path).num_vertices(), 9);
    file.Commit();
  }
  EXPECT_EQ(ReadMeshFile(path).num_vertices(), 8);
}

TEST(H5Store, MovedFileKeepsWorking) {
  const auto path = TempDir() / "moved.h5";
  H5File a = H5File::Create(path);
  H5File b = std::move(a);
  b.WriteMatrix("/x", MatrixXdRow(MatrixXdRow::Ones(1, 1)), "1");
  b.Commit();
  EXPECT_EQ(H5File::OpenRead(path).ReadMatrixD("/x")(0, 0), 1.0);
}

TEST(H5Store, MissingFileIsAnInputErrorNamingIt) {
  const auto path = TempDir() / "missing.h5";
  EXPECT_THAT(InputErrorMessage([&] { H5File::OpenRead(path); }),
              HasSubstr(path.string() + ": HDF5 file not found"));
}

TEST(H5Store, RandomBytesAreNotAnHdf5File) {
  const auto path = TempDir() / "random.h5";
  std::mt19937 rng(1);
  std::ofstream out(path, std::ios::binary);
  for (int k = 0; k < 4096; ++k) out.put(static_cast<char>(rng()));
  out.close();
  const std::string message = InputErrorMessage([&] { H5File::OpenRead(path); });
  EXPECT_THAT(message, HasSubstr(path.string() + ": not an HDF5 file"));
  EXPECT_EQ(message.find('\n'), std::string::npos);
}

TEST(H5Store, TruncatedFileIsAnInputErrorNamingIt) {
  const auto dir = TempDir();
  const auto good = dir / "good.h5";
  ClothMesh mesh = ClothMesh::FromRectangle(0.3, 0.3, 0.01);
  WriteMeshFile(good, mesh);
  const auto size = std::filesystem::file_size(good);
  // Cut at several places: inside the data, inside the metadata, just after the superblock.
  for (double fraction : {0.9, 0.5, 0.1}) {
    const auto cut = dir / ("cut" + std::to_string(static_cast<int>(fraction * 100)) + ".h5");
    std::filesystem::copy_file(good, cut);
    std::filesystem::resize_file(cut, static_cast<uintmax_t>(fraction * size));
    const std::string message = InputErrorMessage([&] { ReadMeshFile(cut); });
    EXPECT_THAT(message, HasSubstr(cut.string() + ": ")) << fraction;
    EXPECT_THAT(message, ::testing::AnyOf(HasSubstr("truncated"), HasSubstr("corrupt")))
        << fraction << ": " << message;
  }
}

TEST(H5Store, NonDrapelabFileIsRejectedUnlessAllowed) {
  const auto path = TempDir() / "plain.h5";
  {
    H5File file = H5File::Create(path);
    file.WriteMatrix("/x", MatrixXdRow(MatrixXdRow::Ones(1, 1)), "1");
    file.SetAttribute("/", "format", std::string("something-else"));
    file.Commit();
  }
  EXPECT_THAT(InputErrorMessage([&] { H5File::OpenRead(path); }),
              HasSubstr("not a drapelab file (root attribute 'format' is 'something-else'"));
  EXPECT_NO_THROW(H5File::OpenRead(path, /*require_drapelab_format=*/false));
}

TEST(H5Store, NewerSchemaVersionIsRejected) {
  const auto path = TempDir() / "future.h5";
  {
    H5File file = H5File::Create(path);
    file.SetAttribute("/", "version", static_cast<int64_t>(kSchemaVersion + 1));
    file.Commit();
  }
  EXPECT_THAT(
      InputErrorMessage([&] { H5File::OpenRead(path); }),
      HasSubstr("schema version " + std::to_string(kSchemaVersion + 1) + " is not supported"));
}

// Writes a mesh group by hand with one defect.
void WriteRawMesh(const std::filesystem::path& path, const ClothMesh& mesh) {
  H5File file = H5File::Create(path);
  file.WriteMatrix("/mesh/uv", MatrixXdRow(mesh.uv), "m");
  file.WriteMatrix("/mesh/xyz", MatrixXdRow(mesh.xyz), "m");
  file.WriteVector("/mesh/valid", mesh.valid, "1");
  file.WriteMatrix("/mesh/ij", MatrixXiRow(mesh.ij), "1");
  file.WriteMatrix("/mesh/triangles", MatrixXiRow(mesh.triangles), "1");
  file.Commit();
}

TEST(H5Store, InvalidMeshesAreInputErrorsNamingFileAndProblem) {
  const auto dir = TempDir();
  const ClothMesh good = ClothMesh::FromGrid(3, 3, 0.01, 0.01);
  {
    ClothMesh m = good;
    m.uv.row(4) = m.uv.row(0);      // collapses triangles around the centre vertex
    m.triangles.row(0) << 0, 1, 2;  // 0,1,2 are collinear: zero rest area
    WriteRawMesh(dir / "zero_area.h5", m);
    EXPECT_THAT(InputErrorMessage([&] { ReadMeshFile(dir / "zero_area.h5"); }),
                ::testing::AllOf(HasSubstr((dir / "zero_area.h5").string() + ": /mesh"),
                                 HasSubstr("zero rest area")));
  }
  {
    ClothMesh m = good;
    m.xyz(2, 1) = std::numeric_limits<double>::quiet_NaN();  // valid vertex with NaN
    WriteRawMesh(dir / "nan.h5", m);
    EXPECT_THAT(InputErrorMessage([&] { ReadMeshFile(dir / "nan.h5"); }),
                HasSubstr("vertex 2 is marked valid but has non-finite xyz"));
  }
  {
    ClothMesh m = good;
    m.triangles(3, 2) = 9;
    WriteRawMesh(dir / "index.h5", m);
    EXPECT_THAT(InputErrorMessage([&] { ReadMeshFile(dir / "index.h5"); }),
                HasSubstr("triangle 3 refers to vertex 9, outside 0..8"));
  }
  {
    H5File file = H5File::Create(dir / "rows.h5");
    file.WriteMatrix("/mesh/uv", MatrixXdRow(good.uv), "m");
    file.WriteMatrix("/mesh/xyz", MatrixXdRow(good.xyz.topRows(5)), "m");
    file.WriteMatrix("/mesh/triangles", MatrixXiRow(good.triangles), "1");
    file.Commit();
    EXPECT_THAT(InputErrorMessage([&] { ReadMeshFile(dir / "rows.h5"); }),
                HasSubstr("'/mesh/xyz' has 5 rows but '/mesh/uv' has 9"));
  }
  EXPECT_THAT(InputErrorMessage([&] { ReadMesh(H5File::OpenRead(dir / "nan.h5"), "/other"); }),
              HasSubstr("mesh group '/other' not found"));
}

// A file the disk cannot hold (a limit on the file's size here, as a full disk would): the
// command says so, exits 2 and leaves nothing behind. HDF5's own exit handler used to flush the
// file whose close had failed once more and crash (a segfault after the message, exit 139).
TEST(H5Store, AWriteTheDiskCannotHoldIsAnErrorNotACrash) {
  const std::filesystem::path dir = drapelab::testing::TempDir();
  const std::filesystem::path out = dir / "result.h5";
  const std::filesystem::path scene =
      drapelab::testing::SourceDir() / "datasets" / "experiments" / "cantilever.json";
  // 20 blocks of 512 bytes: the result file is about 19 kB. SIGXFSZ ignored, so that the write
  // fails with EFBIG instead of killing the process.
  const auto r = drapelab::testing::RunShell(
      "trap '' XFSZ; ulimit -f 20; " +
      drapelab::testing::ShellQuote(drapelab::testing::Executable()) + " simulate --scene " +
      drapelab::testing::ShellQuote(scene) + " --out " + drapelab::testing::ShellQuote(out));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("result.h5"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(out));
  for (const auto& e : std::filesystem::directory_iterator(dir))
    ADD_FAILURE() << "left behind: " << e.path();
}

}  // namespace
}  // namespace drapelab::datasets
