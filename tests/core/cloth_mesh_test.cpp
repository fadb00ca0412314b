#include "core/cloth_mesh.h"

#include <cmath>
#include <map>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/error.h"
#include "core/grid_spec.h"

namespace drapelab {
namespace {

using ::testing::HasSubstr;

double SignedArea(const ClothMesh& mesh, int t) {
  const Vector2d a = mesh.uv.row(mesh.triangles(t, 0)).transpose();
  const Vector2d b = mesh.uv.row(mesh.triangles(t, 1)).transpose();
  const Vector2d c = mesh.uv.row(mesh.triangles(t, 2)).transpose();
  return 0.5 * ((b - a).x() * (c - a).y() - (b - a).y() * (c - a).x());
}

std::string ValidateMessage(const ClothMesh& mesh) {
  try {
    mesh.Validate("test.h5");
  } catch (const InputError& e) {
    return e.what();
  }
  return "no exception";
}

TEST(ClothMesh, FromGridHasTheGridShapeAreaAndCounterClockwiseTriangles) {
  const int nu = 5, nv = 4;
  const double pu = 0.02, pv = 0.025;
  const ClothMesh mesh = ClothMesh::FromGrid(nu, nv, pu, pv, Vector2d(0.1, -0.2));
  EXPECT_EQ(mesh.num_vertices(), nu * nv);
  EXPECT_EQ(mesh.num_triangles(), 2 * (nu - 1) * (nv - 1));
  EXPECT_NO_THROW(mesh.Validate());
  double area = 0;
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    EXPECT_GT(SignedArea(mesh, t), 0) << "triangle " << t << " is clockwise in (u,v)";
    EXPECT_NEAR(mesh.RestArea(t), 0.5 * pu * pv, 1e-15);
    area += mesh.RestArea(t);
  }
  EXPECT_NEAR(area, (nu - 1) * pu * (nv - 1) * pv, 1e-14);
  // Vertex index i + nu·j, uv = origin + (i·pu, j·pv), ij = (i, j), xyz = (u, v, 0).
  const int k = 3 + nu * 2;
  EXPECT_EQ(mesh.ij(k, 0), 3);
  EXPECT_EQ(mesh.ij(k, 1), 2);
  EXPECT_NEAR(mesh.uv(k, 0), 0.1 + 3 * pu, 1e-15);
  EXPECT_NEAR(mesh.uv(k, 1), -0.2 + 2 * pv, 1e-15);
  EXPECT_EQ(mesh.xyz(k, 0), mesh.uv(k, 0));
  EXPECT_EQ(mesh.xyz(k, 2), 0.0);
  EXPECT_EQ(mesh.valid.minCoeff(), 1);
  // Agrees with GridSpec::RestUv.
  GridSpec grid;
  grid.num_u = nu, grid.num_v = nv, grid.pitch_u_m = pu, grid.pitch_v_m = pv;
  grid.origin_uv_m = Vector2d(0.1, -0.2);
  EXPECT_NEAR((grid.RestUv(3, 2) - mesh.uv.row(k).transpose()).norm(), 0.0, 1e-15);
}

TEST(ClothMesh, FromGridIsAManifoldWithAlternatingDiagonals) {
  const ClothMesh mesh = ClothMesh::FromGrid(4, 4, 0.01, 0.01);
  std::map<std::pair<int, int>, int> edge_count;
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    for (int c = 0; c < 3; ++c) {
      int a = mesh.triangles(t, c), b = mesh.triangles(t, (c + 1) % 3);
      edge_count[{std::min(a, b), std::max(a, b)}]++;
    }
  }
  int boundary = 0, diagonals_up = 0, diagonals_down = 0;
  for (const auto& [edge, count] : edge_count) {
    EXPECT_LE(count, 2);
    if (count == 1) ++boundary;
    const int du = mesh.ij(edge.second, 0) - mesh.ij(edge.first, 0);
    const int dv = mesh.ij(edge.second, 1) - mesh.ij(edge.first, 1);
    if (du != 0 && dv != 0) (du == dv ? diagonals_up : diagonals_down)++;
  }
  EXPECT_EQ(boundary, 4 * 3);  // the rectangle's perimeter: 3 edges per side
  EXPECT_EQ(diagonals_up + diagonals_down, 9);
  EXPECT_EQ(diagonals_up, 5);  // (i+j) even cells of a 3×3 board
}

