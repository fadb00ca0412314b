#pragma once
/// Static drape: the minimum of total energy (stretch + shear + bend + gravity + obstacle
/// penalties − external work) over the free vertices, pinned vertices eliminated. Newton's
/// method with per-element PSD-projected Hessians and a backtracking (Armijo) line search on the
/// total energy. Two tiers (STYLE.md): `SolveDrape(scene)` for one-off use beside the stateful
/// `DrapeSolver`, which keeps the sparsity pattern, the symbolic factorization and the last
/// numeric factorization so that fitting can differentiate the equilibrium by the implicit
/// function theorem, dx*/dθ = −H⁻¹ ∂(∇E)/∂θ (DESIGN.md).
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/cloth_mesh.h"
#include "core/material.h"
#include "core/types.h"
#include "sim/scene.h"

namespace drapelab::sim {

/// Everything a drape needs, independent of the scene file: the rest mesh (uv, and xyz as the
/// initial state / the pinned positions), which vertices are pinned, loads and obstacles.
struct DrapeProblem {
  ClothMesh mesh;  ///< rest uv (m); xyz = initial state, world frame (m)
  Material material;
  std::vector<int> pinned_vertices;  ///< sorted, unique vertex indices
  MatrixX3d pinned_xyz_m;            ///< #pinned×3 positions held, world frame, m
  Vector3d gravity_m_s2 = Vector3d(0.0, -9.81, 0.0);
  std::vector<Obstacle> obstacles;
  double contact_stiffness_N_m3 = 1e6;  ///< obstacle penalty per rest area, N/m³
  /// Contact points on each mesh edge besides its two vertices (sim/obstacles.h): 0 = vertices
  /// only. With none, an edge can pass through an obstacle's sharp rim between its vertices.
  int contact_edge_samples = 3;
  MatrixX3d external_force_N;  ///< optional N×3 nodal forces, N (empty = none)
  /// Optional attraction of vertex v to attraction_xyz_m.row(v) (world frame, m) with energy
  /// ½ k_v ‖x_v − a_v‖², k_v = attraction_stiffness_N_m[v] ≥ 0 (N/m; 0 = none). Both empty
  /// (none) or N rows. Used for continuation from data (fit: homotopy from the measurement).
  MatrixX3d attraction_xyz_m;
  Eigen::VectorXd attraction_stiffness_N_m;

  /// Throws InputError naming `what` when shapes, indices or values are invalid.
  void Validate(const std::string& what = "drape problem") const;
};

/// The problem of a scene: BuildRestMesh(scene), pins resolved from their (u,v) ranges
/// (ij pins are an InputError here, they need a measured mesh), gravity, obstacles.
DrapeProblem BuildDrapeProblem(const Scene& scene);
/// The problem on a given rest mesh (e.g. a measured grid: uv rest, xyz measured, ij labels):
/// range pins select by rest uv and are held at mesh.xyz + offset; ij pins select by mesh.ij
/// and are held at mesh.xyz (where measured; an unknown or invalid ij is an InputError).
DrapeProblem BuildDrapeProblem(const Scene& scene, const ClothMesh& rest_mesh);

enum class LinearSolverType { kCholmod = 0, kEigenLdlt, kConjugateGradient };
/// "cholmod", "eigen_ldlt", "pcg".
std::string ToString(LinearSolverType type);
/// Parses the names above; throws InputError listing them.
LinearSolverType LinearSolverTypeFromString(const std::string& name);

struct StaticSolverOptions {
  int max_iterations = 200;            ///< Newton iterations (≥ 1)
  double gradient_tolerance_N = 1e-9;  ///< converged when max |∂E/∂x| over free DOFs ≤ this, N
  /// Or when max |Δx| ≤ this · cloth size with max |∂E/∂x| ≤ 1000 × gradient_tolerance_N
  /// (rounding); with more force left a vanishing step ends the solve as not converged
  /// ("stalled").
  double relative_step_tolerance = 1e-12;
  int max_line_search_steps = 40;  ///< halvings before giving up (≥ 1)
  double armijo_c = 1e-4;          ///< sufficient-decrease constant, (0, 0.5)
  double max_step_fraction = 0.1;  ///< largest vertex move per iteration / cloth size (> 0)
  /// Globalisation options, both off by default because neither is a net win (measured in
  /// bench/results/sim.md): where the exact Hessian is indefinite (compression, folds forming),
  /// factorize H + μ·d̄·I (d̄ the mean |diagonal|) with the smallest μ ∈ {1e-8, …, 1e-2} that is
  /// positive definite, remembered and lowered ×10 after a full step / raised after a shortened
  /// one (Levenberg–Marquardt), instead of dropping to the projected Hessian. Two-corner hang
  /// 50²: tilt 20 183 → 99 Newton iterations, but tilt 0 5 → 148.
  bool shift_indefinite_hessian = false;
  /// After a full step is accepted, try 2, 4, … times it while the energy keeps decreasing
  /// (Armijo) and the step stays within max_step_fraction, at most this many doublings (≥ 0).
  /// 10: tilt-20 hang 50² 183 → 127 iterations, tilt 0 101² 7 → 10.
  int max_step_expansions = 0;
  LinearSolverType linear_solver = LinearSolverType::kCholmod;
  int num_threads = 2;  ///< assembly threads (≥ 1)
  /// Factorize the exact Hessian at the result (needed by SolveWithHessian and the derivatives;
  /// the one-off SolveDrape turns it off, saving one factorization).
  bool factorize_at_solution = true;
  /// Called after every Newton iteration that moved the cloth (progress on stderr in `drapelab
  /// simulate` and `synth`): the iteration (1-based), the energy, J, and max |∂E/∂x| over the
  /// free DOFs, N. May be empty.
  std::function<void(int iteration, double energy_J, double max_gradient_N)> progress;

