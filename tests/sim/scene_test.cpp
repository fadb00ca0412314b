// scene.json parsing: every DESIGN.md key, defaults, and errors that name the key path.
#include "sim/scene.h"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/error.h"
#include "sim/static_solver.h"
#include "testing/test_utils.h"

namespace drapelab::sim {
namespace {

const char* kDesignScene = R"({"cloth":     {"width_m": 0.42, "height_m": 0.50, "spacing_m": 0.01},
 "material":  {"density_kg_m2": 0.2, "stretch_u_N_m": 2000, "stretch_v_N_m": 1500,
               "shear_N_m": 50, "bend_u_Nm": 1e-5, "bend_v_Nm": 2e-5},
 "placement": {"origin_m": [0, 0, 0], "u_axis": [1, 0, 0], "v_axis": [0, 1, 0]},
 "pins":      [{"u_range_m": [0, 0.42], "v_range_m": [0.50, 0.50], "offset_m": [0, 0, 0]}],
 "gravity_m_s2": [0, -9.81, 0],
 "obstacles": [{"type": "plane", "point_m": [0, -1, 0], "normal": [0, 1, 0]}],
 "solve":     {"mode": "static"}})";

std::string ErrorOf(const std::string& json) {
  try {
    ParseScene(json, "scene.json");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Scene, ParsesTheDesignExample) {
  const Scene s = ParseScene(kDesignScene, "scene.json");
  EXPECT_EQ(s.cloth.width_m, 0.42);
  EXPECT_EQ(s.cloth.height_m, 0.50);
  EXPECT_EQ(s.material.stretch_v_N_m, 1500);
  EXPECT_EQ(s.material.bend_v_Nm, 2e-5);
  ASSERT_EQ(s.pins.size(), 1u);
  EXPECT_EQ((*s.pins[0].v_range_m)[0], 0.5);
  EXPECT_EQ(s.gravity_m_s2.y(), -9.81);
  ASSERT_EQ(s.obstacles.size(), 1u);
  EXPECT_EQ(s.obstacles[0].type, ObstacleType::kPlane);
  EXPECT_EQ(s.solve.mode, SolveMode::kStatic);
  EXPECT_TRUE(s.pattern_json.empty());
}

TEST(Scene, KeepsPatternAndCamerasVerbatimAndRoundTrips) {
  std::string json = kDesignScene;
  json.insert(json.size() - 1,
              R"(, "pattern": {"kind": "grid", "pitch_m": 0.02}, "cameras": {"baseline_m": 0.1})");
  const Scene s = ParseScene(json, "scene.json");
  EXPECT_NE(s.pattern_json.find("pitch_m"), std::string::npos);
  EXPECT_NE(s.cameras_json.find("baseline_m"), std::string::npos);
  const Scene again = ParseScene(SceneToJson(s), "round trip");
  EXPECT_EQ(again.material.bend_v_Nm, s.material.bend_v_Nm);
  EXPECT_EQ(again.pattern_json, s.pattern_json);
  EXPECT_EQ(again.cameras_json, s.cameras_json);
  EXPECT_EQ(again.pins.size(), s.pins.size());
}

TEST(Scene, UnknownKeysAndWrongUnitsNameTheKeyPath) {
  const std::string e1 = ErrorOf(R"({"material": {"bend_u": 1e-5}})");
  EXPECT_NE(e1.find("scene.json: material.bend_u: unknown key (did you mean bend_u_Nm?)"),
            std::string::npos)
      << e1;
  const std::string e2 = ErrorOf(R"({"cloth": {"width_mm": 420}})");
  EXPECT_NE(e2.find("cloth.width_mm: unknown key (did you mean width_m?)"), std::string::npos)
      << e2;
  const std::string e3 = ErrorOf(R"({"pins": [{"u_range": [0, 1]}]})");
  EXPECT_NE(e3.find("pins[0].u_range: unknown key (did you mean u_range_m?)"), std::string::npos)
      << e3;
  const std::string e4 =
      ErrorOf(R"({"obstacles": [{"type": "sphere", "center_m": [0,0,0], "radius": 1}]})");
  EXPECT_NE(e4.find("obstacles[0].radius: unknown key (did you mean radius_m?)"), std::string::npos)
      << e4;
  const std::string e5 = ErrorOf(R"({"gravity": [0, -9.81, 0]})");
  EXPECT_NE(e5.find("gravity: unknown key (did you mean gravity_m_s2?)"), std::string::npos) << e5;
}

TEST(Scene, BadValuesAreInputErrors) {
  EXPECT_NE(ErrorOf(R"({"cloth": {"width_m": -1}})").find("cloth.width_m: must be > 0"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf(R"({"material": {"shear_N_m": "50"}})").find("material.shear_N_m: expected a number"),
      std::string::npos);
  EXPECT_NE(ErrorOf(R"({"solve": {"mode": "fast"}})").find("solve.mode: unknown value"),
            std::string::npos);
  EXPECT_NE(ErrorOf(R"({"obstacles": [{"type": "cone"}]})")
                .find("obstacles[0].type: unknown obstacle type"),
            std::string::npos);
  EXPECT_NE(ErrorOf(R"({"obstacles": [{"type": "sphere", "center_m": [0, 0, 0]}]})")
                .find("obstacles[0].radius_m: missing"),
            std::string::npos);
  EXPECT_NE(ErrorOf(R"({"placement": {"u_axis": [1, 0]}})")
                .find("placement.u_axis: expected an array of 3"),
            std::string::npos);
  EXPECT_NE(ErrorOf("{not json").find("scene.json: invalid JSON"), std::string::npos);
  EXPECT_THROW(LoadScene("/nonexistent/scene.json"), InputError);
}

TEST(Scene, RestMeshIsPlacedAndPinsSelectTheTopEdge) {
  Scene s = ParseScene(kDesignScene, "scene.json");
  s.placement.origin_m = Vector3d(1, 2, 3);
  s.placement.u_axis = Vector3d(0, 0, 1);
  s.placement.v_axis = Vector3d(0, -1, 0);
  s.pins[0].offset_m = Vector3d(0.01, 0, 0);
  const DrapeProblem p = BuildDrapeProblem(s);
  ASSERT_EQ(p.mesh.num_vertices(), 43 * 51);
  // Vertex (i, j) sits at origin + u·u_axis + v·v_axis.
  const int v = 5 + 43 * 7;
  EXPECT_NEAR(
      (p.mesh.xyz.row(v).transpose() - Vector3d(1, 2 - p.mesh.uv(v, 1), 3 + p.mesh.uv(v, 0)))
          .norm(),
      0, 1e-12);
  ASSERT_EQ(p.pinned_vertices.size(), 43u);  // the whole top edge v = 0.5
  for (size_t k = 0; k < p.pinned_vertices.size(); ++k) {
    const int pv = p.pinned_vertices[k];
    EXPECT_NEAR(p.mesh.uv(pv, 1), 0.5, 1e-12);
    EXPECT_NEAR((p.pinned_xyz_m.row(k) - p.mesh.xyz.row(pv)).norm(), 0.01, 1e-12);
  }
  Scene ij = s;
  ij.pins[0] = PinSpec{};
  ij.pins[0].ij = {{0, 24}};
  EXPECT_THROW(BuildDrapeProblem(ij), InputError);  // ij pins need a measured mesh
}

}  // namespace
}  // namespace drapelab::sim

