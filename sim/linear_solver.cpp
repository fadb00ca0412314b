#include "sim/linear_solver.h"

#include <cholmod.h>
#include <cmath>
#include <dlfcn.h>

#include <Eigen/Cholesky>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include "core/error.h"

namespace drapelab::sim {
namespace {

/// Supernodal CHOLMOD calls BLAS on small dense blocks; a multi-threaded OpenBLAS spends more
/// time spinning (system time) than computing on these sizes on a shared 2-core machine, so the
/// BLAS is limited to one thread when it is OpenBLAS (looked up at run time: no link dependency).
void LimitBlasThreads() {
  static const bool done = [] {
    using SetThreads = void (*)(int);
    if (auto f = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads")))
      f(1);
    return true;
  }();
  (void)done;
}

/// CHOLMOD supernodal Cholesky; the cholmod_sparse header views the caller's arrays (no copy).
class CholmodSolver final : public SparseSymmetricSolver {
 public:
  CholmodSolver() {
    LimitBlasThreads();
    cholmod_start(&common_);
    common_.supernodal = CHOLMOD_SUPERNODAL;
    common_.print = 0;
    common_.error_handler = nullptr;
    common_.quick_return_if_not_posdef = 1;
  }
  ~CholmodSolver() override {
    if (factor_) cholmod_free_factor(&factor_, &common_);
    cholmod_finish(&common_);
  }
  CholmodSolver(const CholmodSolver&) = delete;
  CholmodSolver& operator=(const CholmodSolver&) = delete;

  LinearSolverType type() const override { return LinearSolverType::kCholmod; }

  void Analyze(const SymmetricCsc& A) override {
    if (factor_) cholmod_free_factor(&factor_, &common_);
    cholmod_sparse view = View(A);
    factor_ = cholmod_analyze(&view, &common_);
    DRAPELAB_CHECK(factor_ != nullptr && common_.status == CHOLMOD_OK,
                   "CHOLMOD symbolic analysis failed, status " << common_.status);
    n_ = A.n;
    nnz_ = A.nnz();
  }

  bool Factorize(const SymmetricCsc& A) override {
    if (!factor_ || n_ != A.n || nnz_ != A.nnz()) Analyze(A);
    cholmod_sparse view = View(A);
    const int ok = cholmod_factorize(&view, factor_, &common_);
    factorized_ = ok && common_.status == CHOLMOD_OK && factor_->minor == factor_->n;
    return factorized_;
  }

  void Solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) const override {
    DRAPELAB_CHECK(factorized_, "CHOLMOD Solve without a successful factorization");
    cholmod_dense rhs;
    rhs.nrow = b.size();
    rhs.ncol = 1;
    rhs.nzmax = b.size();
    rhs.d = b.size();
    rhs.x = const_cast<double*>(b.data());
    rhs.z = nullptr;
    rhs.xtype = CHOLMOD_REAL;
    rhs.dtype = CHOLMOD_DOUBLE;
    cholmod_dense* sol = cholmod_solve(CHOLMOD_A, factor_, &rhs, &common_);
    DRAPELAB_CHECK(sol != nullptr, "CHOLMOD solve failed");
    x = Eigen::Map<const Eigen::VectorXd>(static_cast<double*>(sol->x), b.size());
    cholmod_free_dense(&sol, &common_);
  }

 private:
  static cholmod_sparse View(const SymmetricCsc& A) {
    cholmod_sparse s{};
    s.nrow = A.n;
    s.ncol = A.n;
    s.nzmax = A.nnz();
    s.p = const_cast<int*>(A.col_ptr.data());
    s.i = const_cast<int*>(A.row_index.data());
    s.nz = nullptr;
    s.x = const_cast<double*>(A.values.data());
    s.z = nullptr;
    s.stype = 1;  // upper triangle stored
    s.itype = CHOLMOD_INT;
    s.xtype = CHOLMOD_REAL;
    s.dtype = CHOLMOD_DOUBLE;
    s.sorted = 1;
    s.packed = 1;
    return s;
  }

  mutable cholmod_common common_{};
  cholmod_factor* factor_ = nullptr;
  int n_ = -1, nnz_ = -1;
  bool factorized_ = false;
};

using EigenSparse = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;

class EigenLdltSolver final : public SparseSymmetricSolver {
 public:
  LinearSolverType type() const override { return LinearSolverType::kEigenLdlt; }
  void Analyze(const SymmetricCsc& A) override {
    ldlt_.analyzePattern(Map(A));
    n_ = A.n;
    nnz_ = A.nnz();
  }
  bool Factorize(const SymmetricCsc& A) override {
    if (n_ != A.n || nnz_ != A.nnz()) Analyze(A);
    ldlt_.factorize(Map(A));
    factorized_ = ldlt_.info() == Eigen::Success && (ldlt_.vectorD().array() > 0).all();
    return factorized_;
  }
  void Solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) const override {
    DRAPELAB_CHECK(factorized_, "LDLT Solve without a successful factorization");
    x = ldlt_.solve(b);
  }

