#pragma once
/// One experiment of a fit: a scene (boundary conditions, gravity, obstacles, the simulation
/// mesh) and the mesh measured from it; the model simulates the static drape for a material and
/// returns the simulated surface at the measured (u,v) together with its derivatives by the
/// implicit function theorem (DESIGN.md "Fitting"):
///   dx*/dθ = −H⁻¹ ∂(∇E)/∂θ,   d s_p/dθ = Σ_k w_pk dx*_k/dθ,
/// where s_p is the simulated point at the rest (u,v) of measured vertex p, interpolated with
/// the barycentric weights w_pk of the rest simulation triangle that contains it.
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/cloth_mesh.h"
#include "core/material.h"
#include "core/types.h"
#include "fit/surface_sampler.h"
#include "sim/scene.h"
#include "sim/static_solver.h"

namespace drapelab::fit {

/// A scene together with the mesh measured from it (uv rest, xyz in the scene's world frame —
/// for a capture, the left camera frame, so the scene's placement/gravity are in that frame).
struct FitExperiment {
  std::string name = "experiment";  ///< used in messages and reports (e.g. the file name)
  sim::Scene scene;
  ClothMesh measured;
  /// Stereo noise model (optional): the centre of the camera that measured the mesh, in the same
  /// frame (the origin when the mesh is in the left camera frame). Stereo depth errors lie along
  /// the line of sight and are several times the errors across it (the demo's render: 0.91 mm
  /// along, 0.23 mm across); with a camera centre each residual's component along the line of
  /// sight is multiplied by `across_over_along_noise`, the components across it are kept (m).
  std::optional<Vector3d> camera_center_m;
  double across_over_along_noise = 0.25;
};

/// Where the pins of the simulation are held.
enum class PinPlacement {
  /// Each range pin of the scene is a rigid group: its scene geometry (placement + offset) is
  /// moved by the rigid transform that best aligns it (least squares, Kabsch/Umeyama without
  /// scale) to the measured surface at the pinned (u,v). Robust to measurement noise, keeps a
  /// clamp straight. A one-vertex group is simply translated onto the measurement.
  kRigidPerPin = 0,
  /// Every pinned vertex at the measured surface at its (u,v) (noise goes into the pins).
  kMeasuredPerVertex,
  /// As in the scene file (placement + offset), ignoring the measurement.
  kScene,
};
/// "rigid", "measured", "scene".
std::string ToString(PinPlacement placement);
PinPlacement PinPlacementFromString(const std::string& name);

struct DrapeModelOptions {
  PinPlacement pin_placement = PinPlacement::kRigidPerPin;
  /// kRigidPerPin: measured pin vertices farther than this from the aligned pin shape are
  /// dropped from the alignment (false corners), m.
  double pin_outlier_threshold_m = 0.004;
  /// kRigidPerPin: when the median distance between the measured surface
  /// at the pinned (u,v) (where it covers them) and the scene's pin positions is at most this,
  /// the scene is taken to be in the measurement's frame already and every pin is held where the
  /// scene puts it: a clip's known position is more accurate than the measurement of the
  /// crumpled cloth next to it (noise, and interpolation between grid nodes across the gathers
  /// at the clip, 1.6 mm in the turned seed hang), and a few mm of error in the clips' spacing can
  /// put the model's equilibrium at the true material on another fold branch. 0 disables, m.
  double pin_scene_tolerance_m = 0.004;
  /// Warm-start each drape from the previous equilibrium (fast). False: start every drape from
  /// the initial state (the measured surface), which keeps the solves on the measured branch when
  /// the drape has several equilibria (folds: a two-corner hang), at more Newton iterations.
  bool warm_start_from_previous = true;
  /// Branch tracking of warm-started solves: when the equilibrium lands farther than this (max over
  /// vertices, m) from its first-order prediction x₀ + Σ dx*/dθ Δθ, the drape is solved again from
  /// the initial state and the equilibrium with the smaller robust misfit to the measurement
  /// (Σ min(‖s − y‖², scale²)) is kept. 0 turns it off.
  double branch_jump_threshold_m = 0.003;
  double branch_misfit_scale_m = 0.005;
  /// Start the first drape from the measured surface (interpolated onto the simulation vertices
  /// where the measurement covers them) instead of the flat rest placement.
  bool initial_state_from_measurement = true;
  /// Homotopy from the data for every solve "from the initial state" (the first drape, fallbacks,
  /// branch checks): the drape is relaxed with an added attraction ½ λ Σ_v w_v ‖x_v − y_v‖² of
  /// each free simulation vertex covered by the measurement to the measured surface at its (u,v)
  /// (y_v, the initial state), for each λ of this decreasing list (N/m per vertex), each
  /// warm-started from the previous; w_v = min(1, homotopy_huber_m / ‖x_v − y_v‖) from the
  /// state before that stage (robust: an outlier pulls with at most λ·huber). The last stage
  /// (λ = 0, the model itself) starts from the result. Empty: relax directly from the initial
  /// state. Follows the fold branch the measured surface as a whole selects instead of the basin
  /// the noisy surface happens to lie in.
  /// Default: from 10 N/m (≫ the bending stiffness per vertex, B/h² ≈ 0.025 N/m at 2 cm, and the
  /// weight of a vertex, ~1e-3 N per mm) down by factors of 10 to 1e-4 N/m.
  std::vector<double> homotopy_stiffness_N_m = {10.0, 1.0, 0.1, 0.01, 1e-3, 1e-4};
  double homotopy_huber_m = 0.005;
  /// Gross outliers among the measured vertices are left out of the initial state and the pin
  /// placement: a valid vertex more than half of whose measured edges differ from their rest (uv)
  /// length by more than this, m (cloth hardly stretches; 1 mm noise per coordinate gives
  /// σ ≈ 1.4 mm per edge).
  double initial_state_outlier_edge_error_m = 0.006;
  /// Static solver settings of every drape of the fit (sim's tolerance 1e-9 N; 100 iterations,
  /// after which the polish below takes over: sim's Newton converges linearly in its last
  /// iterations while per-element Hessians are projected).
  sim::StaticSolverOptions static_solver = DefaultStaticSolverOptions();

