#include "core/mesh_io.h"

#include <cmath>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/error.h"
#include "testing/test_utils.h"

namespace drapelab {
namespace {

using drapelab::testing::MaxAbsDiff;
using drapelab::testing::TempDir;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

using drapelab::testing::InputErrorMessage;

void WriteText(const std::filesystem::path& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

std::string ReadText(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

int CountFiles(const std::filesystem::path& dir) {
  int n = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir)) ++n;
  return n;
}

// A measured-looking mesh: noisy positions, two invalid vertices, one non-intersection.
ClothMesh TestMesh() {
  ClothMesh mesh = ClothMesh::FromGrid(6, 5, 0.02, 0.025, Vector2d(0.013, -0.04));
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, 0.003);
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    mesh.xyz.row(k) << 0.1 + mesh.uv(k, 0) + noise(rng), 0.3 - mesh.uv(k, 1) + noise(rng),
        0.9 + noise(rng);
  }
  for (int k : {4, 17}) {
    mesh.valid(k) = 0;
    mesh.xyz.row(k).setConstant(kNaN);
  }
  mesh.ij.row(9) << -1, -1;
  return mesh;
}

MeshAttributes TestAttributes(const ClothMesh& mesh) {
  MeshAttributes a;
  const int n = mesh.num_vertices(), m = mesh.num_triangles();
  Eigen::VectorXd curvature(n), strain(m), shear(m);
  for (int k = 0; k < n; ++k) curvature[k] = 0.25 * k - 3.0;
  for (int t = 0; t < m; ++t) strain[t] = 0.1 * t, shear[t] = -1.5 + 0.01 * t;
  a.vertex_scalars = {{"curvature_u_1_m", curvature}};
  a.face_scalars = {{"strain_u_pct", strain}, {"shear_deg", shear}};
  a.vertex_colors.resize(n, 3);
  a.face_colors.resize(m, 3);
  for (int k = 0; k < n; ++k) a.vertex_colors.row(k) << k % 256, (7 * k) % 256, 255;
  for (int t = 0; t < m; ++t) a.face_colors.row(t) << 0, t % 256, (3 * t) % 256;
  return a;
}

void ExpectSameMesh(const ClothMesh& back, const ClothMesh& mesh, double uv_tolerance,
                    bool expect_ij) {
  ASSERT_EQ(back.num_vertices(), mesh.num_vertices());
  EXPECT_LE(MaxAbsDiff(back.uv, mesh.uv), uv_tolerance);
  EXPECT_EQ(MaxAbsDiff(back.triangles, mesh.triangles), 0.0);
  EXPECT_EQ(MaxAbsDiff(back.valid, mesh.valid), 0.0);
  if (expect_ij) {
    EXPECT_EQ(MaxAbsDiff(back.ij, mesh.ij), 0.0);
  }
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    if (mesh.valid(k)) {
      EXPECT_EQ((back.xyz.row(k) - mesh.xyz.row(k)).cwiseAbs().maxCoeff(), 0.0) << "vertex " << k;
    } else {
      EXPECT_TRUE(back.xyz.row(k).array().isNaN().all()) << "vertex " << k;
    }
  }
}

class PlyRoundTrip : public ::testing::TestWithParam<PlyFormat> {};

TEST_P(PlyRoundTrip, MeshAttributesColoursAndInvalidVerticesSurvive) {
  const auto path = TempDir() / "mesh.ply";
  const ClothMesh mesh = TestMesh();
  const MeshAttributes attributes = TestAttributes(mesh);
  MeshWriteOptions options;
  options.ply_format = GetParam();
  WritePly(path, mesh, attributes, options);
  MeshAttributes back_attributes;
  const ClothMesh back = ReadPly(path, &back_attributes);
  // Positions and uv are doubles in the file: exact.
  ExpectSameMesh(back, mesh, 0.0, /*expect_ij=*/true);
  // Scalars are float properties: exact to float precision.
  ASSERT_EQ(back_attributes.vertex_scalars.size(), 1u);
  EXPECT_EQ(back_attributes.vertex_scalars[0].first, "curvature_u_1_m");
  EXPECT_EQ(MaxAbsDiff(back_attributes.vertex_scalars[0].second,
                       attributes.vertex_scalars[0].second.cast<float>().cast<double>()),
            0.0);
  const Eigen::VectorXd* strain = back_attributes.FindFaceScalar("strain_u_pct");
  const Eigen::VectorXd* shear = back_attributes.FindFaceScalar("shear_deg");
  ASSERT_TRUE(strain && shear);
  EXPECT_EQ(MaxAbsDiff(*strain, attributes.face_scalars[0].second.cast<float>().cast<double>()),
            0.0);
  EXPECT_EQ(MaxAbsDiff(*shear, attributes.face_scalars[1].second.cast<float>().cast<double>()),
            0.0);
  EXPECT_EQ(MaxAbsDiff(back_attributes.vertex_colors, attributes.vertex_colors), 0.0);
  EXPECT_EQ(MaxAbsDiff(back_attributes.face_colors, attributes.face_colors), 0.0);
  EXPECT_EQ(back_attributes.FindVertexScalar("s"), nullptr);  // texture coordinates are not extras
}

