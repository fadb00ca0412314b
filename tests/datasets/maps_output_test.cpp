// drapelab maps end to end: a mesh with a known deformation → files with the known numbers.
#include "datasets/maps_output.h"

#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "capture/calibration_io.h"
#include "core/error.h"
#include "datasets/figures.h"
#include "datasets/h5_store.h"
#include "testing/test_utils.h"

namespace drapelab::datasets {
namespace {

namespace fs = std::filesystem;

/// 31×27 sheet at 10 mm: stretched 5% along u, wrapped on a cylinder of radius 0.25 m along v.
ClothMesh KnownMesh() {
  ClothMesh mesh = ClothMesh::FromGrid(31, 27, 0.01, 0.01);
  const double radius_m = 0.25;
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    const double a = mesh.uv(k, 1) / radius_m;
    mesh.xyz.row(k) << 1.05 * mesh.uv(k, 0), radius_m * std::sin(a),
        0.5 + radius_m * (1 - std::cos(a));
  }
  return mesh;
}

std::map<std::string, std::vector<std::string>> ReadStats(const fs::path& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "quantity,unit,mean,std,min,p05,p50,p95,max");
  std::map<std::string, std::vector<std::string>> rows;
  while (std::getline(in, line)) {
    std::stringstream s(line);
    std::vector<std::string> cells;
    std::string cell;
    while (std::getline(s, cell, ',')) cells.push_back(cell);
    rows[cells.at(0)] = cells;
  }
  return rows;
}

TEST(MapsCommand, WritesPicturesPlyStatsAndH5WithTheKnownNumbers) {
  const fs::path dir = testing::TempDir();
  WriteMeshFile(dir / "mesh.h5", KnownMesh());
  {
    std::ofstream m(dir / "material.json");
    m << R"({"material": {"density_kg_m2": 0.2, "stretch_u_N_m": 1000, "bend_v_Nm": 2e-5}})";
  }
  const auto r = testing::RunDrapelab("maps --mesh '" + (dir / "mesh.h5").string() + "' --out '" +
                                      (dir / "maps").string() + "' --material '" +
                                      (dir / "material.json").string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* name : {"strain_u_pct_uv.png", "shear_deg_uv.png", "curvature_v_1_m_uv.png",
                           "bend_energy_J_m2_uv.png", "maps.ply", "stats.csv", "maps.h5"}) {
    EXPECT_TRUE(fs::exists(dir / "maps" / name)) << name;
  }
  const auto stats = ReadStats(dir / "maps" / "stats.csv");
  ASSERT_TRUE(stats.count("strain_u_pct"));
  EXPECT_NEAR(std::stod(stats.at("strain_u_pct")[6]), 5.0, 0.05);  // p50
  EXPECT_NEAR(std::stod(stats.at("shear_deg")[6]), 0.0, 0.01);
  EXPECT_NEAR(std::abs(std::stod(stats.at("curvature_v_1_m")[6])), 4.0, 0.08);
  EXPECT_NEAR(std::stod(stats.at("curvature_u_1_m")[6]), 0.0, 1e-3);
  ASSERT_TRUE(stats.count("bend_energy_J_m2"));
  EXPECT_NEAR(std::stod(stats.at("bend_energy_J_m2")[6]), 0.5 * 2e-5 * 16.0,
              0.02 * 0.5 * 2e-5 * 16.0);

  const H5File h5 = H5File::OpenRead(dir / "maps" / "maps.h5");
  const auto strain = h5.ReadMatrixD("/maps/strain_u_pct");
  EXPECT_EQ(strain.rows(), KnownMesh().num_triangles());
  EXPECT_EQ(ReadMesh(h5).num_vertices(), 31 * 27);
}

TEST(MapsCommand, RejectsBadInputWithExitTwoAndWritesNothing) {
  const fs::path dir = testing::TempDir();
  // Missing mesh.
  auto r = testing::RunDrapelab("maps --mesh '" + (dir / "missing.h5").string() + "' --out '" +
                                (dir / "out").string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("missing.h5"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "out" / "stats.csv"));
  // Unknown material key.
  WriteMeshFile(dir / "mesh.h5", KnownMesh());
  {
    std::ofstream m(dir / "material.json");
    m << R"({"bend_u": 1e-5})";
  }
  r = testing::RunDrapelab("maps --mesh '" + (dir / "mesh.h5").string() + "' --out '" +
                           (dir / "out").string() + "' --material '" +
                           (dir / "material.json").string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("bend_u"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "out" / "stats.csv"));
}