  /// When a drape solve stops without converging but with max |∇E| below polish_below_gradient_N,
  /// up to max_polish_steps full Newton steps on the exact Hessian are taken (then re-solved).
  int max_polish_steps = 4;
  double polish_below_gradient_N = 1e-5;

  static sim::StaticSolverOptions DefaultStaticSolverOptions() {
    sim::StaticSolverOptions o;
    o.gradient_tolerance_N = 1e-9;
    o.max_iterations = 100;
    return o;
  }

  bool IsValid(std::string* error = nullptr) const;
};

/// Throws InputError naming `what` (e.g. the measured file) when the valid vertices of
/// `measured` do not span a surface: all of them within a tiny distance of one point, or of one
/// line. Tiny is max(1 µm, 1e-3 × the same spread of their rest (u,v)): the RMS distance of the
/// points from their centroid (one point) or from their least-squares line (the second singular
/// value of the centred points / √N). A cloth cannot be folded onto a line or a point, and such
/// a mesh (every xyz zero, or one position repeated) collapses the drape the fit starts from: the
/// equilibrium is singular and its derivatives are not finite. Fewer than 3 valid vertices are
/// refused too; meshes without any pass (other checks name them).
void CheckMeasuredSpread(const ClothMesh& measured, const std::string& what);

/// The simulation side of one experiment, stateful for repeated solves (warm starts, cached
/// factorization). Not thread-safe.
class DrapeModel {
 public:
  /// Builds the simulation mesh (sim::BuildRestMesh, the scene's cloth spacing), resolves the pins
  /// (range pins by sim::BuildDrapeProblem, placed per options.pin_placement; ij pins at the
  /// measured position of that grid vertex, on the simulation vertex at its (u,v), which must lie
  /// within a quarter spacing) and locates every valid measured vertex in the rest simulation
  /// mesh. Throws InputError naming the experiment when the measurement does not fit the scene.
  DrapeModel(const FitExperiment& experiment, const DrapeModelOptions& options = {});
  ~DrapeModel();
  DrapeModel(DrapeModel&&) noexcept;
  DrapeModel& operator=(DrapeModel&&) noexcept;

