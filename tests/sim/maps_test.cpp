// Known-answer tests of the stretch/shear/bend maps (issue 7).
#include "sim/maps.h"

#include <cmath>
#include <numbers>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "core/error.h"

namespace drapelab::sim {
namespace {

ClothMesh Sheet(int nu = 21, int nv = 17, double pitch_m = 0.01) {
  return ClothMesh::FromGrid(nu, nv, pitch_m, pitch_m);
}

/// Interior triangles: none of their vertices on the grid border.
bool IsInterior(const ClothMesh& mesh, int t, int nu, int nv) {
  for (int k = 0; k < 3; ++k) {
    const int i = mesh.ij(mesh.triangles(t, k), 0), j = mesh.ij(mesh.triangles(t, k), 1);
    if (i == 0 || j == 0 || i == nu - 1 || j == nv - 1) return false;
  }
  return true;
}

TEST(ClothMaps, ATriangleWithNoAreaIn3DHasNoStrain) {
  ClothMesh mesh = Sheet(5, 4);
  for (int k = 0; k < mesh.num_vertices(); ++k)
    mesh.xyz.row(k) = Eigen::Vector3d(mesh.uv(k, 0), mesh.uv(k, 1), 1.0).transpose();
  // Vertex (2,1) onto (3,1): the triangles holding both collapse to a segment.
  mesh.xyz.row(2 + 5 * 1) = mesh.xyz.row(3 + 5 * 1);
  const ClothMaps maps = ComputeClothMaps(mesh, std::nullopt);
  int collapsed = 0;
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    bool both = false, one = false;
    for (int c = 0; c < 3; ++c) {
      both = both || mesh.triangles(t, c) == 7;
      one = one || mesh.triangles(t, c) == 8;
    }
    if (both && one) {
      ++collapsed;
      EXPECT_TRUE(std::isnan(maps.strain_u_pct[t])) << "triangle " << t;
      EXPECT_TRUE(std::isnan(maps.shear_deg[t])) << "triangle " << t;
    }
  }
  ASSERT_GT(collapsed, 0);
  EXPECT_EQ(maps.num_collapsed_triangles, collapsed);
  EXPECT_EQ(maps.num_valid_triangles, mesh.num_triangles() - collapsed);
  // All at one point: nothing valid.
  mesh.xyz.setZero();
  const ClothMaps none = ComputeClothMaps(mesh, std::nullopt);
  EXPECT_EQ(none.num_valid_triangles, 0);
  EXPECT_EQ(none.num_collapsed_triangles, mesh.num_triangles());
}

TEST(ClothMaps, UniformStretchAlongUIsFivePercentEverywhere) {
  ClothMesh mesh = Sheet();
  // A rigid rotation on top shows the maps do not depend on the placement.
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    const Eigen::Vector3d p(1.05 * mesh.uv(k, 0), mesh.uv(k, 1), 0.0);
    mesh.xyz.row(k) = (rotation * p + Eigen::Vector3d(0.1, -0.2, 1.0)).transpose();
  }
  const ClothMaps maps = ComputeClothMaps(mesh, std::nullopt);
  ASSERT_EQ(maps.num_valid_triangles, mesh.num_triangles());
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    EXPECT_NEAR(maps.strain_u_pct[t], 5.0, 0.05) << "triangle " << t;
    EXPECT_NEAR(maps.strain_v_pct[t], 0.0, 1e-9) << "triangle " << t;
    EXPECT_NEAR(maps.shear_deg[t], 0.0, 1e-9) << "triangle " << t;
    if (IsInterior(mesh, t, 21, 17)) {
      EXPECT_NEAR(maps.curvature_u_1_m[t], 0.0, 1e-9);
      EXPECT_NEAR(maps.curvature_v_1_m[t], 0.0, 1e-9);
    }
  }
}

TEST(ClothMaps, BorderTrianglesHaveUnknownCurvatureNotABiasedOne) {
  ClothMesh mesh = Sheet(11, 9);
  const ClothMaps maps = ComputeClothMaps(mesh, std::nullopt);
  int border = 0;
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    bool has_border_edge = false;
    for (int k = 0; k < 3; ++k) {
      const int a = mesh.triangles(t, k), b = mesh.triangles(t, (k + 1) % 3);
      const bool same_i_border =
          mesh.ij(a, 0) == mesh.ij(b, 0) && (mesh.ij(a, 0) == 0 || mesh.ij(a, 0) == 10);
      const bool same_j_border =
          mesh.ij(a, 1) == mesh.ij(b, 1) && (mesh.ij(a, 1) == 0 || mesh.ij(a, 1) == 8);
      has_border_edge = has_border_edge || same_i_border || same_j_border;
    }
    EXPECT_EQ(std::isnan(maps.curvature_u_raw_1_m[t]), has_border_edge) << "triangle " << t;
    border += has_border_edge;
  }
  EXPECT_EQ(border, 2 * (10 + 8));
}