  /// False (and a reason in *error when given) when a field is out of range.
  bool IsValid(std::string* error = nullptr) const;
};

enum class TerminationType {
  kConverged = 0,       ///< gradient (or step) tolerance reached
  kNoConvergence,       ///< max_iterations reached
  kLineSearchFailed,    ///< no decrease along the Newton direction
  kLinearSolverFailed,  ///< factorization failed even with regularisation
};
/// "CONVERGENCE", "NO_CONVERGENCE", "LINE_SEARCH_FAILED", "LINEAR_SOLVER_FAILED".
std::string ToString(TerminationType type);

struct StaticSolverSummary {
  TerminationType termination_type = TerminationType::kNoConvergence;
  std::string message;         ///< why it stopped
  int iterations = 0;          ///< Newton iterations taken
  int num_factorizations = 0;  ///< numeric factorizations (incl. regularised retries)
  double initial_energy_J = 0.0;
  double final_energy_J = 0.0;         ///< total energy at the result, J
  double final_gradient_norm_N = 0.0;  ///< max |∂E/∂x| over free DOFs at the result, N
  double max_penetration_m = 0.0;      ///< deepest vertex inside an obstacle, m
  double total_time_s = 0.0;
  double assembly_time_s = 0.0;
  double linear_solver_time_s = 0.0;

  bool IsSolutionUsable() const { return termination_type == TerminationType::kConverged; }
  /// One line: termination, iterations, energy, gradient norm, time.
  std::string BriefReport() const;
};

struct DrapeResult {
  ClothMesh mesh;  ///< rest uv; xyz = equilibrium, world frame, m
  StaticSolverSummary summary;
};

/// One-off static drape of a scene (options from the scene's `solve` where they apply:
/// max_iterations, gradient_tolerance_N, contact_stiffness_N_m3).
DrapeResult SolveDrape(const Scene& scene, const StaticSolverOptions& options = {});
DrapeResult SolveDrape(const DrapeProblem& problem, const StaticSolverOptions& options = {});

/// Stateful static solver for repeated drapes of one problem (fitting): the assembly pattern
/// and the symbolic factorization are built once; each Solve refactorizes numerically.
class DrapeSolver {
 public:
  /// Throws InputError when the problem or options are invalid.
  explicit DrapeSolver(const DrapeProblem& problem, const StaticSolverOptions& options = {});
  ~DrapeSolver();
  DrapeSolver(DrapeSolver&&) noexcept;
  DrapeSolver& operator=(DrapeSolver&&) noexcept;
  DrapeSolver(const DrapeSolver&) = delete;
  DrapeSolver& operator=(const DrapeSolver&) = delete;

  /// Minimises the energy for `material` from `warm_start_xyz_m` (N×3, m; pinned rows are
  /// replaced by the pinned positions). After it returns, xyz() is the result and the Hessian at
  /// xyz() (exact, unprojected where it is positive definite) is factorized for the calls below.
  StaticSolverSummary Solve(const Material& material, const MatrixX3d& warm_start_xyz_m);
  /// Same, from the last result (or the problem's initial xyz before the first solve).
  StaticSolverSummary Solve(const Material& material);

  const DrapeProblem& problem() const;
  /// N×3 current positions, m.
  const MatrixX3d& xyz() const;

  /// Free degrees of freedom: 3 per unpinned vertex, ordered by vertex then x,y,z.
  int num_free_dofs() const;
  /// Free-DOF index of (vertex, axis ∈ {0,1,2}), or −1 when the vertex is pinned.
  int FreeDofIndex(int vertex, int axis) const;
  /// Vertex of each free vertex slot (num_free_dofs()/3 entries).
  const std::vector<int>& free_vertices() const;

  /// Solves H y = rhs with the Hessian of the last Solve on the free DOFs (rhs, y: num_free_dofs).
  Eigen::VectorXd SolveWithHessian(const Eigen::VectorXd& rhs) const;
  /// ∂(∇E)/∂θ on the free DOFs at xyz() for the last material, N per unit of θ (SI unit of the
  /// parameter). The energy is linear in each stiffness, so this is ∇E_θ / θ.
  Eigen::VectorXd ParameterGradientDerivative(MaterialParameter parameter) const;
  /// dx*/dθ = −H⁻¹ ∂(∇E)/∂θ on the free DOFs, m per unit of θ.
  Eigen::VectorXd EquilibriumDerivative(MaterialParameter parameter) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace drapelab::sim