namespace drapelab::sim {
namespace {

std::string WithFold(const std::string& fold) {
  std::string json = kDesignScene;
  const std::string key = R"("v_axis": [0, 1, 0])";
  json.replace(json.find(key), key.size(), key + R"(, "fold": )" + fold);
  return json;
}

// A disc specimen (cloth.shape "disc", the Cusick test's 30 cm disc): every vertex on or inside
// the circle, the area within 2 % of π r² at 1 cm spacing (the rectangle's triangles whose
// centroids lie inside, the outer vertices moved onto the circle), a valid mesh, and the shape
// kept through SceneToJson; a disc with two diameters or an unknown shape is refused.
TEST(Scene, ADiscSpecimenIsMeshedInsideItsCircle) {
  const Scene s = ParseScene(R"({"cloth": {"width_m": 0.3, "height_m": 0.3, "spacing_m": 0.01,
                                          "shape": "disc"}})");
  EXPECT_EQ(s.cloth.shape, ClothShape::kDisc);
  const ClothMesh m = BuildRestMesh(s);
  EXPECT_NO_THROW(m.Validate("disc"));
  double area = 0, min_area = 1e9;
  for (int t = 0; t < m.num_triangles(); ++t) {
    area += m.RestArea(t);
    min_area = std::min(min_area, m.RestArea(t));
  }
  const double r = 0.15;
  EXPECT_NEAR(area, M_PI * r * r, 0.02 * M_PI * r * r);
  EXPECT_GT(min_area, 0.3 * 0.5 * 0.01 * 0.01);  // no slivers: ≥ 0.3 of a regular triangle
  double max_radius = 0;
  for (int v = 0; v < m.num_vertices(); ++v)
    max_radius = std::max(max_radius, (m.uv.row(v).transpose() - Vector2d(r, r)).norm());
  EXPECT_LE(max_radius, r + 1e-12);
  EXPECT_GE(max_radius, r - 1e-12);  // the outer vertices lie on the circle
  EXPECT_EQ(ParseScene(SceneToJson(s)).cloth.shape, ClothShape::kDisc);
  EXPECT_EQ(ParseScene(R"({"cloth": {"width_m": 0.3, "height_m": 0.3}})").cloth.shape,
            ClothShape::kRectangle);
  EXPECT_THROW(ParseScene(R"({"cloth": {"width_m": 0.3, "height_m": 0.2, "shape": "disc"}})"),
               InputError);
  EXPECT_THROW(ParseScene(R"({"cloth": {"width_m": 0.3, "height_m": 0.3, "shape": "oval"}})"),
               InputError);
}