  const std::string& name() const;
  /// Number of measured vertices used as residuals (valid and inside the simulated cloth).
  int num_measurements() const;
  /// Index in the measured mesh of each measurement.
  const std::vector<int>& measured_vertices() const;
  /// num_measurements×3 measured positions, m.
  const MatrixX3d& measured_xyz() const;
  /// The problem handed to the solver (mesh, pins as resolved, gravity of the scene).
  const sim::DrapeProblem& problem() const;
  /// The nominal gravity of the scene, m/s².
  const Vector3d& scene_gravity_m_s2() const;
  /// Warnings collected while building (e.g. measured vertices outside the simulated cloth).
  const std::vector<std::string>& warnings() const;

  /// Static drape for `material` and gravity `gravity_m_s2` (world frame), warm-started from the
  /// last usable equilibrium (and, if that fails, once more from the initial state). A new
  /// gravity rebuilds the solver (its problem changes).
  sim::StaticSolverSummary Solve(const Material& material, const Vector3d& gravity_m_s2);
  /// num_measurements×3 simulated points at the measured (u,v) after the last Solve, m.
  MatrixX3d SimulatedAtMeasurements() const;
  /// N×3 equilibrium of the last Solve on the simulation mesh, m.
  const MatrixX3d& equilibrium_xyz() const;
  /// The simulation rest mesh (uv) with xyz = last equilibrium.
  ClothMesh EquilibriumMesh() const;

  /// d s/dθ after the last Solve: 3·num_measurements vector (point-major, x,y,z), m per SI unit of
  /// the parameter. Costs one back-substitution with the cached factorization.
  Eigen::VectorXd MeasurementDerivative(MaterialParameter parameter) const;
  /// d s/dg: 3·num_measurements × 3, m per (m/s²) of each gravity component. The gravity energy
  /// is −Σ m_i g·x_i with lumped masses m_i = ρ Σ_t ā_t/3 over the triangles at vertex i, so
  /// ∂(∇E)/∂g_a = −m_i e_a.
  Eigen::MatrixXd MeasurementGravityDerivative() const;

  int num_solves() const;
  /// Per measurement, the 3×3 weight applied to its residual (identity without a camera centre).
  const std::vector<Matrix3d>& measurement_weights() const;
  /// Warm-started solves that jumped (see branch_jump_threshold_m), and how many of them were
  /// replaced by the solve from the initial state.
  int num_branch_jumps() const;
  int num_branch_switches() const;
  /// Σ_p min(‖s_p − y_p‖², branch_misfit_scale²) after the last Solve, m².
  double MeasurementMisfit() const;
  /// Measured vertices flagged as gross outliers (left out of the initial state and the pins).
  int num_initial_outliers() const;
  /// True when the measured pins agreed with the scene's within pin_scene_tolerance_m, so the
  /// pins are held where the scene puts them (pin_placement kRigidPerPin only).
  bool pins_at_scene() const;

  /// Measured-branch check after a Solve (material and gravity as in that Solve): the drape is
  /// solved again from the initial state (the measured surface); when that equilibrium's robust
  /// misfit (MeasurementMisfit, m²) is lower than the current one's by more than the fraction
  /// `min_improvement` of it, it becomes the current equilibrium (factorization included) and
  /// true is returned; otherwise the current equilibrium is restored (its re-solve converges in
  /// 0 Newton iterations) and false is returned. Use: warm-started solves continue the fold the
  /// first drape fell into at the starting material, which need not be the measured one.
  bool SwitchToMeasuredBranch(const Material& material, const Vector3d& gravity_m_s2,
                              double min_improvement = 1e-3);
  /// Changes DrapeModelOptions::warm_start_from_previous after construction.
  void set_warm_start_from_previous(bool warm);
  bool warm_start_from_previous() const;

 private:
  /// The start of a solve "from the initial state": initial_xyz, or the homotopy's result.
  MatrixX3d ColdStart(const Material& material, const Vector3d& gravity_m_s2);
  sim::StaticSolverSummary PolishedSolve(const Material& material, const Vector3d& gravity_m_s2,
                                         const MatrixX3d& start_xyz);
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace drapelab::fit