// An output folder that is one of the inputs is refused, naming both options.
TEST(MapsCommand, AnOutputFolderThatIsAnInputIsRefused) {
  const fs::path dir = testing::TempDir();
  WriteMeshFile(dir / "mesh.h5", KnownMesh());
  std::ofstream(dir / "material.json") << R"({"material": {"bend_v_Nm": 2e-5}})";
  const auto mesh_size = fs::file_size(dir / "mesh.h5");
  const std::string mesh = " --mesh '" + (dir / "mesh.h5").string() + "'";
  auto r = testing::RunDrapelab("maps" + mesh + " --out '" + (dir / "mesh.h5").string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("the --out output folder is the same path as the --mesh input"),
            std::string::npos)
      << r.output;
  r = testing::RunDrapelab("maps" + mesh + " --material '" + (dir / "material.json").string() +
                           "' --out '" + (dir / "material.json").string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("the --out output folder is the same path as the --material input"),
            std::string::npos)
      << r.output;
  EXPECT_EQ(fs::file_size(dir / "mesh.h5"), mesh_size);
  EXPECT_TRUE(fs::is_regular_file(dir / "material.json"));
}

// On a full disk (here: a file size limit of 0, with SIGXFSZ ignored, so that every write fails
// as on a full disk) maps exited 2 and left the empty --out folder it had created, and the
// folders above it it had created.
TEST(MapsCommand, AFailedWriteLeavesNoFolderItCreated) {
  const fs::path dir = testing::TempDir();
  WriteMeshFile(dir / "mesh.h5", KnownMesh());
  const std::string full_disk = "trap '' XFSZ; ulimit -f 0; ";
  const std::string maps =
      testing::ShellQuote(testing::Executable()) + " maps --mesh '" + (dir / "mesh.h5").string();
  auto r =
      testing::RunShell(full_disk + maps + "' --out '" + (dir / "new" / "maps").string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_FALSE(fs::exists(dir / "new")) << r.output;
  // A folder that was there stays, with what it holds.
  fs::create_directory(dir / "kept");
  r = testing::RunShell(full_disk + maps + "' --out '" + (dir / "kept").string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(fs::is_directory(dir / "kept"));
  EXPECT_TRUE(fs::is_empty(dir / "kept"));
  fs::create_directory(dir / "holds");
  std::ofstream(dir / "holds" / "notes.txt") << "";  // (an empty file: the limit allows it)
  r = testing::RunShell(full_disk + maps + "' --out '" + (dir / "holds" / "maps").string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_FALSE(fs::exists(dir / "holds" / "maps"));
  EXPECT_TRUE(fs::exists(dir / "holds" / "notes.txt"));
}

TEST(MapsCommand, MeshWithNoValidTriangleFailsWithExitOne) {
  const fs::path dir = testing::TempDir();
  ClothMesh mesh = KnownMesh();
  for (int k = 0; k < mesh.num_vertices(); k += 2) mesh.valid(k) = 0;  // every triangle loses one
  WriteMeshFile(dir / "mesh.h5", mesh);
  const auto r = testing::RunDrapelab("maps --mesh '" + (dir / "mesh.h5").string() + "' --out '" +
                                      (dir / "out").string() + "'");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("no triangle"), std::string::npos) << r.output;
}

// A mesh whose measured corners all sit at one point used to be mapped as −100 % strain and 90°
// shear everywhere, exit 0; one with a few collapsed triangles left them in the statistics.
TEST(MapsCommand, TrianglesWithNoAreaIn3DAreLeftOutOrFail) {
  const fs::path dir = testing::TempDir();
  ClothMesh mesh = KnownMesh();
  mesh.xyz.setZero();
  WriteMeshFile(dir / "flat.h5", mesh);
  auto r = testing::RunDrapelab("maps --mesh '" + (dir / "flat.h5").string() + "' --out '" +
                                (dir / "out").string() + "'");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("have no area in 3D"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "out" / "maps.h5"));
  // One vertex moved onto its neighbour collapses the triangles between them: warned, left out.
  mesh = KnownMesh();
  mesh.xyz.row(40) = mesh.xyz.row(41);
  WriteMeshFile(dir / "one.h5", mesh);
  r = testing::RunDrapelab("maps --mesh '" + (dir / "one.h5").string() + "' --out '" +
                           (dir / "out1").string() + "'");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("measured triangles have no area in 3D and are left out"),
            std::string::npos)
      << r.output;
}

