#include "sim/dynamics.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <vector>

#include "core/error.h"
#include "sim/cloth_energy.h"
#include "sim/linear_solver.h"

namespace drapelab::sim {

bool DynamicsOptions::IsValid(std::string* error) const {
  auto fail = [error](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(std::isfinite(time_step_s) && time_step_s > 0)) return fail("time_step_s must be > 0");
  if (!(damping_mass_1_s >= 0) || !std::isfinite(damping_mass_1_s))
    return fail("damping_mass_1_s must be ≥ 0");
  if (!(damping_stiffness_s >= 0) || !std::isfinite(damping_stiffness_s))
    return fail("damping_stiffness_s must be ≥ 0");
  if (newton_iterations < 1) return fail("newton_iterations must be ≥ 1");
  if (!(cg_relative_tolerance > 0 && cg_relative_tolerance < 1))
    return fail("cg_relative_tolerance must be in (0, 1)");
  if (cg_max_iterations < 1) return fail("cg_max_iterations must be ≥ 1");
  if (num_threads < 1) return fail("num_threads must be ≥ 1");
  if (reuse_max_iterations < 1) return fail("reuse_max_iterations must be ≥ 1");
  if (!(reuse_relative_tolerance > 0 && reuse_relative_tolerance < 1))
    return fail("reuse_relative_tolerance must be in (0, 1)");
  if (!(multigrid_relative_tolerance > 0 && multigrid_relative_tolerance < 1))
    return fail("multigrid_relative_tolerance must be in (0, 1)");
  if (multigrid_max_iterations < 1) return fail("multigrid_max_iterations must be ≥ 1");
  if (!(inexact_fraction > 0 && inexact_fraction < 1))
    return fail("inexact_fraction must be in (0, 1)");
  if (inexact_max_iterations < 1) return fail("inexact_max_iterations must be ≥ 1");
  std::string mg_error;
  if (!multigrid.IsValid(&mg_error)) return fail("multigrid: " + mg_error);
  if (!inexact_multigrid.IsValid(&mg_error)) return fail("inexact_multigrid: " + mg_error);
  return true;
}

namespace {

/// Solves A d = b by conjugate gradients preconditioned with the solver's (older) Cholesky
/// factorization P ≈ A. True when ‖b − A d‖ ≤ reuse_relative_tolerance · ‖b‖ within
/// reuse_max_iterations; false (d unusable) otherwise, and the caller refactorizes. Adds the PCG
/// iterations to *iterations.
bool PreconditionedSolve(const SparseSymmetricSolver& P, const DynamicsOptions& options,
                         const SymmetricCsc& A, const Eigen::VectorXd& b, Eigen::VectorXd& d,
                         PcgWork& m, int* iterations) {
  const double bnorm = b.norm();
  d.setZero(b.size());
  if (bnorm == 0.0) return true;
  const double target = options.reuse_relative_tolerance * bnorm;
  const int max_iterations = options.reuse_max_iterations;
  m.r = b;
  auto stop = [&](const PcgIteration& it) {
    const double residual = it.r.norm();
    if (residual <= target) return PcgStop::kConverged;
    // After three iterations, extrapolate the mean convergence rate so far; give up early when
    // it cannot reach the target within the budget (a fast-moving sheet: P is a poor fit of A).
    if (it.k == 3) {
      const double rate = std::cbrt(residual / bnorm);
      if (!(residual * std::pow(rate, max_iterations - 3) <= target)) return PcgStop::kGiveUp;
    }
    return PcgStop::kContinue;
  };
  const PcgOutcome pcg = RunPcg(
      MultiplyBy(A), [&](const Eigen::VectorXd& r, Eigen::VectorXd& z) { P.Solve(r, z); }, stop,
      max_iterations, d, m);
  *iterations += pcg.iterations;
  return pcg.converged;
}

/// The stopping test of DynamicsOptions::inexact_step for the first Newton iteration of a step
/// (d = x_{n+1} − x_n on the free DOFs), see dynamics.h.
struct InexactStepTest {
  double h = 0, alpha = 0, beta = 0, eta = 0;
  const Eigen::VectorXd* dof_mass = nullptr;  // kg per free DOF
  const Eigen::VectorXd* v_n = nullptr;       // m/s per free DOF