TEST(Scene, PlacementFoldLaysTheCornerOverTheFrontWithoutStretch) {
  const Scene s = ParseScene(
      WithFold(R"({"corner_uv_m": [0.42, 0], "target_uv_m": [0.2, 0.22], "roll_radius_m": 0.004})"),
      "scene.json");
  ASSERT_TRUE(s.placement.fold);
  const ClothMesh rest = BuildRestMesh(s), placed = BuildPlacedMesh(s);
  const Vector2d p0(0.31, 0.11), m = Vector2d(1, -1).normalized();
  const double r = 0.004;
  int flat_flap = 0;
  for (int v = 0; v < rest.num_vertices(); ++v) {
    const Vector2d uv = rest.uv.row(v).transpose();
    const double d = (uv - p0).dot(m);
    if (d <= 0) {
      EXPECT_EQ(placed.xyz.row(v), rest.xyz.row(v)) << "the sheet before the fold line moved";
    } else if (d > M_PI * r) {
      // Laid back: the mirror image across the fold line, 2r in front (+z = u × v).
      ++flat_flap;
      const Vector2d mirrored = uv - 2 * d * m + M_PI * r * m;
      EXPECT_NEAR(placed.xyz(v, 0), mirrored.x(), 1e-12);
      EXPECT_NEAR(placed.xyz(v, 1), mirrored.y(), 1e-12);
      EXPECT_NEAR(placed.xyz(v, 2), 2 * r, 1e-12);
    }
  }
  EXPECT_GT(flat_flap, 200);
  // An isometry: mesh edges keep their rest length, except the chords across the roll.
  int kept = 0;
  for (int t = 0; t < rest.num_triangles(); ++t)
    for (int e = 0; e < 3; ++e) {
      const int a = rest.triangles(t, e), b = rest.triangles(t, (e + 1) % 3);
      const double da = (rest.uv.row(a).transpose() - p0).dot(m);
      const double db = (rest.uv.row(b).transpose() - p0).dot(m);
      const bool on_roll = (da > 0 && da <= M_PI * r) || (db > 0 && db <= M_PI * r) ||
                           ((da <= 0) != (db <= 0)) || ((da > M_PI * r) != (db > M_PI * r));
      if (on_roll) continue;
      ++kept;
      EXPECT_NEAR((placed.xyz.row(a) - placed.xyz.row(b)).norm(),
                  (rest.xyz.row(a) - rest.xyz.row(b)).norm(), 1e-12);
    }
  EXPECT_GT(kept, 1000);
  // Round trip.
  const Scene again = ParseScene(SceneToJson(s), "again");
  ASSERT_TRUE(again.placement.fold);
  EXPECT_EQ(again.placement.fold->target_uv_m, s.placement.fold->target_uv_m);
  EXPECT_EQ(again.placement.fold->roll_radius_m, 0.004);
}

