#pragma once
/// Scene description of DESIGN.md ("scene.json"): cloth size, material, placement, pins,
/// gravity, obstacles and the kind of solve. Every key is SI with its unit in the name; the
/// full list with defaults is in docs/scene.md. nlohmann_json stays private to sim/scene.cpp.
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "core/cloth_mesh.h"
#include "core/material.h"
#include "core/types.h"

namespace drapelab::sim {

/// The cloth's rest outline: the rectangle, or the disc inscribed in it (a Cusick specimen).
enum class ClothShape { kRectangle = 0, kDisc };

/// `cloth`: the rest rectangle u ∈ [0, width_m], v ∈ [0, height_m], meshed at spacing_m; with
/// `"shape": "disc"` the disc of diameter width_m (= height_m) inscribed in it (BuildRestMesh).
struct ClothSpec {
  double width_m = 0.42;    ///< extent along u (warp), m
  double height_m = 0.50;   ///< extent along v (weft), m
  double spacing_m = 0.01;  ///< target vertex spacing, m (ClothMesh::FromRectangle)
  ClothShape shape = ClothShape::kRectangle;
};

/// `placement`: the flat rest rectangle in the world frame, x = origin + u·u_axis + v·v_axis.
/// The axes are normalised when parsed; they must be non-zero and not parallel.
/// A corner folded over the front in the placed (initial) state: the cloth beyond the
/// perpendicular bisector of corner → target (rest uv) is rolled over a half cylinder of radius
/// r towards the front (u_axis × v_axis) and laid back flat at 2r, mirrored across that line —
/// an isometry of the flat placement, no stretch and no interpenetration. The static solve
/// starts from it (it has no self-collision, so a fold can only be reached from a folded start);
/// pins are still placed on the unfolded cloth (rest position + offset).
struct FoldSpec {
  Vector2d corner_uv_m = Vector2d::Zero();  ///< the point folded over (rest uv), m
  Vector2d target_uv_m = Vector2d::Zero();  ///< where it is laid (rest uv), m
  double roll_radius_m = 0.004;             ///< radius of the crease, m
};

struct Placement {
  Vector3d origin_m = Vector3d::Zero();  ///< world position of (u,v) = (0,0), m
  Vector3d u_axis = Vector3d::UnitX();   ///< unit direction of u in the world frame
  Vector3d v_axis = Vector3d::UnitY();   ///< unit direction of v in the world frame
  std::optional<FoldSpec> fold;          ///< `placement.fold`: initial state folded over
  /// RMS of a random displacement of the initial state's vertices along the placement's normal
  /// (u_axis × v_axis), m (0: none). A flat start on a symmetric mesh and support keeps the
  /// solve in the symmetric configurations (a square mesh on a round disk: 4 or 8 Cusick nodes
  /// only); an imperfection lets it leave them, as a real specimen's does. Pins are not moved.
  double imperfection_m = 0.0;
  /// Seed of that displacement (the same seed, the same start on every platform: std::mt19937
  /// and a Box–Muller transform of its raw output).
  unsigned imperfection_seed = 1;
};

/// The initial-state displacements of `placement.imperfection_m` for `num_vertices` vertices, m
/// along the placement's normal (zero when imperfection_m is 0).
Eigen::VectorXd ImperfectionDisplacements(const Placement& placement, int num_vertices);

/// One entry of `pins`. A range pin holds every vertex whose rest (u,v) lies within both ranges
/// (inclusive, to within a quarter spacing; a missing range means all of [0, width]/[0, height]),
/// at its placed rest position + offset_m. An ij pin (for `fit`) holds the mesh vertices with
/// those grid indices where they are in the mesh given to BuildDrapeProblem (measured).
struct PinSpec {
  std::optional<Vector2d> u_range_m;     ///< [u_min, u_max], m
  std::optional<Vector2d> v_range_m;     ///< [v_min, v_max], m
  Vector3d offset_m = Vector3d::Zero();  ///< displacement of the pinned vertices, world frame, m
  std::vector<std::array<int, 2>> ij;    ///< grid intersections (i, j); empty for a range pin
};

enum class ObstacleType { kPlane = 0, kSphere, kBox, kDisk };
/// "plane", "sphere", "box", "disk".
std::string ToString(ObstacleType type);

/// One entry of `obstacles`: a rigid solid the cloth cannot enter (smooth one-sided penalty,
/// sim/obstacles.h). Fields not used by the type keep their defaults.
///  - plane:  the half-space below the plane through point_m with unit `normal` (cloth stays on
///            the normal side).
///  - sphere: ball of radius_m around center_m.
///  - box:    axis-aligned box [min_m, max_m].
///  - disk:   a flat round plate (Cusick drape table): cylinder of radius_m around the axis
///            `normal` through center_m, its top face through center_m, thickness_m below it.
struct Obstacle {
  ObstacleType type = ObstacleType::kPlane;
  Vector3d point_m = Vector3d::Zero();   ///< plane: a point on it, m
  Vector3d normal = Vector3d::UnitY();   ///< plane/disk: unit normal (towards the free side)
  Vector3d center_m = Vector3d::Zero();  ///< sphere/disk centre, m
  double radius_m = 0.0;                 ///< sphere/disk radius, m
  Vector3d min_m = Vector3d::Zero();     ///< box lower corner, m
  Vector3d max_m = Vector3d::Zero();     ///< box upper corner, m
  double thickness_m = 0.005;            ///< disk: plate thickness below the top face, m
};

enum class SolveMode { kStatic = 0, kDynamic };
/// "static", "dynamic".
std::string ToString(SolveMode mode);

/// `solve`: what `drapelab simulate` does with the scene, and the solver settings. Keys not in
/// the file keep these defaults (docs/scene.md).
struct SolveSpec {
  SolveMode mode = SolveMode::kStatic;
  double dt_s = 1.0 / 30.0;          ///< dynamic: time step, s
  int steps = 100;                   ///< dynamic: number of time steps
  int frame_every = 1;               ///< dynamic: write every k-th step as a frame
  double damping_mass_1_s = 0.5;     ///< dynamic: Rayleigh mass damping α, 1/s (force −α M v)
  double damping_stiffness_s = 0.0;  ///< dynamic: Rayleigh stiffness damping β, s (force −β K v)
  double contact_stiffness_N_m3 = 1e6;  ///< obstacle penalty stiffness per rest area, N/m³
  int contact_edge_samples = 3;         ///< contact points per mesh edge besides its vertices
  int max_iterations = 200;             ///< static: Newton iterations
  double gradient_tolerance_N = 1e-9;   ///< static: converged when max |∇E| per DOF ≤ this, N
};

/// A parsed scene.json.
struct Scene {
  ClothSpec cloth;
  Material material;
  Placement placement;
  std::vector<PinSpec> pins;
  Vector3d gravity_m_s2 = Vector3d(0.0, -9.81, 0.0);  ///< world frame, m/s²
  std::vector<Obstacle> obstacles;
  SolveSpec solve;
  /// Raw JSON text of the optional top-level `pattern` and `cameras` objects (used by
  /// `drapelab synth`; sim does not interpret them). Empty when absent.
  std::string pattern_json;
  std::string cameras_json;
};

/// Reads and parses a scene file. Throws InputError naming the file when it cannot be read or
/// the JSON is invalid (see ParseScene).
Scene LoadScene(const std::string& path);

/// Parses scene JSON text; `what` names the source in messages (e.g. the file path). Unknown
/// keys, keys without/with the wrong unit, wrong types, non-finite or out-of-range values are
/// InputErrors naming the key path, e.g.
///   "scene.json: material.bend_u: unknown key (did you mean bend_u_Nm?)".
Scene ParseScene(const std::string& json_text, const std::string& what = "scene");

/// The scene as JSON text (same keys as the file; pattern/cameras copied verbatim).
std::string SceneToJson(const Scene& scene);

/// The rest mesh of the scene's cloth: ClothMesh::FromRectangle(width, height, spacing) with
/// xyz = origin + u·u_axis + v·v_axis (world frame, m). A disc keeps the rectangle's triangles
/// whose centroids lie inside it, with the vertices outside moved radially onto its edge
/// (TrimToDisc); rest uv stay in the rectangle's frame.
ClothMesh BuildRestMesh(const Scene& scene);

/// The triangles of `mesh` whose rest centroids lie within radius_m of centre_uv_m, their
/// vertices (reindexed, in their order) and, for those beyond the radius, rest uv moved radially
/// onto the circle. Throws InputError when no triangle is left.
ClothMesh TrimToDisc(const ClothMesh& mesh, const Vector2d& centre_uv_m, double radius_m);

/// World position (m) of the rest point uv_m (m) in the placed initial state: origin + u·u_axis +
/// v·v_axis, with `fold` applied when there is one (see FoldSpec).
Vector3d PlacedPosition(const Placement& placement, const Vector2d& uv_m);

/// The placed initial state: BuildRestMesh's xyz with placement.fold applied (PlacedPosition;
/// unchanged without one). World frame, m; uv rest.
ClothMesh BuildPlacedMesh(const Scene& scene);

/// Largest coordinate a scene may give (|x| of a position, a length or an offset), m. Positions
/// beyond it are not a cloth experiment in metres (1e300 m collapsed every vertex onto one value
/// of double precision, and the solve "converged" in 0 iterations); ParseScene refuses them.
inline constexpr double kMaxSceneCoordinate_m = 1e3;

}  // namespace drapelab::sim
