#pragma once
/// Implicit (backward) Euler dynamics on the energies of the static solver (Baraff & Witkin
/// 1998 §4–5), with Rayleigh damping. A step minimises the incremental potential
///   Φ(x) = ½ h⁻² ‖x − x_n − h v_n‖²_M + ½ α h⁻¹ ‖x − x_n‖²_M + ½ β h⁻¹ (x − x_n)ᵀ K (x − x_n) +
///   E(x)
/// (M lumped masses, K the PSD-projected Hessian of E at the current iterate, α = damping_mass_1_s,
/// β = damping_stiffness_s), whose stationarity is M (v_{n+1} − v_n)/h = f(x_{n+1}) − (αM + βK)
/// v_{n+1}. One Newton iteration from x_n is exactly Baraff–Witkin's linearised step
///   (M + h(αM + βK) + h²K) Δv = h (f_n − (αM + βK + hK) v_n);
/// more iterations (newton_iterations > 1) solve the backward Euler step fully.
#include <memory>
#include <string>

#include "core/types.h"
#include "sim/multigrid.h"
#include "sim/static_solver.h"

namespace drapelab::sim {

struct DynamicsOptions {
  double time_step_s = 1.0 / 30.0;   ///< h, s
  double damping_mass_1_s = 0.5;     ///< α, 1/s
  double damping_stiffness_s = 0.0;  ///< β, s
  int newton_iterations = 1;         ///< per step (1 = Baraff–Witkin linearised step)
  LinearSolverType linear_solver = LinearSolverType::kCholmod;  // measured: bench/results/sim.md
  /// PCG (linear_solver = kConjugateGradient, block-Jacobi, relative tolerance): measured on a
  /// 100×100 sheet at 30 Hz, a Baraff–Witkin-style loose solve (tolerance 1e-2, 30 iterations)
  /// costs 0.07 factorizations per step but gained energy (its warm start does work, see
  /// inexact_step), and an accurate one needs > 500 iterations (> 1 factorization). The default is
  /// kCholmod with inexact_step below: PCG with a multigrid preconditioner, stopped by the step's
  /// own error and energy bounds, and CHOLMOD where PCG does not get there (bench/results/sim.md).
  /// With linear_solver = kCholmod, for every step the inexact step does not solve: keep the
  /// last Cholesky factorization and use it as the preconditioner of a PCG on the current step's
  /// exact system (the matrix changes slowly between steps); refactorize only when PCG does not
  /// reach reuse_relative_tolerance within reuse_max_iterations (or, after 3 iterations, its
  /// convergence rate shows it will not). The tolerance is tight, so the step is as accurate as the
  /// direct solve (the energy tests pass unchanged). After a failed attempt the next 1, 2, 4, … 32
  /// solves skip straight to a factorization (back-off). Measured (bench/results/sim.md): a
  /// fast-swinging sheet changes its matrix too much per step (PCG reaches only ~7e-2 in 30
  /// iterations), so it costs the same as refactorizing or more (still no reuse 5 s after release
  /// at α = 0.5/s); a sheet settling to rest (α = 2/s) needs 8 factorizations in 300 steps
  /// (tests/sim/dynamics_test).
  bool reuse_factorization = false;  // off by default: not faster on the benchmarked swinging sheet
  int reuse_max_iterations = 10;     ///< PCG iterations before refactorizing (≥ 1)
  double reuse_relative_tolerance = 1e-10;  ///< stop when ‖r‖ ≤ this · ‖b‖
  /// With linear_solver = kCholmod: solve each step's system by conjugate gradients
  /// preconditioned with one V-cycle of smoothed-aggregation multigrid (sim/multigrid.h; the
  /// hierarchy is rebuilt every step from the current matrix and positions, the aggregates once),
  /// to multigrid_relative_tolerance; a step whose PCG does not converge within
  /// multigrid_max_iterations falls back to the CHOLMOD factorization (so a step is always as
  /// accurate as the direct one: on a swinging 40² sheet the trajectory stays within 3e-10 m of
  /// CHOLMOD's, tests/sim/dynamics_test). Off by default, chosen by measurement
  /// (bench/results/sim.md, 13 Dec): on the benchmarked 100² sheet 5 steps after release it takes
  /// 74 PCG iterations a step, 1.15 factorization-times against 1.05 for CHOLMOD in the same run
  /// (plain aggregation: > 100 iterations), and once the sheet has folded (150 steps) it no
  /// longer converges in 100 iterations and falls back (1.49). The cloth's near-null space is
  /// larger than the 6 rigid modes per aggregate (shear 50 N/m against stretch 2000 N/m,
  /// compressed triangles projected to zero stretch stiffness), see bench/results/sim.md.
  bool multigrid_pcg = false;
  double multigrid_relative_tolerance = 1e-8;  ///< stop when ‖r‖ ≤ this · ‖b‖
  int multigrid_max_iterations = 100;          ///< before falling back to CHOLMOD (≥ 1)
  MultigridOptions multigrid;                  ///< hierarchy options
  /// Inexact step (the default; used with linear_solver = kCholmod and newton_iterations = 1 —
  /// with more Newton iterations, the full backward Euler step, every solve is exact): the step's
  /// linear system A d = b is solved by PCG (preconditioner below) only as far as the step's own
  /// accuracy and energy balance need. The residual r = b − A d is a force (N) the truncated solve
  /// leaves unbalanced; PCG stops at the first iterate with, for η = inexact_fraction,
  ///   accuracy: the solve's error e in the mass norm, ‖e‖_M ≤ h/√(1 + αh) ‖e‖_A
  ///     (A ≥ (1/h² + α/h) M), at most η of backward Euler's own local error ≈ ½ h ‖Δv‖_M
  ///     (Δv = v_{n+1} − v_n; as ODE codes tie the linear tolerance to the local error test, e.g.
  ///     SUNDIALS CVODE's 0.05). ‖e‖²_A is the smaller of the rigorous bound
  ///     h²/(1 + αh) ‖r‖²_{M⁻¹} and CG's estimate, the tail of its energy decrements α_j r_jᵀz_j
  ///     extrapolated geometrically from the slowest ratio of the last four (none while CG
  ///     stagnates; Hestenes & Stiefel 1952, Strakoš & Tichý 2002);
  ///   energy: |r·d| ≤ η D, D = hα‖v_{n+1}‖²_M + ½‖Δv‖²_M + ½ dᵀKd, the energy the step
  ///     dissipates in its quadratic model; r·d is the work of the residual force, so the step
  ///     keeps at least (1 − η) of that dissipation (for CG from d = 0 the work is zero by
  ///     Galerkin orthogonality; the warm start is what makes it non-zero).
  /// The multigrid is set up anew every step (reusing it for k > 1 steps was measured slower: the
  /// swinging sheet's matrix changes too much). A step that does not pass within
  /// inexact_max_iterations falls back to the CHOLMOD factorization. Measured:
  /// bench/results/sim.md.
  bool inexact_step = true;
  double inexact_fraction = 0.1;    ///< η in (0, 1)
  int inexact_max_iterations = 60;  ///< PCG iterations before falling back (≥ 1)
  enum class StepPreconditioner { kBlockJacobi, kMultigrid };
  StepPreconditioner inexact_preconditioner = StepPreconditioner::kMultigrid;
  /// The inexact step's multigrid: plain (unsmoothed) aggregation, measured cheaper per step than
  /// smoothed aggregation at this loose accuracy (bench/results/sim.md).
  MultigridOptions inexact_multigrid = [] {
    MultigridOptions o;
    o.smooth_prolongator = false;
    return o;
  }();
  double cg_relative_tolerance = 1e-6;  ///< PCG stop, relative residual
  int cg_max_iterations = 2000;         ///< PCG iterations per solve
  int num_threads = 2;                  ///< assembly threads