/// A capture of a plane 1 m in front of a pinhole camera (fx 800, cx 319.5), with its points.
capture::Capture PlaneCapture(cv::Size size, const Eigen::Matrix3d& K) {
  capture::Capture cap;
  cap.color = cv::Mat(size, CV_8UC3, cv::Scalar(40, 40, 40));
  cap.depth = cv::Mat(size, CV_32FC1, cv::Scalar(1.0f));
  cap.mask = cv::Mat(size, CV_8UC1, cv::Scalar(1));
  cap.points = cv::Mat(size, CV_32FC3);
  for (int r = 0; r < size.height; ++r) {
    for (int c = 0; c < size.width; ++c) {
      const double z = 1.0;
      cap.points.at<cv::Vec3f>(r, c) =
          cv::Vec3f(static_cast<float>((c - K(0, 2)) / K(0, 0) * z),
                    static_cast<float>((r - K(1, 2)) / K(1, 1) * z), static_cast<float>(z));
    }
  }
  return cap;
}

TEST(Figures, IntrinsicsAreRecoveredFromAnOrganisedPointCloud) {
  Eigen::Matrix3d K;
  K << 800, 0, 319.5, 0, 790, 241.0, 0, 0, 1;
  const capture::Capture cap = PlaneCapture(cv::Size(640, 480), K);
  CameraIntrinsics camera;
  double rms_px = -1;
  ASSERT_TRUE(EstimateIntrinsicsFromPoints(cap.points, &camera, &rms_px));
  EXPECT_LT(rms_px, 0.01);  // float32 points
  EXPECT_NEAR(camera.K(0, 0), 800, 0.05);
  EXPECT_NEAR(camera.K(1, 1), 790, 0.05);
  EXPECT_NEAR(camera.K(0, 2), 319.5, 0.05);
  EXPECT_NEAR(camera.K(1, 2), 241.0, 0.05);
}

// A 640×480 capture of a plane (PlaneCapture) with f = 800 px, written to `path`; returns its K.
Eigen::Matrix3d WritePlaneCapture640(const fs::path& path) {
  Eigen::Matrix3d K;
  K << 800, 0, 319.5, 0, 800, 239.5, 0, 0, 1;
  H5File file = H5File::Create(path);
  WriteCapture(file, PlaneCapture(cv::Size(640, 480), K));
  file.Commit();
  return K;
}

TEST(MapsCommand, DrawsTheMapsOverTheCaptureImage) {
  const fs::path dir = testing::TempDir();
  WritePlaneCapture640(dir / "cap.h5");
  // A 0.3 × 0.26 m sheet 1 m in front of the camera, centred: it covers the middle of the image.
  ClothMesh mesh = KnownMesh();
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    mesh.xyz(k, 0) -= 0.15;
    mesh.xyz(k, 1) -= 0.13;
    mesh.xyz(k, 2) += 0.5;
  }
  WriteMeshFile(dir / "mesh.h5", mesh);
  const auto r =
      testing::RunDrapelab("maps --mesh '" + (dir / "mesh.h5").string() + "' --capture '" +
                           (dir / "cap.h5").string() + "' --out '" + (dir / "maps").string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const cv::Mat overlay = cv::imread((dir / "maps" / "strain_u_pct_image.png").string());
  ASSERT_FALSE(overlay.empty());
  // The image sits below a title strip of 44 px; its centre pixel is covered by the (uniform
  // 5% strain, the top of the diverging scale) map, a corner is still the grey capture.
  const cv::Vec3b centre = overlay.at<cv::Vec3b>(44 + 240, 320);
  const cv::Vec3b corner = overlay.at<cv::Vec3b>(44 + 5, 5);
  EXPECT_EQ(corner, cv::Vec3b(40, 40, 40));
  EXPECT_GT(centre[2], centre[0] + 40) << "expected a warm (red) colour, got " << centre;
}