TEST(ClothMaps, UniformStretchAlongVIsFivePercent) {
  ClothMesh mesh = Sheet();
  for (int k = 0; k < mesh.num_vertices(); ++k) mesh.xyz(k, 1) = 1.05 * mesh.uv(k, 1);
  const ClothMaps maps = ComputeClothMaps(mesh, std::nullopt);
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    EXPECT_NEAR(maps.strain_v_pct[t], 5.0, 0.05);
    EXPECT_NEAR(maps.strain_u_pct[t], 0.0, 1e-9);
  }
}

TEST(ClothMaps, SimpleShearOfTenDegreesReadsTenDegrees) {
  ClothMesh mesh = Sheet();
  const double gamma = 10.0 * std::numbers::pi / 180.0;
  // x = u + tan(γ) v: w_u = (1,0,0), w_v = (tan γ, 1, 0), the angle between them is 90° − γ.
  for (int k = 0; k < mesh.num_vertices(); ++k)
    mesh.xyz(k, 0) = mesh.uv(k, 0) + std::tan(gamma) * mesh.uv(k, 1);
  const ClothMaps maps = ComputeClothMaps(mesh, std::nullopt);
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    EXPECT_NEAR(maps.shear_deg[t], 10.0, 0.1) << "triangle " << t;
    EXPECT_NEAR(maps.strain_u_pct[t], 0.0, 1e-9);
  }
}

/// Wraps the sheet on a cylinder of radius R whose axis is along v (so it curves along u), or
/// along u when `along_v`.
ClothMesh WrapOnCylinder(double radius_m, bool along_v) {
  ClothMesh mesh = Sheet(31, 27, 0.01);
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    const double s = along_v ? mesh.uv(k, 1) : mesh.uv(k, 0);
    const double a = s / radius_m;
    const double arc_x = radius_m * std::sin(a), arc_z = radius_m * (1 - std::cos(a));
    if (along_v) {
      mesh.xyz.row(k) << mesh.uv(k, 0), arc_x, arc_z;
    } else {
      mesh.xyz.row(k) << arc_x, mesh.uv(k, 1), arc_z;
    }
  }
  return mesh;
}

TEST(ClothMaps, CylinderCurvatureIsOneOverRadiusAlongTheWrappedDirection) {
  for (const bool along_v : {false, true}) {
    const double radius_m = 0.15;
    const ClothMesh mesh = WrapOnCylinder(radius_m, along_v);
    const ClothMaps maps = ComputeClothMaps(mesh, std::nullopt);
    const Eigen::VectorXd& wrapped = along_v ? maps.curvature_v_1_m : maps.curvature_u_1_m;
    const Eigen::VectorXd& axial = along_v ? maps.curvature_u_1_m : maps.curvature_v_1_m;
    int checked = 0;
    for (int t = 0; t < mesh.num_triangles(); ++t) {
      if (!IsInterior(mesh, t, 31, 27)) continue;
      EXPECT_NEAR(std::abs(wrapped[t]), 1.0 / radius_m, 0.02 / radius_m)
          << (along_v ? "v" : "u") << " triangle " << t;
      EXPECT_NEAR(axial[t], 0.0, 1e-3 / radius_m) << "triangle " << t;
      const Eigen::VectorXd& raw = along_v ? maps.curvature_v_raw_1_m : maps.curvature_u_raw_1_m;
      EXPECT_NEAR(std::abs(raw[t]), 1.0 / radius_m, 0.02 / radius_m) << "triangle " << t;
      ++checked;
    }
    EXPECT_GT(checked, 1000);
    // Vertex maps (interior vertices): the same answer.
    const Eigen::VectorXd& vertex_wrapped =
        along_v ? maps.vertex_curvature_v_1_m : maps.vertex_curvature_u_1_m;
    for (int k = 0; k < mesh.num_vertices(); ++k) {
      const int i = mesh.ij(k, 0), j = mesh.ij(k, 1);
      if (i < 2 || j < 2 || i > 28 || j > 24) continue;
      EXPECT_NEAR(std::abs(vertex_wrapped[k]), 1.0 / radius_m, 0.02 / radius_m) << "vertex " << k;
    }
  }
}

