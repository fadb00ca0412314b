#pragma once
/// Sparse symmetric positive-definite solvers behind one small interface with a factory
/// (Ceres' SparseCholesky::Create): CHOLMOD supernodal Cholesky (symbolic analysis once per
/// pattern, numeric factorization per matrix; CHOLMOD stays private to the .cpp), Eigen's
/// SimplicialLDLT as a dependency-free fallback, and preconditioned conjugate gradients
/// (block-Jacobi, warm-startable; Baraff & Witkin 1998 §5.3 use CG on the same system). RunPcg
/// is the one preconditioned-CG loop of sim/ (this solver, the dynamics' reuse and inexact steps,
/// SolveMultigridPcg): each of them passes its preconditioner and stopping test.
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "sim/assembler.h"
#include "sim/static_solver.h"

namespace drapelab::sim {

struct ConjugateGradientOptions {
  double relative_tolerance = 1e-8;  ///< stop when ‖r‖ ≤ this · ‖b‖
  int max_iterations = 1000;         ///< per Solve (≥ 1)
};

class SparseSymmetricSolver {
 public:
  /// The solver of `type`; `cg` applies to kConjugateGradient.
  static std::unique_ptr<SparseSymmetricSolver> Create(LinearSolverType type,
                                                       const ConjugateGradientOptions& cg = {});
  virtual ~SparseSymmetricSolver() = default;

  virtual LinearSolverType type() const = 0;
  /// Symbolic analysis of the pattern of A (fill-reducing ordering). Call again only when the
  /// pattern changes; Factorize calls it on first use.
  virtual void Analyze(const SymmetricCsc& A) = 0;
  /// Numeric factorization of A (pattern as analysed). False when A is not positive definite
  /// (numerically); then Solve must not be called. PCG only stores A and its preconditioner.
  virtual bool Factorize(const SymmetricCsc& A) = 0;
  /// x = A⁻¹ b for the last factorized A. `x` holds a warm start for iterative solvers.
  virtual void Solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) const = 0;
  /// Iterations of the last Solve (iterative solvers; 1 for direct ones).
  virtual int last_iterations() const { return 1; }
};

/// Work vectors of RunPcg (resized on use, so one set serves solves of any size without
/// allocating again): residual r, preconditioned residual z, search direction p and A p.
struct PcgWork {
  Eigen::VectorXd r, z, p, Ap;
};

/// What RunPcg's stop test sees after iteration k of conjugate gradients on A x = b.
struct PcgIteration {
  int k;                     ///< iterations done (0: the initial iterate, before the first)
  const Eigen::VectorXd& x;  ///< the iterate x_k
  const Eigen::VectorXd& r;  ///< its residual r_k = b − A x_k (by recurrence; in b's units)
  const Eigen::VectorXd& p;  ///< search direction p_{k−1} of iteration k (unset for k = 0)
  double alpha;  ///< step length α_{k−1}, x_k = x_{k−1} + α p_{k−1} (0 for k = 0)
  double rz;     ///< r_{k−1}ᵀ z_{k−1} (z = preconditioned r) of that step (0 for k = 0)
};

/// A stop test's verdict: go on, stop with x_k accepted, or stop and give up (not converged).
enum class PcgStop { kContinue, kConverged, kGiveUp };

/// What RunPcg returns.
struct PcgOutcome {
  int iterations = 0;          ///< CG iterations done
  bool converged = false;      ///< the stop test accepted the returned x
  double residual_norm = 0.0;  ///< ‖r‖ of the returned x (recurrence residual, b's units)
};

/// Preconditioned conjugate gradients on A x = b (A symmetric positive definite, n×n), the one
/// loop behind every PCG of sim/: the caller sets x (n, the initial iterate) and work.r = b − A x
/// (n); `multiply(p, Ap)` sets Ap = A p, `precondition(r, z)` sets z ≈ A⁻¹ r (symmetric positive
/// definite), `stop(const PcgIteration&)` returns a PcgStop for the initial iterate (k = 0) and
/// after each iteration. Stops when `stop` does not return kContinue, after max_iterations (≥ 0)
/// iterations (not converged), or at a breakdown (pᵀAp ≤ 0 or rᵀz ≤ 0: A or the preconditioner
/// not positive definite along p; not converged). x is then the last iterate. The callables are
/// template parameters (inlined, no std::function in the loop); no allocation beyond resizing
/// `work` to n, so a `work` kept between solves makes the loop allocation-free.
template <class Multiply, class Precondition, class Stop>
PcgOutcome RunPcg(Multiply&& multiply, Precondition&& precondition, Stop&& stop, int max_iterations,
                  Eigen::VectorXd& x, PcgWork& work) {
  PcgOutcome outcome;
  Eigen::VectorXd &r = work.r, &z = work.z, &p = work.p, &Ap = work.Ap;
  PcgStop verdict = stop(PcgIteration{0, x, r, p, 0.0, 0.0});
  if (verdict == PcgStop::kContinue && max_iterations > 0) {
    precondition(r, z);
    p = z;
    double rz = r.dot(z);
    for (;;) {
      multiply(p, Ap);
      const double pAp = p.dot(Ap);
      if (!(pAp > 0) || !(rz > 0)) break;  // not positive definite along p
      const double alpha = rz / pAp;
      x += alpha * p;
      r -= alpha * Ap;
      ++outcome.iterations;
      verdict = stop(PcgIteration{outcome.iterations, x, r, p, alpha, rz});
      if (verdict != PcgStop::kContinue || outcome.iterations == max_iterations) break;
      precondition(r, z);
      const double rz_new = r.dot(z);
      p = z + (rz_new / rz) * p;
      rz = rz_new;
    }
  }
  outcome.converged = verdict == PcgStop::kConverged;
  outcome.residual_norm = r.norm();
  return outcome;
}

/// RunPcg's operator product for A (SymmetricCsc, upper triangle; kept by reference): Ap = A p.
inline auto MultiplyBy(const SymmetricCsc& A) {
  return [&A](const Eigen::VectorXd& p, Eigen::VectorXd& Ap) { A.Multiply(p, Ap); };
}

/// RunPcg's residual stop test: x_k converged once ‖r_k‖ ≤ target (b's units).
inline auto ResidualAtMost(double target) {
  return [target](const PcgIteration& it) {
    return it.r.norm() <= target ? PcgStop::kConverged : PcgStop::kContinue;
  };
}

/// Inverts the 3×3 diagonal blocks of A (3n×3n, upper triangle; block s = DOFs 3s..3s+2) into
/// `inverse` (n blocks). False when a block is not positive definite.
bool InvertDiagonalBlocks(const SymmetricCsc& A, std::vector<Matrix3d>* inverse);
/// z = blockdiag(blocks) r (r: 3n, blocks: n; z resized): the block-Jacobi preconditioner.
void ApplyDiagonalBlocks(const std::vector<Matrix3d>& blocks, const Eigen::VectorXd& r,
                         Eigen::VectorXd& z);

}  // namespace drapelab::sim