INSTANTIATE_TEST_SUITE_P(MeshIo, PlyRoundTrip,
                         ::testing::Values(PlyFormat::kAscii, PlyFormat::kBinaryLittleEndian),
                         [](const auto& info) {
                           return info.param == PlyFormat::kAscii ? "Ascii" : "Binary";
                         });

TEST(MeshIo, PlyHasViewerTextureCoordinatesAndMarksInvalidVertices) {
  const auto path = TempDir() / "mesh.ply";
  const ClothMesh mesh = TestMesh();
  MeshWriteOptions options;
  options.ply_format = PlyFormat::kAscii;
  WritePly(path, mesh, {}, options);
  const std::string text = ReadText(path);
  EXPECT_THAT(text, HasSubstr("format ascii 1.0\n"));
  EXPECT_THAT(text, HasSubstr("element vertex 30\nproperty double x\nproperty double y\n"
                              "property double z\nproperty float s\nproperty float t\n"));
  EXPECT_THAT(text, HasSubstr("element face 40\nproperty list uchar int vertex_indices\n"));
  // Parse the vertex lines independently of ReadPly: s,t span [0,1]; invalid vertices at 0 0 0.
  std::istringstream in(text.substr(text.find("end_header\n") + 11));
  double s_min = 1e9, s_max = -1e9, t_min = 1e9, t_max = -1e9;
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    double x, y, z, s, t, u, v;
    int valid, i, j;
    in >> x >> y >> z >> s >> t >> u >> v >> valid >> i >> j;
    ASSERT_TRUE(in.good()) << "vertex line " << k;
    s_min = std::min(s_min, s), s_max = std::max(s_max, s);
    t_min = std::min(t_min, t), t_max = std::max(t_max, t);
    EXPECT_EQ(valid, mesh.valid(k));
    if (!mesh.valid(k)) {
      EXPECT_EQ(std::abs(x) + std::abs(y) + std::abs(z), 0.0);
    }
    EXPECT_EQ(u, mesh.uv(k, 0));
  }
  EXPECT_EQ(s_min, 0.0);
  EXPECT_EQ(t_min, 0.0);
  EXPECT_FLOAT_EQ(s_max, 1.0);
  EXPECT_FLOAT_EQ(t_max, 1.0);
}

TEST(MeshIo, SkippingFacesWithInvalidVerticesLeavesTheOthers) {
  const auto path = TempDir() / "view.ply";
  const ClothMesh mesh = TestMesh();
  MeshWriteOptions options;
  options.skip_faces_with_invalid_vertices = true;
  WritePly(path, mesh, {}, options);
  int expected = 0;
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    bool ok = true;
    for (int c = 0; c < 3; ++c) ok = ok && mesh.valid(mesh.triangles(t, c));
    expected += ok;
  }
  ASSERT_LT(expected, mesh.num_triangles());
  EXPECT_EQ(ReadPly(path).num_triangles(), expected);
}