TEST(Scene, BadPlacementFoldsNameTheKey) {
  EXPECT_NE(ErrorOf(WithFold(R"({"corner_uv_m": [0.5, 0], "target_uv_m": [0.2, 0.22]})"))
                .find("placement.fold.corner_uv_m: must lie on the cloth"),
            std::string::npos);
  EXPECT_NE(ErrorOf(WithFold(R"({"corner_uv_m": [0.42, 0]})")).find("needs corner_uv_m and"),
            std::string::npos);
  EXPECT_NE(ErrorOf(WithFold(R"({"corner_uv_m": [0.42, 0], "target_uv_m": [0.2, 0.22],
                                 "roll_radius_m": 0})"))
                .find("placement.fold.roll_radius_m"),
            std::string::npos);
  EXPECT_NE(ErrorOf(WithFold(R"({"corner_uv_m": [0.42, 0], "target_uv_m": [0.42, 0.01]})"))
                .find("2π·roll_radius_m apart"),
            std::string::npos);
  EXPECT_NE(ErrorOf(WithFold(R"({"corner": [0.42, 0], "target_uv_m": [0.2, 0.22]})"))
                .find("placement.fold"),
            std::string::npos);
}

// datasets/scenes/corner_fold.json is the fold it describes: solved from the placed fold, the
// flap stays in front of the sheet everywhere it lies over it (the static solve has no
// self-collision; started flat, the flap went behind the sheet and its tip poked through).
TEST(Scene, BundledCornerFoldSolvesToAFlapInFrontOfTheSheet) {
  const Scene scene = LoadScene(
      (drapelab::testing::SourceDir() / "datasets" / "scenes" / "corner_fold.json").string());
  ASSERT_TRUE(scene.placement.fold);
  const DrapeResult d = SolveDrape(scene);
  ASSERT_TRUE(d.summary.IsSolutionUsable()) << d.summary.BriefReport();
  const auto& f = *scene.placement.fold;
  const Vector2d p0 = 0.5 * (f.corner_uv_m + f.target_uv_m);
  const Vector2d m = (f.corner_uv_m - f.target_uv_m).normalized();
  std::vector<char> on_flap(d.mesh.num_vertices(), 0);
  for (int v = 0; v < d.mesh.num_vertices(); ++v)
    on_flap[v] = (d.mesh.uv.row(v).transpose() - p0).dot(m) > M_PI * f.roll_radius_m;
  // Front = +z (u × v). For each flap vertex over the sheet, the sheet vertex nearest in (x, y).
  int over = 0;
  double min_gap_m = 1e9;
  for (int v = 0; v < d.mesh.num_vertices(); ++v) {
    if (!on_flap[v]) continue;
    double best = 1e9;
    int nearest = -1;
    for (int w = 0; w < d.mesh.num_vertices(); ++w) {
      if (on_flap[w] || (d.mesh.uv.row(w).transpose() - p0).dot(m) > 0) continue;
      const double dist = (d.mesh.xyz.row(v).head<2>() - d.mesh.xyz.row(w).head<2>()).norm();
      if (dist < best) {
        best = dist;
        nearest = w;
      }
    }
    if (best > 0.6 * scene.cloth.spacing_m) continue;  // not over the sheet
    ++over;
    min_gap_m = std::min(min_gap_m, d.mesh.xyz(v, 2) - d.mesh.xyz(nearest, 2));
  }
  std::cout << "flap vertices over the sheet: " << over << ", smallest gap in front of it "
            << 1e3 * min_gap_m << " mm\n";
  EXPECT_GT(over, 100);
  EXPECT_GT(min_gap_m, 0.0);
}