TEST(ClothMesh, FromRectangleCoversTheRectangleExactly) {
  const ClothMesh mesh = ClothMesh::FromRectangle(0.42, 0.50, 0.01);
  EXPECT_EQ(mesh.num_vertices(), 43 * 51);
  EXPECT_NEAR(mesh.uv.col(0).maxCoeff(), 0.42, 1e-15);
  EXPECT_NEAR(mesh.uv.col(1).maxCoeff(), 0.50, 1e-15);
  EXPECT_EQ(mesh.uv.minCoeff(), 0.0);
  double area = 0;
  for (int t = 0; t < mesh.num_triangles(); ++t) area += mesh.RestArea(t);
  EXPECT_NEAR(area, 0.42 * 0.50, 1e-12);
  EXPECT_EQ(mesh.ij.maxCoeff(), -1);
  EXPECT_EQ(mesh.ij.minCoeff(), -1);
  // A spacing that does not divide the size is rounded to an even subdivision.
  const ClothMesh odd = ClothMesh::FromRectangle(0.1, 0.05, 0.03);
  EXPECT_EQ(odd.num_vertices(), 4 * 3);
  EXPECT_NEAR(odd.uv.col(0).maxCoeff(), 0.1, 1e-15);
}

TEST(ClothMesh, BadSizesAreInputErrors) {
  EXPECT_THROW(ClothMesh::FromGrid(1, 5, 0.01, 0.01), InputError);
  EXPECT_THROW(ClothMesh::FromGrid(3, 3, 0.0, 0.01), InputError);
  EXPECT_THROW(ClothMesh::FromGrid(3, 3, 0.01, std::nan("")), InputError);
  EXPECT_THROW(ClothMesh::FromRectangle(-0.1, 0.5, 0.01), InputError);
  EXPECT_THROW(ClothMesh::FromRectangle(0.1, 0.5, 0.0), InputError);
  EXPECT_THROW(ClothMesh::FromRectangle(100.0, 100.0, 1e-5), InputError);  // too many vertices
}

TEST(ClothMesh, ValidateNamesTheOffendingElement) {
  const ClothMesh good = ClothMesh::FromGrid(3, 3, 0.01, 0.01);
  ClothMesh m = good;
  m.triangles.row(2) << 0, 1, 2;  // collinear in (u,v)
  EXPECT_THAT(ValidateMessage(m),
              HasSubstr("test.h5: triangle 2 (vertices 0, 1, 2) has zero rest area"));
  m = good;
  m.triangles(1, 1) = 9;
  EXPECT_THAT(ValidateMessage(m), HasSubstr("triangle 1 refers to vertex 9, outside 0..8"));
  m = good;
  m.triangles.row(0) << 4, 4, 5;
  EXPECT_THAT(ValidateMessage(m), HasSubstr("triangle 0 repeats a vertex"));
  m = good;
  m.xyz(5, 2) = std::nan("");
  EXPECT_THAT(ValidateMessage(m), HasSubstr("vertex 5 is marked valid but has non-finite xyz"));
  m.valid(5) = 0;  // an invalid vertex may have NaN position
  EXPECT_EQ(ValidateMessage(m), "no exception");
  m = good;
  m.uv(1, 0) = INFINITY;
  EXPECT_THAT(ValidateMessage(m), HasSubstr("vertex 1 has a non-finite uv"));
  m = good;
  m.ij.conservativeResize(4, 2);
  EXPECT_THAT(ValidateMessage(m), HasSubstr("ij has 4 rows but uv has 9"));
  EXPECT_THAT(ValidateMessage(ClothMesh{}), HasSubstr("mesh has no vertices"));
}

TEST(GridSpec, ParsesCountsAndRejectsBadText) {
  const GridSpec grid = GridSpec::Parse("21x25", 0.02, 0.02);
  EXPECT_EQ(grid.num_u, 21);
  EXPECT_EQ(grid.num_v, 25);
  EXPECT_EQ(grid.num_intersections(), 525);
  EXPECT_THROW(GridSpec::Parse("21by25", 0.02, 0.02), InputError);
  EXPECT_THROW(GridSpec::Parse("1x25", 0.02, 0.02), InputError);
  EXPECT_THROW(GridSpec::Parse("21x25", -0.02, 0.02), InputError);
}

TEST(ClothMesh, ValidateRefusesATriangleListedTwice) {
  // Every triangle listed twice gave NaN curvature statistics in `maps`, exit 0.
  const ClothMesh good = ClothMesh::FromGrid(3, 3, 0.01, 0.01);
  ClothMesh m = good;
  m.triangles.conservativeResize(good.num_triangles() * 2, 3);
  m.triangles.bottomRows(good.num_triangles()) = good.triangles;
  EXPECT_THAT(ValidateMessage(m), HasSubstr("test.h5: triangle 8 (vertices 0, 1, 4) repeats "
                                            "triangle 0 (the same three vertices)"));
  // The same vertices in another order (the other orientation) are the same face.
  m = good;
  m.triangles.row(5) << good.triangles(2, 2), good.triangles(2, 1), good.triangles(2, 0);
  EXPECT_THAT(ValidateMessage(m), HasSubstr("repeats triangle 2"));
  EXPECT_EQ(ValidateMessage(good), "no exception");
}

}  // namespace
}  // namespace drapelab