TEST(MeshIo, PlyFromOtherToolsReadsTextureCoordinatesAndPolygons) {
  const auto path = TempDir() / "other.ply";
  // A quad with s,t only (no u_m, v_m, valid, i, j), float positions, a comment, an extra element.
  WriteText(path,
            "ply\r\nformat ascii 1.0\r\ncomment from somewhere\r\nelement vertex 4\r\n"
            "property float x\r\nproperty float y\r\nproperty float z\r\nproperty float s\r\n"
            "property float t\r\nproperty float quality\r\nelement face 1\r\n"
            "property list uchar uint vertex_index\r\nproperty float area\r\nelement edge 1\r\n"
            "property int vertex1\r\nproperty int vertex2\r\nend_header\r\n"
            "0 0 0 0 0 0.5\r\n1 0 0 1 0 0.6\r\n1 1 0 1 1 0.7\r\n0 1 0 0 1 0.8\r\n4 0 1 2 3 2.5\r\n"
            "0 1\r\n");
  MeshAttributes attributes;
  const ClothMesh mesh = ReadPly(path, &attributes);
  EXPECT_EQ(mesh.num_vertices(), 4);
  ASSERT_EQ(mesh.num_triangles(), 2);  // the quad as a fan
  EXPECT_EQ(mesh.triangles.row(1), Eigen::RowVector3i(0, 2, 3).cast<int32_t>());
  EXPECT_EQ(mesh.uv(2, 0), 1.0);
  EXPECT_EQ(mesh.ij.maxCoeff(), -1);
  EXPECT_EQ(mesh.valid.minCoeff(), 1);
  ASSERT_NE(attributes.FindVertexScalar("quality"), nullptr);
  EXPECT_FLOAT_EQ((*attributes.FindVertexScalar("quality"))[3], 0.8f);
  ASSERT_NE(attributes.FindFaceScalar("area"), nullptr);
  EXPECT_EQ(attributes.FindFaceScalar("area")->size(), 2);  // repeated per fan triangle
}

TEST(MeshIo, ObjRoundTripsPositionsUvValidityAndTriangles) {
  const auto dir = TempDir();
  const ClothMesh mesh = TestMesh();
  WriteObj(dir / "mesh.obj", mesh);
  ExpectSameMesh(ReadObj(dir / "mesh.obj"), mesh, 1e-15, /*expect_ij=*/false);
  EXPECT_EQ(ReadObj(dir / "mesh.obj").ij.maxCoeff(), -1);  // OBJ has no grid index
  // Texture coordinates in metres instead of normalized.
  MeshWriteOptions metres;
  metres.normalize_texture_coordinates = false;
  WriteObj(dir / "metres.obj", mesh, metres);
  ExpectSameMesh(ReadObj(dir / "metres.obj"), mesh, 0.0, false);
  const std::string text = ReadText(dir / "mesh.obj");
  EXPECT_THAT(text, HasSubstr("# drapelab invalid 4 17\n"));
  EXPECT_THAT(text, HasSubstr("\nvt 0 0\n"));
  EXPECT_THAT(text, HasSubstr("\nf 1/1 2/2 8/8\n"));
}

TEST(MeshIo, ObjFromOtherToolsWithQuadsNormalsAndNegativeIndices) {
  const auto path = TempDir() / "blender.obj";
  WriteText(path,
            "mtllib x.mtl\no Plane\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\n"
            "vt 1 1\nvt 0 1\nvn 0 0 1\ns off\nf 1/1/1 2/2/1 3/3/1\nf -4/-4/-1 -2/-2/-1 -1/-1/-1\n");
  const ClothMesh mesh = ReadObj(path);
  EXPECT_EQ(mesh.num_triangles(), 2);
  EXPECT_EQ(mesh.triangles.row(1), Eigen::RowVector3i(0, 2, 3).cast<int32_t>());
  EXPECT_EQ(mesh.uv(3, 1), 1.0);
  WriteText(path,
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
            "f 1 2 3 4\n");  // no texture references: vt k belongs to v k
  EXPECT_EQ(ReadObj(path).num_triangles(), 2);
}

TEST(MeshIo, CornersCsvRoundTripsExactlyWithNaNDepth) {
  const auto path = TempDir() / "corners.csv";
  std::vector<CornerCsvRow> rows(3);
  rows[0] = {0, 0, {0.0, 0.0}, {100.25, 200.5}, {0.01, -0.02, 0.9}};
  rows[1] = {1, 0, {0.02, 0.0}, {130.125, 201.0}, {0.1 / 3, 1e-17, 1.0 / 3}};
  rows[2] = {20, 24, {0.4, 0.48}, {1023.5, 0.0}, {kNaN, kNaN, kNaN}};
  WriteCornersCsv(path, rows);
  const std::string text = ReadText(path);
  EXPECT_EQ(text.substr(0, text.find('\n')), "i,j,u_m,v_m,px,py,x_m,y_m,z_m");
  EXPECT_THAT(text, HasSubstr("\n20,24,0.4,0.48,1023.5,0,nan,nan,nan\n"));
  const auto back = ReadCornersCsv(path);
  ASSERT_EQ(back.size(), rows.size());
  for (size_t r = 0; r < rows.size(); ++r) {
    EXPECT_EQ(back[r].i, rows[r].i);
    EXPECT_EQ(back[r].j, rows[r].j);
    EXPECT_EQ(back[r].uv_m, rows[r].uv_m);
    EXPECT_EQ(back[r].px, rows[r].px);
    for (int a = 0; a < 3; ++a) {
      if (std::isnan(rows[r].xyz_m[a])) {
        EXPECT_TRUE(std::isnan(back[r].xyz_m[a]));
      } else {
        EXPECT_EQ(back[r].xyz_m[a], rows[r].xyz_m[a]);  // shortest round-trip digits: exact
      }
    }
  }
}