  /// True when the iterate d with residual r = b − A d and error estimate ‖e‖²_A ≈ error_a2
  /// (J·2; +inf when there is none yet) passes both bounds.
  bool Passes(const Eigen::VectorXd& b, const Eigen::VectorXd& d, const Eigen::VectorXd& r,
              double error_a2) const {
    const auto& m = dof_mass->array();
    const double d_m2 = (d.array().square() * m).sum();  // ‖d‖²_M, kg m²
    const double dv_m2 = ((d.array() / h - v_n->array()).square() * m).sum();  // ‖Δv‖²_M
    // Accuracy: ‖e‖_M ≤ h/√(1 + αh) ‖e‖_A (A ≥ (1/h² + α/h) M) at most η of backward Euler's
    // own local error ½ h ‖Δv‖_M. ‖e‖²_A is bounded by ‖r‖²_{M⁻¹} h²/(1 + αh) (rigorous, loose
    // where r lies in stiff modes) and estimated by CG (tight, from the iterations after d).
    const double limit_a2 = eta * eta * (1 + alpha * h) / 4 * dv_m2;
    const double bound_a2 = (r.array().square() / m).sum() * h * h / (1 + alpha * h);
    if (!(std::min(bound_a2, error_a2) <= limit_a2)) return false;

    // Energy: the work of the residual force, r·d, at most η of the step's dissipation in its
    // quadratic model, hα‖v_{n+1}‖²_M + ½‖Δv‖²_M + ½ dᵀKd (dᵀKd from dᵀA d = dᵀ(b − r)).
    const double dKd =
        std::max(0.0, (d.dot(b - r) - (1 / (h * h) + alpha / h) * d_m2) / (1 + beta / h));
    const double dissipation = alpha * d_m2 / h + 0.5 * dv_m2 + 0.5 * dKd;
    return std::abs(r.dot(d)) <= eta * dissipation;
  }
};

/// PCG (RunPcg) on A d = b (A SPD, b and d: 3n; d holds the warm start, zero when its size is not
/// 3n) until `test` passes or the residual reaches round-off. `precondition(r, z)` applies
/// z ≈ A⁻¹ r. The A-norm of the current iterate's error, Σ_{j>k} α_j r_jᵀz_j (Hestenes & Stiefel
/// 1952; Strakoš & Tichý 2002), is extrapolated from the terms so far (see the stop test), kept in
/// `energy_steps` (cleared here; its capacity is reused). True when it passed within
/// max_iterations (d is then the step), false otherwise. Adds the PCG iterations to *iterations.
template <class Precondition>
bool InexactPcg(const SymmetricCsc& A, const Eigen::VectorXd& b, const InexactStepTest& test,
                int max_iterations, Precondition&& precondition, Eigen::VectorXd& d, PcgWork& m,
                std::vector<double>& energy_steps, int* iterations) {
  constexpr int kWindow = 4;
  if (d.size() != b.size()) d.setZero(b.size());
  A.Multiply(d, m.Ap);
  m.r = b - m.Ap;
  const double floor2 = 1e-28 * b.squaredNorm();  // round-off level of the right-hand side
  energy_steps.clear();                           // α_j r_jᵀz_j of each iteration j
  auto stop = [&](const PcgIteration& it) {
    double error_a2 = std::numeric_limits<double>::infinity();
    if (it.k > 0) {
      const int k = it.k - 1;  // this iteration's index j
      energy_steps.push_back(it.alpha * it.rz);
      // ‖e_{k+1}‖²_A = Σ_{j>k} α_j r_jᵀz_j, extrapolated geometrically from the slowest ratio of
      // successive terms over the last kWindow iterations (stagnation: ratio → 1, no estimate).
      if (k >= kWindow) {
        double q = 0.0;
        for (int j = k - kWindow + 1; j <= k; ++j)
          q = std::max(q, energy_steps[j] / energy_steps[j - 1]);
        if (q < 1.0) error_a2 = energy_steps[k] * q / (1.0 - q);
      }
    }
    return it.r.squaredNorm() <= floor2 || test.Passes(b, it.x, it.r, error_a2)
               ? PcgStop::kConverged
               : PcgStop::kContinue;
  };
  const PcgOutcome pcg = RunPcg(MultiplyBy(A), precondition, stop, max_iterations, d, m);
  *iterations += pcg.iterations;
  return pcg.converged;
}

}  // namespace

struct ImplicitEulerIntegrator::Impl {
  DrapeProblem problem;
  DynamicsOptions options;
  std::vector<int> free_slot, free_vertices;
  std::unique_ptr<ClothEnergy> energy;
  std::unique_ptr<HessianAssembler> assembler;
  std::unique_ptr<SparseSymmetricSolver> solver;
  std::unique_ptr<SmoothedAggregationMultigrid> multigrid;  // multigrid_pcg only
  MatrixX3d free_xyz;                                       // free vertices' positions, m
  Eigen::VectorXd mass;                                     // per vertex, kg
  MatrixX3d x, v;
  Eigen::VectorXd last_step;         // free DOFs, warm start of the next solve
  Eigen::VectorXd step_before_last;  // the step before (inexact_step's warm start)
  bool have_factor = false;          // solver holds a factorization of some earlier step's matrix
  int skip_reuse = 0;  // solves left before the next reuse attempt (back-off after a failed one)
  int backoff = 1;
  PcgWork work;
  std::vector<double> energy_steps;     // inexact_step: InexactPcg's energy decrements
  Eigen::VectorXd dof_mass;             // inexact_step: lumped mass of each free DOF, kg
  std::vector<Matrix3d> block_inverse;  // inexact_step, block-Jacobi preconditioner
  bool inexact = false;  // options.inexact_step applies (CHOLMOD, one Newton iteration)
  double time = 0.0;
  int steps = 0;
};

ImplicitEulerIntegrator::ImplicitEulerIntegrator(const DrapeProblem& problem,
                                                 const DynamicsOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  std::string error;
  DRAPELAB_CHECK_INPUT(options.IsValid(&error), "dynamics options: " << error);
  problem.Validate();
  m.problem = problem;
  m.options = options;
  const int n = problem.mesh.num_vertices();
  m.free_slot.assign(n, 0);
  for (int p : problem.pinned_vertices) m.free_slot[p] = -1;
  for (int i = 0; i < n; ++i) {
    if (m.free_slot[i] < 0) continue;
    m.free_slot[i] = static_cast<int>(m.free_vertices.size());
    m.free_vertices.push_back(i);
  }
  m.energy = std::make_unique<ClothEnergy>(m.problem, m.free_slot);
  m.assembler = std::make_unique<HessianAssembler>(m.energy->MakeAssembler());
  ConjugateGradientOptions cg;
  cg.relative_tolerance = options.cg_relative_tolerance;
  cg.max_iterations = options.cg_max_iterations;
  m.solver = SparseSymmetricSolver::Create(options.linear_solver, cg);
  if (m.assembler->matrix().n > 0) m.solver->Analyze(m.assembler->matrix());
  m.inexact = options.inexact_step && options.newton_iterations == 1 &&
              options.linear_solver == LinearSolverType::kCholmod;
  const bool inexact_multigrid = m.inexact && options.inexact_preconditioner ==
                                                  DynamicsOptions::StepPreconditioner::kMultigrid;
  if ((options.multigrid_pcg && options.linear_solver == LinearSolverType::kCholmod) ||
      inexact_multigrid) {
    // Vertex adjacency of the free vertices through the mesh edges (pinned ones eliminated).
    std::vector<std::vector<int>> adjacency(m.free_vertices.size());
    const MatrixX3i& tri = problem.mesh.triangles;
    for (int t = 0; t < tri.rows(); ++t)
      for (int e = 0; e < 3; ++e) {
        const int a = m.free_slot[tri(t, e)], b = m.free_slot[tri(t, (e + 1) % 3)];
        if (a < 0 || b < 0) continue;
        adjacency[a].push_back(b);
        adjacency[b].push_back(a);
      }
    m.multigrid = std::make_unique<SmoothedAggregationMultigrid>(
        adjacency, inexact_multigrid ? options.inexact_multigrid : options.multigrid);
    m.free_xyz.resize(m.free_vertices.size(), 3);
  }
  m.mass = problem.material.density_kg_m2 * m.energy->lumped_area_m2();
  m.dof_mass.resize(3 * m.free_vertices.size());
  for (size_t s = 0; s < m.free_vertices.size(); ++s)
    m.dof_mass.segment<3>(3 * s).setConstant(m.mass[m.free_vertices[s]]);
  m.x = problem.mesh.xyz;
  for (size_t k = 0; k < problem.pinned_vertices.size(); ++k)
    m.x.row(problem.pinned_vertices[k]) = problem.pinned_xyz_m.row(k);
  m.v.setZero(n, 3);
  m.last_step.setZero(3 * m.free_vertices.size());
  m.step_before_last = m.last_step;
}

ImplicitEulerIntegrator::~ImplicitEulerIntegrator() = default;

StepSummary ImplicitEulerIntegrator::Step() {
  Impl& m = *impl_;
  const auto start = std::chrono::steady_clock::now();
  const double h = m.options.time_step_s, alpha = m.options.damping_mass_1_s,
               beta = m.options.damping_stiffness_s;
  const int nf = static_cast<int>(m.free_vertices.size());
  const MatrixX3d x_n = m.x;
  StepSummary summary;
  Eigen::VectorXd gradient, rhs(3 * nf), d(3 * nf);
  MatrixX3d x = x_n;
  for (int it = 0; it < m.options.newton_iterations && nf > 0; ++it) {
    m.energy->Evaluate(x, m.problem.material, &gradient, m.assembler.get(), HessianMode::kProjected,
                       m.options.num_threads);
    SymmetricCsc& A = m.assembler->matrix();
    // Φ'' = (1 + β/h) K + (1/h² + α/h) M;  Φ' = ∇E + M (x − x_n − h v_n)/h² + α M (x − x_n)/h + β K
    // (x − x_n)/h.
    Eigen::VectorXd dx(3 * nf);
    for (int s = 0; s < nf; ++s)
      dx.segment<3>(3 * s) = (x.row(m.free_vertices[s]) - x_n.row(m.free_vertices[s])).transpose();
    Eigen::VectorXd Kdx;
    if (beta > 0) A.Multiply(dx, Kdx);
    for (double& value : A.values) value *= 1.0 + beta / h;
    for (int s = 0; s < nf; ++s) {
      const int vtx = m.free_vertices[s];
      const double mv = m.mass[vtx];
      m.assembler->AddDiagonalBlock(s, (mv * (1.0 / (h * h) + alpha / h)) * Matrix3d::Identity());
      const Vector3d inertia = (x.row(vtx) - x_n.row(vtx) - h * m.v.row(vtx)).transpose();
      rhs.segment<3>(3 * s) = -(gradient.segment<3>(3 * vtx) + mv / (h * h) * inertia +
                                alpha * mv / h * dx.segment<3>(3 * s));
      if (beta > 0) rhs.segment<3>(3 * s) -= beta / h * Kdx.segment<3>(3 * s);
    }
    const bool reuse =
        m.options.reuse_factorization && m.solver->type() == LinearSolverType::kCholmod;
    bool solved = false;
    if (m.inexact) {
      using Pre = DynamicsOptions::StepPreconditioner;
      Eigen::VectorXd v_n(3 * nf);
      for (int s = 0; s < nf; ++s) v_n.segment<3>(3 * s) = m.v.row(m.free_vertices[s]).transpose();
      InexactStepTest test;
      test.h = h, test.alpha = alpha, test.beta = beta, test.eta = m.options.inexact_fraction;
      test.dof_mass = &m.dof_mass, test.v_n = &v_n;
      // Warm start: constant acceleration, x_{n+1} − x_n ≈ 2 (x_n − x_{n−1}) − (x_{n−1} − x_{n−2}).
      d = 2 * m.last_step - m.step_before_last;
      switch (m.options.inexact_preconditioner) {
        case Pre::kBlockJacobi:
          if (InvertDiagonalBlocks(A, &m.block_inverse)) {
            auto jacobi = [&](const Eigen::VectorXd& r, Eigen::VectorXd& z) {
              ApplyDiagonalBlocks(m.block_inverse, r, z);
            };
            solved = InexactPcg(A, rhs, test, m.options.inexact_max_iterations, jacobi, d, m.work,
                                m.energy_steps, &summary.linear_iterations);
          }
          break;
        case Pre::kMultigrid:
          for (int s = 0; s < nf; ++s) m.free_xyz.row(s) = x.row(m.free_vertices[s]);
          if (m.multigrid->Setup(A, m.free_xyz)) {
            auto vcycle = [&](const Eigen::VectorXd& r, Eigen::VectorXd& z) {
              m.multigrid->Apply(r, z);
            };
            solved = InexactPcg(A, rhs, test, m.options.inexact_max_iterations, vcycle, d, m.work,
                                m.energy_steps, &summary.linear_iterations);
          }
          break;
      }
    }
    if (!solved && m.multigrid && m.options.multigrid_pcg) {
      // PCG with a multigrid V-cycle built for this matrix at the current positions; warm start
      // as the direct solve's. Not converged (or a non-positive-definite block): CHOLMOD below.
      for (int s = 0; s < nf; ++s) m.free_xyz.row(s) = x.row(m.free_vertices[s]);
      if (m.multigrid->Setup(A, m.free_xyz)) {
        d = it == 0 ? m.last_step : Eigen::VectorXd::Zero(3 * nf);
        const PcgResult pcg =
            SolveMultigridPcg(A, *m.multigrid, rhs, m.options.multigrid_relative_tolerance,
                              m.options.multigrid_max_iterations, d);
        summary.linear_iterations += pcg.iterations;
        solved = pcg.converged;
      }
    }
    if (!solved && reuse && m.have_factor) {
      if (m.skip_reuse > 0) {
        --m.skip_reuse;
      } else {
        solved = PreconditionedSolve(*m.solver, m.options, A, rhs, d, m.work,
                                     &summary.linear_iterations);
        // Back off exponentially while the old factorization keeps failing (fast motion).
        if (solved)
          m.backoff = 1;
        else
          m.skip_reuse = m.backoff, m.backoff = std::min(2 * m.backoff, 32);
      }
    }
    if (!solved) {
      DRAPELAB_CHECK(m.solver->Factorize(A), "implicit Euler system is not positive definite");
      m.have_factor = true;
      if (m.solver->type() != LinearSolverType::kConjugateGradient)
        ++summary.numeric_factorizations;
      // Warm start: the previous step's displacement (a constant-velocity guess) on the first
      // iteration.
      d = it == 0 ? m.last_step : Eigen::VectorXd::Zero(3 * nf);
      m.solver->Solve(rhs, d);
      summary.linear_iterations += m.solver->last_iterations();
    }
    for (int s = 0; s < nf; ++s) x.row(m.free_vertices[s]) += d.segment<3>(3 * s).transpose();
    summary.newton_iterations = it + 1;
  }
  m.step_before_last = m.last_step;
  for (int s = 0; s < nf; ++s) {
    const int vtx = m.free_vertices[s];
    m.last_step.segment<3>(3 * s) = (x.row(vtx) - x_n.row(vtx)).transpose();
  }
  m.v = (x - x_n) / h;
  for (int p : m.problem.pinned_vertices) m.v.row(p).setZero();
  m.x = x;
  m.time += h;
  ++m.steps;
  summary.kinetic_energy_J = KineticEnergy_J();
  const EnergyTerms terms =
      m.energy->Evaluate(m.x, m.problem.material, nullptr, nullptr, HessianMode::kNone);
  summary.potential_energy_J = terms.total_J();
  summary.max_penetration_m = terms.max_penetration_m;
  summary.wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

void ImplicitEulerIntegrator::SetState(const MatrixX3d& xyz_m, const MatrixX3d& velocity_m_s) {
  Impl& m = *impl_;
  const int n = m.problem.mesh.num_vertices();
  DRAPELAB_CHECK_INPUT(xyz_m.rows() == n && velocity_m_s.rows() == n,
                       "dynamics SetState: " << xyz_m.rows() << " positions and "
                                             << velocity_m_s.rows() << " velocities for " << n
                                             << " vertices");
  DRAPELAB_CHECK_INPUT(xyz_m.allFinite() && velocity_m_s.allFinite(),
                       "dynamics SetState: non-finite position or velocity");
  m.x = xyz_m;
  m.v = velocity_m_s;
  for (size_t k = 0; k < m.problem.pinned_vertices.size(); ++k) {
    m.x.row(m.problem.pinned_vertices[k]) = m.problem.pinned_xyz_m.row(k);
    m.v.row(m.problem.pinned_vertices[k]).setZero();
  }
  const double h = m.options.time_step_s;
  for (size_t s = 0; s < m.free_vertices.size(); ++s)
    m.last_step.segment<3>(3 * s) = h * m.v.row(m.free_vertices[s]).transpose();
  m.step_before_last = m.last_step;
}

const MatrixX3d& ImplicitEulerIntegrator::xyz() const {
  return impl_->x;
}
const MatrixX3d& ImplicitEulerIntegrator::velocity_m_s() const {
  return impl_->v;
}
double ImplicitEulerIntegrator::time_s() const {
  return impl_->time;
}
int ImplicitEulerIntegrator::num_steps() const {
  return impl_->steps;
}

const Eigen::VectorXd& ImplicitEulerIntegrator::lumped_mass_kg() const {
  return impl_->mass;
}

double ImplicitEulerIntegrator::KineticEnergy_J() const {
  double ke = 0.0;
  for (int i = 0; i < impl_->v.rows(); ++i)
    ke += 0.5 * impl_->mass[i] * impl_->v.row(i).squaredNorm();
  return ke;
}

double ImplicitEulerIntegrator::PotentialEnergy_J() const {
  return impl_->energy
      ->Evaluate(impl_->x, impl_->problem.material, nullptr, nullptr, HessianMode::kNone)
      .total_J();
}

}  // namespace drapelab::sim