// placement.imperfection_m: a seeded displacement of the initial state along the placement's
// normal, the same on every platform; pins stay where they are.
TEST(Scene, AnImperfectionDisplacesTheStartAlongTheNormalOnly) {
  const Scene s = ParseScene(R"({"cloth": {"width_m": 0.3, "height_m": 0.3, "spacing_m": 0.01},
    "placement": {"origin_m": [0, 0, 0], "u_axis": [1, 0, 0], "v_axis": [0, 0, -1],
                  "imperfection_m": 2e-4, "imperfection_seed": 7},
    "pins": [{"u_range_m": [0.14, 0.16], "v_range_m": [0.14, 0.16]}]})",
                             "scene.json");
  EXPECT_EQ(s.placement.imperfection_m, 2e-4);
  EXPECT_EQ(s.placement.imperfection_seed, 7u);
  Scene flat = s;
  flat.placement.imperfection_m = 0;
  const DrapeProblem p = BuildDrapeProblem(s), p0 = BuildDrapeProblem(flat);
  const MatrixX3d d = p.mesh.xyz - p0.mesh.xyz;
  // Along u × v = (0, 1, 0) only.
  EXPECT_EQ(d.col(0).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(d.col(2).cwiseAbs().maxCoeff(), 0.0);
  // Its RMS over the free vertices is the amplitude (961 draws: within 10 %), pins not moved.
  double sum2 = 0;
  int free = 0;
  std::vector<char> pinned(p.mesh.num_vertices(), 0);
  for (int v : p.pinned_vertices) pinned[v] = 1;
  for (int v = 0; v < p.mesh.num_vertices(); ++v) {
    if (pinned[v]) {
      EXPECT_EQ(d(v, 1), 0.0) << "pinned vertex " << v;
      continue;
    }
    sum2 += d(v, 1) * d(v, 1);
    ++free;
  }
  EXPECT_NEAR(std::sqrt(sum2 / free), 2e-4, 0.1 * 2e-4);
  EXPECT_GT(p.pinned_vertices.size(), 0u);
  // The same seed, the same start; another seed, another; written back by SceneToJson.
  EXPECT_EQ(ImperfectionDisplacements(s.placement, 50), ImperfectionDisplacements(s.placement, 50));
  Scene other = s;
  other.placement.imperfection_seed = 8;
  EXPECT_NE(ImperfectionDisplacements(s.placement, 50),
            ImperfectionDisplacements(other.placement, 50));
  const Scene again = ParseScene(SceneToJson(s), "round trip");
  EXPECT_EQ(again.placement.imperfection_m, 2e-4);
  EXPECT_EQ(again.placement.imperfection_seed, 7u);
  EXPECT_NE(ErrorOf(R"({"solve": {"contact_edge_samples": 100}})")
                .find("solve.contact_edge_samples: must be ≤ 64"),
            std::string::npos);
  EXPECT_NE(ErrorOf(R"({"placement": {"imperfection_m": -1}})").find("placement.imperfection_m"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf(R"({"placement": {"imperfection_seed": -3}})").find("placement.imperfection_seed"),
      std::string::npos);
}

TEST(Scene, StretchMustBePositiveWhileShearAndBendingMayBeZero) {
  // A strip without stretch stiffness stretched from 0.145 to 0.76 m and "converged" on its step
  // tolerance with max |gradient| 80510 N.
  for (const char* key : {"stretch_u_N_m", "stretch_v_N_m"}) {
    const std::string e = ErrorOf(std::string(R"({"material": {")") + key + R"(": 0}})");
    EXPECT_NE(e.find(std::string("scene.json: material.") + key + ": must be > 0, got 0"),
              std::string::npos)
        << e;
  }
  const Scene s =
      ParseScene(R"({"material": {"shear_N_m": 0, "bend_u_Nm": 0, "bend_v_Nm": 0}})", "scene.json");
  EXPECT_EQ(s.material.shear_N_m, 0.0);
  EXPECT_EQ(s.material.bend_u_Nm, 0.0);
  EXPECT_EQ(s.material.bend_v_Nm, 0.0);
}

TEST(Scene, CoordinatesBeyondAKilometreAreRefusedNamingTheKey) {
  // origin_m [1e300, 0, 0] put every vertex on one double: 0 Newton iterations, "CONVERGENCE".
  const std::string e1 = ErrorOf(R"({"placement": {"origin_m": [1e300, 0, 0]}})");
  EXPECT_NE(e1.find("scene.json: placement.origin_m[0]: must be within ±1000 m, got 1e+300"),
            std::string::npos)
      << e1;
  EXPECT_NE(ErrorOf(R"({"pins": [{"offset_m": [0, -2e3, 0]}]})").find("pins[0].offset_m[1]"),
            std::string::npos);
  EXPECT_NE(ErrorOf(R"({"obstacles": [{"type": "sphere", "center_m": [0, 0, 5e3],
                        "radius_m": 0.1}]})")
                .find("obstacles[0].center_m[2]"),
            std::string::npos);
  EXPECT_NE(ErrorOf(R"({"obstacles": [{"type": "sphere", "center_m": [0, 0, 0],
                        "radius_m": 1e9}]})")
                .find("obstacles[0].radius_m: 1e+09 m is too large (must be ≤ 1000 m)"),
            std::string::npos);
  EXPECT_NE(ErrorOf(R"({"obstacles": [{"type": "box", "min_m": [-1e4, 0, 0],
                        "max_m": [1, 1, 1]}]})")
                .find("obstacles[0].min_m[0]"),
            std::string::npos);
  EXPECT_NE(ErrorOf(R"({"cloth": {"width_m": 1e5}})").find("cloth.width_m: 100000 m is too large"),
            std::string::npos);
  EXPECT_NE(ErrorOf(R"({"placement": {"origin_m": [0, 1e999, 0]}})").find("invalid JSON"),
            std::string::npos);  // not finite: the JSON parser refuses it
  EXPECT_NO_THROW(ParseScene(R"({"placement": {"origin_m": [999, -1000, 0]}})", "scene.json"));
}