TEST(MeshIo, VerticesCsvRoundTripsAndMarksInvalidVerticesWithNaN) {
  const auto path = TempDir() / "vertices.csv";
  const ClothMesh mesh = TestMesh();
  WriteVerticesCsv(path, mesh);
  const std::string text = ReadText(path);
  EXPECT_EQ(text.substr(0, text.find('\n')), "u_m,v_m,x_m,y_m,z_m");
  const ClothMesh back = ReadVerticesCsv(path);
  EXPECT_EQ(back.num_triangles(), 0);
  ASSERT_EQ(back.num_vertices(), mesh.num_vertices());
  EXPECT_EQ(MaxAbsDiff(back.uv, mesh.uv), 0.0);
  EXPECT_EQ(MaxAbsDiff(back.valid, mesh.valid), 0.0);
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    if (mesh.valid(k)) {
      EXPECT_EQ((back.xyz.row(k) - mesh.xyz.row(k)).norm(), 0.0);
    }
  }
}

TEST(MeshIo, BadCsvIsAnInputErrorNamingFileAndLine) {
  const auto dir = TempDir();
  const auto path = dir / "corners.csv";
  WriteText(path, "i,j,u,v,px,py,x,y,z\n");
  EXPECT_THAT(InputErrorMessage([&] { ReadCornersCsv(path); }),
              HasSubstr(path.string() + ": line 1: header is 'i,j,u,v,px,py,x,y,z', expected "
                                        "'i,j,u_m,v_m,px,py,x_m,y_m,z_m'"));
  WriteText(path, "i,j,u_m,v_m,px,py,x_m,y_m,z_m\n0,0,0,0,1,1,0,0,1\n1,0,0.02,0,2,1,0,0\n");
  EXPECT_THAT(InputErrorMessage([&] { ReadCornersCsv(path); }),
              HasSubstr(path.string() + ": line 3: 8 fields, expected 9"));
  WriteText(path, "i,j,u_m,v_m,px,py,x_m,y_m,z_m\n0,0,0,0,1,abc,0,0,1\n");
  EXPECT_THAT(InputErrorMessage([&] { ReadCornersCsv(path); }),
              HasSubstr("line 2: py = 'abc' is not a number"));
  WriteText(path, "i,j,u_m,v_m,px,py,x_m,y_m,z_m\n0.5,0,0,0,1,1,0,0,1\n");
  EXPECT_THAT(InputErrorMessage([&] { ReadCornersCsv(path); }),
              HasSubstr("line 2: i = '0.5' is not an integer"));
  WriteText(path, "i,j,u_m,v_m,px,py,x_m,y_m,z_m\n0,0,nan,0,1,1,0,0,1\n");
  EXPECT_THAT(InputErrorMessage([&] { ReadCornersCsv(path); }),
              HasSubstr("line 2: u_m = 'nan' is not finite"));
  WriteText(dir / "v.csv", "u_m,v_m,x_m,y_m,z_m\n0,0,1,nan,1\n");
  EXPECT_THAT(InputErrorMessage([&] { ReadVerticesCsv(dir / "v.csv"); }),
              HasSubstr("line 2: some but not all of x_m, y_m, z_m are nan"));
  EXPECT_THAT(InputErrorMessage([&] { ReadVerticesCsv(dir / "missing.csv"); }),
              HasSubstr("missing.csv: vertices CSV not found"));
}

// ASCII PLY header for `n` vertices (x y z u_m v_m) and `m` faces.
std::string AsciiHeader(int n, int m) {
  return "ply\nformat ascii 1.0\nelement vertex " + std::to_string(n) +
         "\nproperty double x\nproperty double y\nproperty double z\nproperty double u_m\n"
         "property double v_m\nelement face " +
         std::to_string(m) + "\nproperty list uchar int vertex_indices\nend_header\n";
}
const char* kVertices = "0 0 0 0 0\n1 0 0 1 0\n1 1 0 1 1\n0 1 0 0 1\n";

