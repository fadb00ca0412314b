#pragma once
/// Sparse symmetric positive-definite solvers behind one small interface with a factory
/// (Ceres' SparseCholesky::Create): CHOLMOD supernodal Cholesky (symbolic analysis once per
/// pattern, numeric factorization per matrix; CHOLMOD stays private to the .cpp), Eigen's
/// SimplicialLDLT as a dependency-free fallback, and preconditioned conjugate gradients
/// (block-Jacobi, warm-startable; Baraff & Witkin 1998 §5.3 use CG on the same system).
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

/// Inverts the 3×3 diagonal blocks of A (3n×3n, upper triangle; block s = DOFs 3s..3s+2) into
/// `inverse` (n blocks). False when a block is not positive definite.
bool InvertDiagonalBlocks(const SymmetricCsc& A, std::vector<Matrix3d>* inverse);
/// z = blockdiag(blocks) r (r: 3n, blocks: n; z resized): the block-Jacobi preconditioner.
void ApplyDiagonalBlocks(const std::vector<Matrix3d>& blocks, const Eigen::VectorXd& r,
                         Eigen::VectorXd& z);

}  // namespace drapelab::sim