/// The audit's cantilever strip (0.145 × 0.02 m in the x–z plane at y = 0) with `obstacles`.
Scene StripWith(const std::string& obstacles) {
  return ParseScene(R"({"cloth": {"width_m": 0.145, "height_m": 0.02, "spacing_m": 0.005},
    "placement": {"origin_m": [0, 0, 0], "u_axis": [1, 0, 0], "v_axis": [0, 0, -1]},
    "pins": [{"u_range_m": [0, 0.02]}], "obstacles": )" +
                        obstacles + "}",
                    "scene.json");
}

TEST(Scene, AnEquilibriumHeldDeepInsideAnObstacleIsNotConverged) {
  // A 1 m sphere around the strip: the solve "converged" 950 mm deep inside it, exit 0.
  const DrapeResult r =
      SolveDrape(StripWith(R"([{"type": "plane", "point_m": [0, -1, 0], "normal": [0, 1, 0]},
                               {"type": "sphere", "center_m": [0.07, 0, 0], "radius_m": 1}])"));
  EXPECT_FALSE(r.summary.IsSolutionUsable()) << r.summary.BriefReport();
  EXPECT_NE(r.summary.message.find("inside obstacles[1] (sphere)"), std::string::npos)
      << r.summary.message;
  EXPECT_NE(r.summary.message.find("held inside the solid"), std::string::npos)
      << r.summary.message;
  // Pins pushed 5 cm into a floor hold the clamp inside it.
  Scene pushed = StripWith(R"([{"type": "plane", "point_m": [0, 0, 0], "normal": [0, 1, 0]}])");
  pushed.pins[0].offset_m = Vector3d(0, -0.05, 0);
  const DrapeResult held = SolveDrape(pushed);
  EXPECT_FALSE(held.summary.IsSolutionUsable()) << held.summary.BriefReport();
  EXPECT_NE(held.summary.message.find("inside obstacles[0] (plane)"), std::string::npos)
      << held.summary.message;
  // A cloth free to leave is pushed out and rests on it (started 1 cm inside a box platform).
  const DrapeResult out = SolveDrape(StripWith(R"([{"type": "box", "min_m": [0.03, -0.1, -0.1],
                                                    "max_m": [0.2, 0.01, 0.1]}])"));
  EXPECT_TRUE(out.summary.IsSolutionUsable()) << out.summary.BriefReport();
  EXPECT_LT(out.summary.max_penetration_m, 1e-3);
  // The bundled scenes with obstacles still converge.
  for (const char* name : {"cantilever"}) {
    const Scene bundled = LoadScene(
        (testing::SourceDir() / "datasets" / "experiments" / (std::string(name) + ".json"))
            .string());
    EXPECT_TRUE(SolveDrape(bundled).summary.IsSolutionUsable()) << name;
  }
}

}  // namespace
}  // namespace drapelab::sim