 private:
  static Eigen::Map<const EigenSparse> Map(const SymmetricCsc& A) {
    return Eigen::Map<const EigenSparse>(A.n, A.n, A.nnz(), A.col_ptr.data(), A.row_index.data(),
                                         A.values.data());
  }
  Eigen::SimplicialLDLT<EigenSparse, Eigen::Upper> ldlt_;
  int n_ = -1, nnz_ = -1;
  bool factorized_ = false;
};

/// CG preconditioned with the inverse 3×3 diagonal blocks (one per vertex).
class ConjugateGradientSolver final : public SparseSymmetricSolver {
 public:
  explicit ConjugateGradientSolver(const ConjugateGradientOptions& options) : options_(options) {}
  LinearSolverType type() const override { return LinearSolverType::kConjugateGradient; }
  void Analyze(const SymmetricCsc&) override {}
  bool Factorize(const SymmetricCsc& A) override {
    A_ = &A;
    return InvertDiagonalBlocks(A, &block_inverse_);
  }
  void Solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) const override {
    DRAPELAB_CHECK(A_ != nullptr, "CG Solve without a matrix");
    const int n = A_->n;
    iterations_ = 0;
    const double bnorm = b.norm();
    if (bnorm == 0.0) {
      x.setZero(n);
      return;
    }
    if (x.size() != n) x.setZero(n);
    A_->Multiply(x, work_.Ap);
    work_.r = b - work_.Ap;
    iterations_ =
        RunPcg(
            MultiplyBy(*A_),
            [&](const Eigen::VectorXd& r, Eigen::VectorXd& z) {
              ApplyDiagonalBlocks(block_inverse_, r, z);
            },
            ResidualAtMost(options_.relative_tolerance * bnorm), options_.max_iterations, x, work_)
            .iterations;
  }
  int last_iterations() const override { return iterations_; }

 private:
  ConjugateGradientOptions options_;
  const SymmetricCsc* A_ = nullptr;
  std::vector<Matrix3d> block_inverse_;
  mutable PcgWork work_;  // Solve's vectors, kept between solves
  mutable int iterations_ = 0;
};

}  // namespace

bool InvertDiagonalBlocks(const SymmetricCsc& A, std::vector<Matrix3d>* inverse) {
  const int nb = A.n / 3;
  inverse->resize(nb);
  for (int s = 0; s < nb; ++s) {
    Matrix3d B;
    for (int beta = 0; beta < 3; ++beta) {
      const int c = 3 * s + beta;
      const int last = A.col_ptr[c + 1] - 1;  // diagonal entry (rows sorted, upper triangle)
      for (int alpha = 0; alpha <= beta; ++alpha)
        B(alpha, beta) = B(beta, alpha) = A.values[last - beta + alpha];
    }
    Eigen::LLT<Matrix3d> llt(B);
    if (llt.info() != Eigen::Success) return false;
    (*inverse)[s] = llt.solve(Matrix3d::Identity());
  }
  return true;
}

void ApplyDiagonalBlocks(const std::vector<Matrix3d>& blocks, const Eigen::VectorXd& r,
                         Eigen::VectorXd& z) {
  z.resize(r.size());
  for (size_t s = 0; s < blocks.size(); ++s) z.segment<3>(3 * s) = blocks[s] * r.segment<3>(3 * s);
}

std::unique_ptr<SparseSymmetricSolver> SparseSymmetricSolver::Create(
    LinearSolverType type, const ConjugateGradientOptions& cg) {
  switch (type) {
    case LinearSolverType::kCholmod:
      return std::make_unique<CholmodSolver>();
    case LinearSolverType::kEigenLdlt:
      return std::make_unique<EigenLdltSolver>();
    case LinearSolverType::kConjugateGradient:
      return std::make_unique<ConjugateGradientSolver>(cg);
  }
  DRAPELAB_CHECK(false, "unknown linear solver type");
}

std::string ToString(LinearSolverType type) {
  switch (type) {
    case LinearSolverType::kCholmod:
      return "cholmod";
    case LinearSolverType::kEigenLdlt:
      return "eigen_ldlt";
    case LinearSolverType::kConjugateGradient:
      return "pcg";
  }
  return "unknown";
}

LinearSolverType LinearSolverTypeFromString(const std::string& name) {
  if (name == "cholmod") return LinearSolverType::kCholmod;
  if (name == "eigen_ldlt") return LinearSolverType::kEigenLdlt;
  if (name == "pcg") return LinearSolverType::kConjugateGradient;
  throw InputError("unknown linear solver '" + name + "' (expected cholmod, eigen_ldlt or pcg)");
}

}  // namespace drapelab::sim