TEST(MeshIo, BadPlyIsAnInputErrorNamingFileAndPlace) {
  const auto dir = TempDir();
  const auto path = dir / "bad.ply";
  auto error = [&](const std::string& contents) {
    WriteText(path, contents);
    return InputErrorMessage([&] { ReadPly(path); });
  };
  const std::string file = path.string() + ": ";
  EXPECT_EQ(error(AsciiHeader(4, 2) + kVertices + "3 0 1 2\n3 0 2 3\n"), "no exception");
  // Wrong counts, both ways.
  EXPECT_THAT(error(AsciiHeader(5, 2) + kVertices + "3 0 1 2\n3 0 2 3\n"),
              HasSubstr(file + "line 16: vertex 4 has 4 values, too few"));
  EXPECT_THAT(error(AsciiHeader(4, 3) + kVertices + "3 0 1 2\n3 0 2 3\n"),
              HasSubstr(file + "PLY ends after 2 of the 3 face elements declared on line 9"));
  EXPECT_THAT(error(AsciiHeader(4, 1) + kVertices + "3 0 1 2\n3 0 2 3\n"),
              HasSubstr(file + "line 17: more data than the header declares"));
  EXPECT_THAT(error(AsciiHeader(4, 2) + "0 0 0 0 0\n1 0 0 1\n1 1 0 1 1\n0 1 0 0 1\n3 0 1 2\n"
                                        "3 0 2 3\n"),
              HasSubstr(file + "line 13: vertex 1 has 4 values, too few"));
  // NaN coordinates and indices out of range.
  EXPECT_THAT(error(AsciiHeader(4, 2) + "0 0 0 0 0\n1 0 0 1 0\n1 nan 0 1 1\n0 1 0 0 1\n"
                                        "3 0 1 2\n3 0 2 3\n"),
              HasSubstr(file + "line 14: vertex 2 has non-finite coordinates (1, nan, 0)"));
  EXPECT_THAT(error(AsciiHeader(4, 2) + kVertices + "3 0 1 2\n3 0 2 4\n"),
              HasSubstr(file + "line 17: face 1 refers to vertex 4, but the file has 4 vertices"));
  // A zero-area triangle (0, 1 and a copy of 1's uv).
  EXPECT_THAT(error(AsciiHeader(4, 2) + "0 0 0 0 0\n1 0 0 1 0\n1 1 0 2 0\n0 1 0 0 1\n"
                                        "3 0 1 2\n3 0 2 3\n"),
              AllOf(HasSubstr(file + "triangle 0"), HasSubstr("zero rest area")));
  // Bad headers.
  EXPECT_THAT(error("plx\n"), HasSubstr(file + "not a PLY file"));
  EXPECT_THAT(error("ply\nformat binary_big_endian 1.0\nend_header\n"),
              HasSubstr(file + "line 2: PLY format 'binary_big_endian' is not supported"));
  EXPECT_THAT(error("ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n"),
              HasSubstr(file + "line 4: bad PLY property: 'property float128 x'"));
  EXPECT_THAT(error("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"),
              HasSubstr(file + "bad PLY header: no 'end_header' line"));
  EXPECT_THAT(error("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n"),
              HasSubstr(file + "PLY vertex element lacks x, y or z"));
  EXPECT_THAT(error("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                    "property float z\nend_header\n1 2 3\n"),
              HasSubstr("no rest/texture coordinates"));
  EXPECT_THAT(InputErrorMessage([&] { ReadPly(dir / "missing.ply"); }),
              HasSubstr("missing.ply: PLY file not found"));
}

TEST(MeshIo, TruncatedOrOverlongBinaryPlyIsAnInputError) {
  const auto dir = TempDir();
  const ClothMesh mesh = TestMesh();
  WritePly(dir / "good.ply", mesh);
  const std::string bytes = ReadText(dir / "good.ply");
  const size_t header = bytes.find("end_header\n") + 11;
  // Cut inside the faces, inside the vertices, and where the header claims far more data.
  WriteText(dir / "cut.ply", bytes.substr(0, bytes.size() - 7));
  EXPECT_THAT(InputErrorMessage([&] { ReadPly(dir / "cut.ply"); }),
              HasSubstr((dir / "cut.ply").string() +
                        ": truncated binary PLY: data ends inside face 39 of 40"));
  WriteText(dir / "cut.ply", bytes.substr(0, header + 100));
  EXPECT_THAT(InputErrorMessage([&] { ReadPly(dir / "cut.ply"); }),
              HasSubstr("truncated binary PLY: the header declares 30 vertex elements"));
  // Extra bytes after the declared elements mean the counts are wrong.
  WriteText(dir / "long.ply", bytes + std::string(16, '\x01'));
  EXPECT_THAT(InputErrorMessage([&] { ReadPly(dir / "long.ply"); }),
              HasSubstr("16 bytes after the last element declared in the header"));
}

TEST(MeshIo, FailedWritesLeaveNoFile) {
  const auto dir = TempDir();
  const ClothMesh mesh = TestMesh();
  MeshAttributes bad = TestAttributes(mesh);
  bad.face_scalars[0].second.conservativeResize(3);
  EXPECT_THAT(InputErrorMessage([&] { WritePly(dir / "x.ply", mesh, bad); }),
              HasSubstr("face property 'strain_u_pct' has 3 values for 40 triangles"));
  bad = TestAttributes(mesh);
  bad.vertex_scalars[0].first = "x";
  EXPECT_THAT(InputErrorMessage([&] { WritePly(dir / "x.ply", mesh, bad); }),
              HasSubstr("vertex property 'x' is reserved or repeated"));
  bad.vertex_scalars[0].first = "has space";
  EXPECT_THAT(InputErrorMessage([&] { WritePly(dir / "x.ply", mesh, bad); }),
              HasSubstr("is not [A-Za-z0-9_]+"));
  ClothMesh broken = mesh;
  broken.triangles(2, 1) = 99;
  EXPECT_THAT(InputErrorMessage([&] { WriteObj(dir / "x.obj", broken); }),
              HasSubstr("cannot write triangle 2: vertex 99 is outside 0..29"));
  std::vector<CornerCsvRow> corners(1);
  corners[0].px.x() = kNaN;
  EXPECT_THROW(WriteCornersCsv(dir / "c.csv", corners), InputError);
  EXPECT_EQ(CountFiles(dir), 0);
  EXPECT_THAT(InputErrorMessage([&] { WriteVerticesCsv(dir / "no_dir" / "v.csv", mesh); }),
              HasSubstr("does not exist"));
}

TEST(MeshIo, BadObjIsAnInputErrorNamingFileAndLine) {
  const auto path = TempDir() / "bad.obj";
  auto error = [&](const std::string& contents) {
    WriteText(path, contents);
    return InputErrorMessage([&] { ReadObj(path); });
  };
  const std::string file = path.string() + ": ";
  EXPECT_THAT(error("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 5/3\n"),
              HasSubstr(file + "line 7: face refers to vertex 5, but the file has 3 vertices"));
  EXPECT_THAT(error("v 0 0 0\nv 1 nan 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n"),
              HasSubstr(file + "line 2: vertex 2 has non-finite coordinates"));
  EXPECT_THAT(error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
              HasSubstr(file + "OBJ has no texture coordinates"));
  EXPECT_THAT(error("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvt 5 5\n"
                    "f 1/1 2/2 3/3\nf 1/4 3/3 2/2\n"),
              HasSubstr(file + "line 9: vertex 1 has two different texture coordinates"));
  EXPECT_THAT(error("v 0 0\n"), HasSubstr(file + "line 1: 'v' needs 3 coordinates, got 2"));
  EXPECT_THAT(error("v 0 0 0\nv 1 0 0\nv 2 0 0\nvt 0 0\nvt 1 0\nvt 2 0\nf 1/1 2/2 3/3\n"),
              HasSubstr("zero rest area"));
}

TEST(MeshIo, AMeshWithATriangleListedTwiceIsRefusedNamingFileAndTriangle) {
  const auto dir = TempDir();
  ClothMesh mesh = TestMesh();
  const int m = mesh.num_triangles();
  mesh.triangles.conservativeResize(m + 1, 3);
  mesh.triangles.row(m) = mesh.triangles.row(3);
  // The writers do not check; the readers do.
  WriteObj(dir / "twice.obj", mesh);
  EXPECT_THAT(InputErrorMessage([&] { ReadObj(dir / "twice.obj"); }),
              AllOf(HasSubstr("twice.obj"), HasSubstr("triangle " + std::to_string(m)),
                    HasSubstr("repeats triangle 3")));
  WritePly(dir / "twice.ply", mesh);
  EXPECT_THAT(InputErrorMessage([&] { ReadPly(dir / "twice.ply"); }),
              AllOf(HasSubstr("twice.ply"), HasSubstr("repeats triangle")));
}

}  // namespace
}  // namespace drapelab
