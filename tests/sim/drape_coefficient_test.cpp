// The Cusick drape coefficient (sim/drape_coefficient.h): exact on shadows whose area is known,
// the union of overlapping layers and not their sum, and rising with the bending rigidity on
// the bundled Cusick experiment.
#include "sim/drape_coefficient.h"

#include <cmath>
#include <string>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "core/error.h"
#include "sim/scene.h"
#include "sim/static_solver.h"
#include "testing/test_utils.h"

namespace drapelab::sim {
namespace {

constexpr double kSide = 0.30, kRadius = 0.09;

Obstacle Disk(const Vector3d& normal = Vector3d::UnitY()) {
  Obstacle d;
  d.type = ObstacleType::kDisk;
  d.center_m = Vector3d::Zero();
  d.normal = normal.normalized();
  d.radius_m = kRadius;
  return d;
}

// The 30 cm square laid in the plane through the origin spanned by e1, e2, centred there and
// scaled by `scale` in that plane.
ClothMesh Laid(const Vector3d& e1, const Vector3d& e2, double scale = 1.0) {
  ClothMesh m = ClothMesh::FromRectangle(kSide, kSide, 0.01);
  for (int v = 0; v < m.num_vertices(); ++v)
    m.xyz.row(v) =
        (scale * ((m.uv(v, 0) - kSide / 2) * e1 + (m.uv(v, 1) - kSide / 2) * e2)).transpose();
  return m;
}

double Expected(double shadow_m2) {
  const double disk = M_PI * kRadius * kRadius;
  return (shadow_m2 - disk) / (kSide * kSide - disk);
}

TEST(DrapeCoefficient, AFlatSpecimenIsOneAndAShrunkenShadowIsItsArea) {
  const DrapeCoefficient flat =
      CusickDrapeCoefficient(Laid(Vector3d::UnitX(), Vector3d::UnitZ()), Disk());
  EXPECT_NEAR(flat.specimen_area_m2, kSide * kSide, 1e-12);
  EXPECT_NEAR(flat.disk_area_m2, M_PI * kRadius * kRadius, 1e-12);
  EXPECT_NEAR(flat.shadow_area_m2, kSide * kSide, 0.002 * kSide * kSide);
  EXPECT_NEAR(flat.coefficient, 1.0, 0.005);
  // Shrunk to 0.6 in the plane: a shadow of 0.36 of the specimen.
  const DrapeCoefficient shrunk =
      CusickDrapeCoefficient(Laid(Vector3d::UnitX(), Vector3d::UnitZ(), 0.6), Disk());
  EXPECT_NEAR(shrunk.coefficient, Expected(0.36 * kSide * kSide), 0.005);
  // A disk tilted by 30°, the specimen flat on it: the projection is along the disk's normal.
  const Vector3d n(0, std::cos(M_PI / 6), std::sin(M_PI / 6));
  const Vector3d e1 = Vector3d::UnitX(), e2 = n.cross(e1).normalized();
  EXPECT_NEAR(CusickDrapeCoefficient(Laid(e1, e2), Disk(n)).coefficient, 1.0, 0.005);
}

TEST(DrapeCoefficient, TwoLayersCastOneShadow) {
  // Folded in half along v = 15 cm, the far half laid back over the near one (1 mm above it).
  ClothMesh m = Laid(Vector3d::UnitX(), Vector3d::UnitZ());
  for (int v = 0; v < m.num_vertices(); ++v)
    if (m.xyz(v, 2) > 0) {
      m.xyz(v, 2) = -m.xyz(v, 2);
      m.xyz(v, 1) = 0.001;
    }
  EXPECT_NEAR(CusickDrapeCoefficient(m, Disk()).coefficient, Expected(0.5 * kSide * kSide), 0.005);
}

TEST(DrapeCoefficient, NonsenseIsRefused) {
  const ClothMesh m = Laid(Vector3d::UnitX(), Vector3d::UnitZ());
  Obstacle plane;
  plane.type = ObstacleType::kPlane;
  EXPECT_THROW(CusickDrapeCoefficient(m, plane), InputError);
  Obstacle big = Disk();
  big.radius_m = 0.2;  // 0.126 m² against the specimen's 0.09 m²
  try {
    CusickDrapeCoefficient(m, big);
    ADD_FAILURE() << "a disk larger than the specimen was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("is not larger than the disk"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(CusickDrapeCoefficient(m, Disk(), 0.0), InputError);
  ClothMesh bad = m;
  bad.xyz(3, 1) = std::nan("");
  EXPECT_THROW(CusickDrapeCoefficient(bad, Disk()), InputError);
}

// The bundled Cusick experiment (a 30 cm disc on an 18 cm disk): between 0 and 1, and higher
// for a stiffer fabric, as the test is meant to show (measured 0.293, 0.561, 0.869).
TEST(DrapeCoefficient, TheCusickExperimentRisesWithTheBendingRigidity) {
  const Scene base = LoadScene(
      (drapelab::testing::SourceDir() / "datasets" / "experiments" / "cusick.json").string());
  double previous = -1;
  for (double bend_Nm : {5e-6, 2e-5, 8e-5}) {
    Scene s = base;
    s.material.bend_u_Nm = s.material.bend_v_Nm = bend_Nm;
    s.solve.max_iterations = 1000;
    const DrapeResult r = SolveDrape(s);
    ASSERT_TRUE(r.summary.IsSolutionUsable()) << r.summary.BriefReport();
    const DrapeCoefficient dc = CusickDrapeCoefficient(r.mesh, s.obstacles.at(0));
    std::printf("bending %g N·m: drape coefficient %.3f (shadow %.4f m²), %d nodes\n", bend_Nm,
                dc.coefficient, dc.shadow_area_m2, dc.nodes);
    EXPECT_GT(dc.coefficient, 0.0);
    EXPECT_LT(dc.coefficient, 1.0);
    EXPECT_GT(dc.coefficient, previous + 0.02);
    previous = dc.coefficient;
  }
}

}  // namespace
}  // namespace drapelab::sim
