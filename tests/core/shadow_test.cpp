// Shadows of surfaces on a plane (core/shadow.h): the union's area, the holes an outline encloses,
// the nodes of a lobed outline, and refused input.
#include "core/shadow.h"

#include <cmath>
#include <limits>
#include <string>

#include <gtest/gtest.h>

#include "core/error.h"
#include "testing/test_utils.h"

namespace drapelab {
namespace {

// A fan of triangles about the origin in the plane z = 0 with outline radius r(θ) at n points.
struct Fan {
  MatrixX3d xyz;
  MatrixX3i triangles;
};

template <typename Radius>
Fan MakeFan(Radius r, int n = 720) {
  Fan f;
  f.xyz.resize(n + 1, 3);
  f.triangles.resize(n, 3);
  f.xyz.row(0).setZero();
  for (int k = 0; k < n; ++k) {
    const double t = 2 * M_PI * k / n;
    f.xyz.row(k + 1) << r(t) * std::cos(t), r(t) * std::sin(t), 0;
    f.triangles.row(k) << 0, k + 1, (k + 1) % n + 1;
  }
  return f;
}

// An annulus between radii a and b in the plane z = 0, as quads split in two.
Fan MakeRing(double a, double b, int n = 720) {
  Fan f;
  f.xyz.resize(2 * n, 3);
  f.triangles.resize(2 * n, 3);
  for (int k = 0; k < n; ++k) {
    const double t = 2 * M_PI * k / n;
    f.xyz.row(2 * k) << a * std::cos(t), a * std::sin(t), 0;
    f.xyz.row(2 * k + 1) << b * std::cos(t), b * std::sin(t), 0;
    const int k1 = (k + 1) % n;
    f.triangles.row(2 * k) << 2 * k, 2 * k + 1, 2 * k1 + 1;
    f.triangles.row(2 * k + 1) << 2 * k, 2 * k1 + 1, 2 * k1;
  }
  return f;
}

TEST(Shadow, AreasOfADiscARingAndTheRingsOutline) {
  const double cell = 0.5e-3;
  const Fan disc = MakeFan([](double) { return 0.1; });
  const ShadowRaster d =
      RasterizeShadow(disc.xyz, disc.triangles, Vector3d::Zero(), Vector3d::UnitZ(), cell, false);
  // The 720-gon's area, to within the cells along its outline.
  const double polygon = 0.5 * 720 * 0.01 * std::sin(2 * M_PI / 720);
  EXPECT_NEAR(d.area_m2(), polygon, 2 * M_PI * 0.1 * cell * 0.1);
  EXPECT_EQ(d.num_filled, 0);

  // Seen along a tilted normal the projection is foreshortened by its cosine.
  const Vector3d tilted(0, std::sin(M_PI / 6), std::cos(M_PI / 6));
  EXPECT_NEAR(
      RasterizeShadow(disc.xyz, disc.triangles, Vector3d::Zero(), tilted, cell, false).area_m2(),
      polygon * std::cos(M_PI / 6), 2 * M_PI * 0.1 * cell * 0.1);

  // A ring: its own area, or with the hole filled the outer disc's.
  const Fan ring = MakeRing(0.05, 0.1);
  const double outer = 0.5 * 720 * 0.01 * std::sin(2 * M_PI / 720);
  const double inner = 0.5 * 720 * 0.0025 * std::sin(2 * M_PI / 720);
  const ShadowRaster open =
      RasterizeShadow(ring.xyz, ring.triangles, Vector3d::Zero(), Vector3d::UnitZ(), cell, false);
  EXPECT_NEAR(open.area_m2(), outer - inner, 2 * M_PI * 0.15 * cell * 0.1);
  const ShadowRaster filled =
      RasterizeShadow(ring.xyz, ring.triangles, Vector3d::Zero(), Vector3d::UnitZ(), cell, true);
  EXPECT_NEAR(filled.area_m2(), outer, 2 * M_PI * 0.1 * cell * 0.1);
  EXPECT_NEAR(static_cast<double>(filled.num_filled) * cell * cell, inner, 2 * M_PI * 0.05 * cell);

  // Two layers over one another count once.
  Fan twice = disc;
  twice.triangles.resize(2 * disc.triangles.rows(), 3);
  twice.triangles << disc.triangles, disc.triangles;
  EXPECT_EQ(
      RasterizeShadow(twice.xyz, twice.triangles, Vector3d::Zero(), Vector3d::UnitZ(), cell, false)
          .num_covered,
      d.num_covered);
}

TEST(Shadow, TheNodesOfALobedOutlineAreItsLobes) {
  const double cell = 0.5e-3;
  for (int lobes = 2; lobes <= 9; ++lobes) {
    // r(θ) = 10 cm (1 + 0.15 cos(kθ + 0.3)): the lobes of a draped disc, phase off the axes.
    const Fan f =
        MakeFan([lobes](double t) { return 0.1 * (1 + 0.15 * std::cos(lobes * t + 0.3)); });
    const ShadowRaster s =
        RasterizeShadow(f.xyz, f.triangles, Vector3d::Zero(), Vector3d::UnitZ(), cell, false);
    EXPECT_EQ(CountShadowNodes(s, Vector2d::Zero()), lobes) << lobes << " lobes";
  }
  // A round outline has none; the raster's steps are no node.
  const Fan round = MakeFan([](double) { return 0.1; });
  EXPECT_EQ(CountShadowNodes(RasterizeShadow(round.xyz, round.triangles, Vector3d::Zero(),
                                             Vector3d::UnitZ(), cell, false),
                             Vector2d::Zero()),
            0);
}

TEST(Shadow, BadInputIsRefused) {
  Fan f = MakeFan([](double) { return 0.1; }, 16);
  auto message = [&](const Fan& g, const Vector3d& n, double cell) {
    return testing::InputErrorMessage(
        [&] { RasterizeShadow(g.xyz, g.triangles, Vector3d::Zero(), n, cell, false); });
  };
  EXPECT_NE(message(f, Vector3d::Zero(), 1e-3).find("normal"), std::string::npos);
  EXPECT_NE(message(f, Vector3d::UnitZ(), 0).find("resolution"), std::string::npos);
  Fan bad_index = f;
  bad_index.triangles(3, 1) = 99;
  EXPECT_NE(message(bad_index, Vector3d::UnitZ(), 1e-3).find("vertex 99"), std::string::npos);
  Fan bad_xyz = f;
  bad_xyz.xyz(4, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(message(bad_xyz, Vector3d::UnitZ(), 1e-3).find("not finite"), std::string::npos);
  Fan none = f;
  none.triangles.resize(0, 3);
  EXPECT_NE(message(none, Vector3d::UnitZ(), 1e-3).find("no triangles"), std::string::npos);
}

}  // namespace
}  // namespace drapelab