// A calibration for another image size placed the mesh in the capture image with the wrong
// camera, and --calib without --capture was ignored; both exited 0.
TEST(MapsCommand, ACalibrationThatDoesNotFitTheCaptureIsRefused) {
  const fs::path dir = testing::TempDir();
  const Eigen::Matrix3d K = WritePlaneCapture640(dir / "cap.h5");
  WriteMeshFile(dir / "mesh.h5", KnownMesh());
  StereoCalibration calib;
  calib.image_width = 1024;
  calib.image_height = 768;
  calib.left.K = K;
  calib.right.K = K;
  calib.T = Vector3d(-0.1, 0, 0);
  capture::WriteCalibrationYaml(dir / "calib.yaml", calib);
  const std::string common = "maps --mesh '" + (dir / "mesh.h5").string() + "' --out '" +
                             (dir / "maps").string() + "' --calib '" +
                             (dir / "calib.yaml").string() + "'";
  auto r = testing::RunDrapelab(common + " --capture '" + (dir / "cap.h5").string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("calib.yaml: calibration is for 1024×768 images"), std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(dir / "maps"));
  r = testing::RunDrapelab(common);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("give --capture"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "maps"));
}

TEST(Figures, ColorScalesAreMonotoneAndSymmetric) {
  // Viridis gets brighter monotonically (a defining property of the map).
  double last = -1;
  for (int k = 0; k <= 20; ++k) {
    const cv::Vec3b c = Viridis(k / 20.0);
    const double luma = 0.114 * c[0] + 0.587 * c[1] + 0.299 * c[2];
    EXPECT_GT(luma, last) << k;
    last = luma;
  }
  Eigen::VectorXd v(4);
  v << -1, 3, std::nan(""), 2;
  const ColorScale s = AutoScale(v, ColorMapKind::kDiverging, "x", "1");
  EXPECT_DOUBLE_EQ(s.min, -s.max);
  EXPECT_EQ(s.Color(std::nan("")), cv::Vec3b(150, 150, 150));
}

TEST(MapsCommand, AQuantityThatCannotBeComputedIsRefusedNotWrittenAsNaN) {
  // One triangle has no interior edge, so no curvature: its statistics were NaN, exit 0.
  const fs::path dir = testing::TempDir();
  ClothMesh one = ClothMesh::FromGrid(2, 2, 0.01, 0.01);
  one.triangles.conservativeResize(1, 3);
  for (int k = 0; k < one.num_vertices(); ++k) one.xyz(k, 2) = 0.001 * k;
  WriteMeshFile(dir / "one.h5", one);
  auto r = testing::RunDrapelab("maps --mesh '" + (dir / "one.h5").string() + "' --out '" +
                                (dir / "out").string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("one.h5: curvature_u_1_m cannot be computed: the mesh has no interior "
                          "edge"),
            std::string::npos)
      << r.output;
  EXPECT_EQ(r.output.find("nan"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "out" / "stats.csv"));
  // Every triangle listed twice: refused when the mesh is read, naming the triangle.
  ClothMesh twice = KnownMesh();
  const int m = twice.num_triangles();
  twice.triangles.conservativeResize(2 * m, 3);
  twice.triangles.bottomRows(m) = KnownMesh().triangles;
  WriteMeshFile(dir / "twice.h5", twice);  // written as given; checked when read
  r = testing::RunDrapelab("maps --mesh '" + (dir / "twice.h5").string() + "' --out '" +
                           (dir / "out").string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("twice.h5"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("triangle " + std::to_string(m)), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("repeats triangle 0"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "out" / "stats.csv"));
  // The library: two measured triangles, but every hinge has an unmeasured vertex (4×2 grid,
  // vertices 1 and 6 missing: triangles (0, 5, 4) and (2, 3, 7) are left, sharing no edge).
  ClothMesh holes = ClothMesh::FromGrid(4, 2, 0.01, 0.01);
  for (int k = 0; k < holes.num_vertices(); ++k) holes.xyz(k, 2) = 0.001 * k * k;
  ASSERT_FALSE(sim::ComputeClothMaps(holes, std::nullopt).hinges.empty());
  for (int k : {1, 6}) {
    holes.valid[k] = 0;
    holes.xyz.row(k).setConstant(std::nan(""));
  }
  MapsOutputOptions options;
  options.source = "holes.h5";
  try {
    WriteMapsOutput(dir / "holes", holes, sim::ComputeClothMaps(holes, std::nullopt), options);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("holes.h5: curvature_u_1_m cannot be computed: none of "
                                         "its"),
              std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(dir / "holes" / "stats.csv"));
}

}  // namespace
}  // namespace drapelab::datasets