  bool IsValid(std::string* error = nullptr) const;
};

struct StepSummary {
  int newton_iterations = 0;
  int linear_iterations = 0;        ///< PCG iterations summed over the Newton iterations
  int numeric_factorizations = 0;   ///< Cholesky factorizations done in this step (0 for PCG)
  double kinetic_energy_J = 0.0;    ///< after the step
  double potential_energy_J = 0.0;  ///< E(x_{n+1}) (elastic + gravity + contact), J
  double max_penetration_m = 0.0;
  double wall_time_s = 0.0;
};

class ImplicitEulerIntegrator {
 public:
  /// Starts at rest at problem.mesh.xyz (pinned rows at the pinned positions). Throws InputError
  /// for an invalid problem or options.
  ImplicitEulerIntegrator(const DrapeProblem& problem, const DynamicsOptions& options = {});
  ~ImplicitEulerIntegrator();
  ImplicitEulerIntegrator(const ImplicitEulerIntegrator&) = delete;
  ImplicitEulerIntegrator& operator=(const ImplicitEulerIntegrator&) = delete;

  /// Advances by one time step.
  StepSummary Step();

  /// Restarts from positions xyz_m (N×3, m) and velocities velocity_m_s (N×3, m/s); the pinned
  /// rows are set to their pins and zero velocity. The solvers' warm start becomes the constant-
  /// velocity guess h v. Throws InputError for wrong shapes or non-finite values.
  void SetState(const MatrixX3d& xyz_m, const MatrixX3d& velocity_m_s);

  const MatrixX3d& xyz() const;           ///< N×3 positions, m
  const MatrixX3d& velocity_m_s() const;  ///< N×3 velocities, m/s
  double time_s() const;
  int num_steps() const;
  /// Lumped mass of each vertex, kg (N; the areal density times a third of the incident
  /// triangles' rest area).
  const Eigen::VectorXd& lumped_mass_kg() const;
  /// ½ vᵀ M v, J.
  double KineticEnergy_J() const;
  /// E(x), J (gravity measured from the problem's initial xyz).
  double PotentialEnergy_J() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace drapelab::sim