TEST(ClothMaps, CylinderBendEnergyDensityIsHalfBKappaSquared) {
  const double radius_m = 0.2;
  const ClothMesh mesh = WrapOnCylinder(radius_m, false);
  Material material;
  material.bend_u_Nm = 3e-5;
  material.bend_v_Nm = 1e-6;
  const ClothMaps maps = ComputeClothMaps(mesh, material);
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    if (!IsInterior(mesh, t, 31, 27)) continue;
    EXPECT_NEAR(maps.bend_energy_J_m2[t], 0.5 * material.bend_u_Nm / (radius_m * radius_m),
                0.02 * 0.5 * material.bend_u_Nm / (radius_m * radius_m));
    // The flat triangles span chords, 2R sin(h/2R) long for an arc h: a known small stretch.
    const double chord_strain = 2 * radius_m * std::sin(0.01 / (2 * radius_m)) / 0.01 - 1;
    EXPECT_NEAR(maps.stretch_energy_J_m2[t],
                0.5 * material.stretch_u_N_m * chord_strain * chord_strain, 1e-3 * 1e-5);
  }
}

TEST(ClothMaps, MissingVerticesLeaveHolesNeverWrongValues) {
  ClothMesh mesh = Sheet();
  for (int k = 0; k < mesh.num_vertices(); ++k) mesh.xyz(k, 0) = 1.05 * mesh.uv(k, 0);
  // Drop a vertex and scramble its (now meaningless) position.
  const int dropped = 5 + 21 * 7;
  mesh.valid(dropped) = 0;
  mesh.xyz.row(dropped) << std::nan(""), std::nan(""), std::nan("");
  const ClothMaps maps = ComputeClothMaps(mesh, std::nullopt);
  int holes = 0;
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    const bool touches = (mesh.triangles.row(t).array() == dropped).any();
    if (touches) {
      EXPECT_TRUE(std::isnan(maps.strain_u_pct[t]));
      EXPECT_TRUE(std::isnan(maps.curvature_u_1_m[t]));
      ++holes;
    } else {
      EXPECT_NEAR(maps.strain_u_pct[t], 5.0, 0.05);
      // Triangles next to the hole lose a hinge: unknown curvature, not a wrong zero.
      EXPECT_TRUE(std::isnan(maps.curvature_u_1_m[t]) || std::abs(maps.curvature_u_1_m[t]) < 1e-9);
    }
  }
  EXPECT_GE(holes, 4);
  const auto stats = ComputeAllStatistics(maps);
  EXPECT_EQ(stats[0].quantity, "strain_u_pct");
  EXPECT_EQ(stats[0].count, mesh.num_triangles() - holes);
  EXPECT_NEAR(stats[0].p50, 5.0, 0.05);
}

TEST(ClothMaps, RejectsNaNInAValidVertexAndDegenerateTriangles) {
  ClothMesh mesh = Sheet();
  mesh.xyz(3, 2) = std::nan("");
  EXPECT_THROW(
      {
        try {
          ComputeClothMaps(mesh, std::nullopt, "bad.h5");
        } catch (const InputError& e) {
          EXPECT_NE(std::string(e.what()).find("bad.h5"), std::string::npos);
          EXPECT_NE(std::string(e.what()).find("vertex 3"), std::string::npos);
          throw;
        }
      },
      InputError);
  ClothMesh degenerate = Sheet();
  degenerate.uv.row(degenerate.triangles(0, 1)) = degenerate.uv.row(degenerate.triangles(0, 0));
  EXPECT_THROW(ComputeClothMaps(degenerate, std::nullopt, "degenerate.h5"), InputError);
}

TEST(ClothMaps, StatisticsMatchHandComputedQuantiles) {
  Eigen::VectorXd v(5);
  v << 4, std::nan(""), 1, 3, 2;
  const MapStatistics s = ComputeStatistics("x", "1", v);
  EXPECT_EQ(s.count, 4);
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.p50, 2.5);
  EXPECT_DOUBLE_EQ(s.min, 1);
  EXPECT_DOUBLE_EQ(s.max, 4);
  EXPECT_NEAR(s.p05, 1.15, 1e-12);
  EXPECT_NEAR(s.std, std::sqrt(5.0 / 3.0), 1e-12);
}

}  // namespace
}  // namespace drapelab::sim
