#include "sim/multigrid.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <Eigen/StdVector>

#include "core/error.h"
#include "sim/linear_solver.h"

namespace drapelab::sim {

bool MultigridOptions::IsValid(std::string* error) const {
  auto fail = [error](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (max_levels < 1) return fail("max_levels must be ≥ 1");
  if (coarsest_max_dofs < 6) return fail("coarsest_max_dofs must be ≥ 6");
  if (smoothing_sweeps < 1) return fail("smoothing_sweeps must be ≥ 1");
  return true;
}

namespace {

constexpr int kModes = 6;  // rigid-body modes: 3 translations, 3 rotations
constexpr int kPowerIterations = 10;

template <int R, int C>
using Mat = Eigen::Matrix<double, R, C>;
template <int R, int C>
using MatVector = std::vector<Mat<R, C>, Eigen::aligned_allocator<Mat<R, C>>>;

/// Block CSR with both triangles stored, B×B blocks; `diag[i]` the position of block (i, i).
template <int B>
struct BlockMatrix {
  int n = 0;  // block rows
  std::vector<int> row_ptr, col, diag;
  MatVector<B, B> val;

  void Multiply(const Eigen::VectorXd& x, Eigen::VectorXd& y) const {
    y.resize(B * n);
    for (int i = 0; i < n; ++i) {
      Mat<B, 1> acc = Mat<B, 1>::Zero();
      for (int k = row_ptr[i]; k < row_ptr[i + 1]; ++k) acc += val[k] * x.segment<B>(B * col[k]);
      y.segment<B>(B * i) = acc;
    }
  }
};

/// CSR graph (no self entries).
struct Graph {
  std::vector<int> ptr, adj;
  int size() const { return static_cast<int>(ptr.size()) - 1; }
};

/// Greedy aggregation (Vaněk, Mandel & Brezina 1996): (1) every node whose neighbours are all
/// free roots an aggregate of itself and its neighbours; (2) a leftover node joins the aggregate
/// of the neighbour it is most connected to; (3) what is still left forms aggregates of itself
/// and its unaggregated neighbours. Returns the aggregate of each node; *count the number.
std::vector<int> Aggregate(const Graph& g, int* count) {
  const int n = g.size();
  std::vector<int> agg(n, -1);
  int num = 0;
  for (int i = 0; i < n; ++i) {
    if (agg[i] >= 0) continue;
    bool free = true;
    for (int k = g.ptr[i]; k < g.ptr[i + 1] && free; ++k) free = agg[g.adj[k]] < 0;
    if (!free) continue;
    agg[i] = num;
    for (int k = g.ptr[i]; k < g.ptr[i + 1]; ++k) agg[g.adj[k]] = num;
    ++num;
  }
  std::vector<int> phase1 = agg;
  for (int i = 0; i < n; ++i) {
    if (agg[i] >= 0) continue;
    int best = -1, best_count = 0;
    for (int k = g.ptr[i]; k < g.ptr[i + 1]; ++k) {
      const int a = phase1[g.adj[k]];
      if (a < 0) continue;
      int c = 0;
      for (int q = g.ptr[i]; q < g.ptr[i + 1]; ++q) c += phase1[g.adj[q]] == a;
      if (c > best_count) best = a, best_count = c;
    }
    agg[i] = best;
  }
  for (int i = 0; i < n; ++i) {
    if (agg[i] >= 0) continue;
    agg[i] = num;
    for (int k = g.ptr[i]; k < g.ptr[i + 1]; ++k)
      if (agg[g.adj[k]] < 0) agg[g.adj[k]] = num;
    ++num;
  }
  *count = num;
  return agg;
}

/// Sorts `row`, drops repeats and appends it as the next row of the CSR pattern (col, ptr).
void AppendSortedUniqueRow(std::vector<int>& row, std::vector<int>* col, std::vector<int>* ptr) {
  std::sort(row.begin(), row.end());
  row.erase(std::unique(row.begin(), row.end()), row.end());
  col->insert(col->end(), row.begin(), row.end());
  ptr->push_back(static_cast<int>(col->size()));
}

/// Index of `value` in the sorted range [first, last) (must be there).
int Find(const std::vector<int>& v, int first, int last, int value) {
  return static_cast<int>(std::lower_bound(v.begin() + first, v.begin() + last, value) - v.begin());
}

/// One level: its operator, smoother and (unless coarsest) the transfer to the next level.
template <int B>
struct Level {
  BlockMatrix<B> A;
  // A's off-diagonal blocks in single precision, for the smoother (half the memory traffic of
  // the sweeps, which dominate a V-cycle; symmetric, as A). The diagonal blocks stay double.
  std::vector<Eigen::Matrix<float, B, B>, Eigen::aligned_allocator<Eigen::Matrix<float, B, B>>>
      val_f;
  MatVector<B, B> diag_inverse;
  MatVector<B, kModes> nullspace;  // per node: the near-null-space rows
  bool coarsest = false;
  Eigen::LLT<Eigen::MatrixXd> dense;  // coarsest only

  // Transfer (not coarsest): aggregates, prolongator P (block CSR, B×6 blocks, rows = nodes).
  int num_aggs = 0;
  std::vector<int> agg, agg_ptr, agg_nodes;
  std::vector<int> p_ptr, p_col;
  MatVector<B, kModes> p_val, tentative;
  std::vector<int> p_self;          // position of agg[i] in P's row i
  std::vector<int> a_to_p;          // for A block k = (i, j): position of agg[j] in P's row i
  std::vector<int> ap_ptr, ap_col;  // pattern of A P
  std::vector<int> ap_index;        // for A block k and entry q of P row col[k]: position in A P
  std::vector<int> ac_index;        // for row i, P entry p, AP entry a: block position in A_c
  MatVector<B, kModes> ap_val;
  MatVector<kModes, kModes> coarse_nullspace;  // per aggregate: R of the QR

  mutable Eigen::VectorXd x, r;
};

/// The smoother's data: the single-precision copy of A's blocks and the inverted diagonal blocks;
/// false when a diagonal block is not positive definite.
template <int B>
bool PrepareSmoother(Level<B>& L) {
  L.val_f.resize(L.A.val.size());
  for (size_t k = 0; k < L.A.val.size(); ++k) L.val_f[k] = L.A.val[k].template cast<float>();
  L.diag_inverse.resize(L.A.n);
  for (int i = 0; i < L.A.n; ++i) {
    Eigen::LLT<Mat<B, B>> llt(L.A.val[L.A.diag[i]]);
    if (llt.info() != Eigen::Success) return false;
    L.diag_inverse[i] = llt.solve(Mat<B, B>::Identity());
  }
  return true;
}

/// Σ_k Ã_ik x_col(k) over the blocks k ∈ [first, last) of row i except the diagonal one, with the
/// smoother's single-precision copy of A's off-diagonal blocks.
template <int B>
Mat<B, 1> OffDiagonalProduct(const Level<B>& L, const Eigen::VectorXd& x, int i, int first,
                             int last) {
  const BlockMatrix<B>& A = L.A;
  Mat<B, 1> acc = Mat<B, 1>::Zero();
  for (int k = first; k < last; ++k)
    if (k != A.diag[i])
      acc.noalias() += L.val_f[k].template cast<double>() * x.segment<B>(B * A.col[k]);
  return acc;
}

/// Row i of b − Ã x, Ã the smoother's matrix (double diagonal blocks, single off-diagonal ones).
template <int B>
Mat<B, 1> SmootherRowResidual(const Level<B>& L, const Eigen::VectorXd& b, const Eigen::VectorXd& x,
                              int i) {
  const BlockMatrix<B>& A = L.A;
  return b.segment<B>(B * i) - A.val[A.diag[i]] * x.segment<B>(B * i) -
         OffDiagonalProduct(L, x, i, A.row_ptr[i], A.row_ptr[i + 1]);
}

template <int B>
void GaussSeidel(const Level<B>& L, const Eigen::VectorXd& b, Eigen::VectorXd& x, bool forward) {
  const int n = L.A.n;
  for (int t = 0; t < n; ++t) {
    const int i = forward ? t : n - 1 - t;
    x.segment<B>(B * i) += L.diag_inverse[i] * SmootherRowResidual(L, b, x, i);
  }
}

/// The first forward Gauss–Seidel sweep from x = 0: only the strictly lower blocks (rows sorted,
/// diag[i] the diagonal) meet values already set, so the upper ones are skipped.
template <int B>
void ForwardSweepFromZero(const Level<B>& L, const Eigen::VectorXd& b, Eigen::VectorXd& x) {
  const BlockMatrix<B>& A = L.A;
  x.resize(B * A.n);
  for (int i = 0; i < A.n; ++i)
    x.segment<B>(B * i) =
        L.diag_inverse[i] *
        (b.segment<B>(B * i) - OffDiagonalProduct(L, x, i, A.row_ptr[i], A.diag[i]));
}

/// r = b − Ã x right after ForwardSweepFromZero: row i's lower blocks and diagonal were balanced
/// by the sweep itself, so r_i = −Σ_{j>i} Ã_ij x_j (half a product).
template <int B>
void ResidualAfterFirstSweep(const Level<B>& L, const Eigen::VectorXd& x, Eigen::VectorXd& r) {
  const BlockMatrix<B>& A = L.A;
  r.resize(B * A.n);
  for (int i = 0; i < A.n; ++i)
    r.segment<B>(B * i) = -OffDiagonalProduct(L, x, i, A.diag[i] + 1, A.row_ptr[i + 1]);
}

/// r = b − Ã x.
template <int B>
void SmootherResidual(const Level<B>& L, const Eigen::VectorXd& b, const Eigen::VectorXd& x,
                      Eigen::VectorXd& r) {
  r.resize(B * L.A.n);
  for (int i = 0; i < L.A.n; ++i) r.segment<B>(B * i) = SmootherRowResidual(L, b, x, i);
}

/// Symbolic transfer set-up for a level whose aggregates are known: P's pattern (smoothed:
/// the aggregates of a node and of its neighbours), the pattern of A P, the coarse pattern, and
/// every scatter index. Returns the coarse operator's pattern (values zero).
template <int B>
BlockMatrix<kModes> SymbolicTransfer(Level<B>& L, bool smooth) {
  const BlockMatrix<B>& A = L.A;
  const int n = A.n;
  // Aggregate → nodes.
  L.agg_ptr.assign(L.num_aggs + 1, 0);
  for (int i = 0; i < n; ++i) ++L.agg_ptr[L.agg[i] + 1];
  for (int a = 0; a < L.num_aggs; ++a) L.agg_ptr[a + 1] += L.agg_ptr[a];
  L.agg_nodes.resize(n);
  {
    std::vector<int> fill(L.agg_ptr.begin(), L.agg_ptr.end() - 1);
    for (int i = 0; i < n; ++i) L.agg_nodes[fill[L.agg[i]]++] = i;
  }
  // P pattern.
  L.p_ptr.assign(1, 0);
  L.p_col.clear();
  std::vector<int> row;
  for (int i = 0; i < n; ++i) {
    row.assign(1, L.agg[i]);
    if (smooth)
      for (int k = A.row_ptr[i]; k < A.row_ptr[i + 1]; ++k) row.push_back(L.agg[A.col[k]]);
    AppendSortedUniqueRow(row, &L.p_col, &L.p_ptr);
  }
  L.p_self.resize(n);
  for (int i = 0; i < n; ++i) L.p_self[i] = Find(L.p_col, L.p_ptr[i], L.p_ptr[i + 1], L.agg[i]);
  L.a_to_p.resize(A.col.size());
  for (int i = 0; i < n; ++i)
    for (int k = A.row_ptr[i]; k < A.row_ptr[i + 1]; ++k)
      L.a_to_p[k] = smooth ? Find(L.p_col, L.p_ptr[i], L.p_ptr[i + 1], L.agg[A.col[k]]) : -1;
  // A P pattern.
  L.ap_ptr.assign(1, 0);
  L.ap_col.clear();
  for (int i = 0; i < n; ++i) {
    row.clear();
    for (int k = A.row_ptr[i]; k < A.row_ptr[i + 1]; ++k) {
      const int j = A.col[k];
      row.insert(row.end(), L.p_col.begin() + L.p_ptr[j], L.p_col.begin() + L.p_ptr[j + 1]);
    }
    AppendSortedUniqueRow(row, &L.ap_col, &L.ap_ptr);
  }
  L.ap_index.clear();
  for (int i = 0; i < n; ++i)
    for (int k = A.row_ptr[i]; k < A.row_ptr[i + 1]; ++k) {
      const int j = A.col[k];
      for (int q = L.p_ptr[j]; q < L.p_ptr[j + 1]; ++q)
        L.ap_index.push_back(Find(L.ap_col, L.ap_ptr[i], L.ap_ptr[i + 1], L.p_col[q]));
    }
  // Coarse pattern: A_c(I, J) ≠ 0 when some row i has I in P and J in A P.
  std::vector<std::vector<int>> coarse_rows(L.num_aggs);
  for (int i = 0; i < n; ++i)
    for (int p = L.p_ptr[i]; p < L.p_ptr[i + 1]; ++p) {
      auto& cr = coarse_rows[L.p_col[p]];
      cr.insert(cr.end(), L.ap_col.begin() + L.ap_ptr[i], L.ap_col.begin() + L.ap_ptr[i + 1]);
    }
  BlockMatrix<kModes> C;
  C.n = L.num_aggs;
  C.row_ptr.assign(1, 0);
  for (auto& cr : coarse_rows) AppendSortedUniqueRow(cr, &C.col, &C.row_ptr);
  C.diag.resize(C.n);
  for (int I = 0; I < C.n; ++I) C.diag[I] = Find(C.col, C.row_ptr[I], C.row_ptr[I + 1], I);
  C.val.assign(C.col.size(), Mat<kModes, kModes>::Zero());
  L.ac_index.clear();
  for (int i = 0; i < n; ++i)
    for (int p = L.p_ptr[i]; p < L.p_ptr[i + 1]; ++p) {
      const int I = L.p_col[p];
      for (int a = L.ap_ptr[i]; a < L.ap_ptr[i + 1]; ++a)
        L.ac_index.push_back(Find(C.col, C.row_ptr[I], C.row_ptr[I + 1], L.ap_col[a]));
    }
  L.p_val.resize(L.p_col.size());
  L.ap_val.resize(L.ap_col.size());
  L.tentative.resize(n);
  L.coarse_nullspace.resize(L.num_aggs);
  return C;
}

/// Numeric transfer: tentative P by per-aggregate QR of the near-null space, optional Jacobi
/// smoothing, Galerkin product into C (pattern from SymbolicTransfer).
template <int B>
void NumericTransfer(Level<B>& L, bool smooth, BlockMatrix<kModes>& C) {
  const BlockMatrix<B>& A = L.A;
  const int n = A.n;
  Eigen::MatrixXd stacked;
  for (int a = 0; a < L.num_aggs; ++a) {
    const int first = L.agg_ptr[a], m = L.agg_ptr[a + 1] - first;
    stacked.resize(B * m, kModes);
    for (int q = 0; q < m; ++q) stacked.middleRows<B>(B * q) = L.nullspace[L.agg_nodes[first + q]];
    Eigen::HouseholderQR<Eigen::MatrixXd> qr(stacked);
    const int rank = std::min(B * m, kModes);  // columns beyond (tiny aggregates) stay zero
    Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(B * m, kModes);
    Q.leftCols(rank) = qr.householderQ() * Eigen::MatrixXd::Identity(B * m, rank);
    for (int q = 0; q < m; ++q) L.tentative[L.agg_nodes[first + q]] = Q.middleRows<B>(B * q);
    Mat<kModes, kModes> R = Mat<kModes, kModes>::Zero();
    R.topRows(rank) = qr.matrixQR().topRows(rank).template triangularView<Eigen::Upper>();
    L.coarse_nullspace[a] = R;
  }
  if (!smooth) {
    for (int i = 0; i < n; ++i) L.p_val[L.p_self[i]] = L.tentative[i];
  } else {
    // ρ(D⁻¹A) by power iteration (D⁻¹A is similar to the SPD D^-½AD^-½; Gershgorin's bound is
    // 4–12× too large here and leaves P almost unsmoothed); 1.1× the estimate, as it is from below.
    Eigen::VectorXd v(B * n), w;
    for (int i = 0; i < B * n; ++i) v[i] = 1.0 + 0.5 * std::sin(1.7 * i);  // deterministic start
    double rho = 0.0;
    for (int it = 0; it < kPowerIterations; ++it) {
      v /= v.norm();
      A.Multiply(v, w);
      for (int i = 0; i < n; ++i) w.segment<B>(B * i) = L.diag_inverse[i] * w.segment<B>(B * i);
      rho = v.dot(w);
      v.swap(w);
    }
    rho *= 1.1;
    const double omega = 4.0 / (3.0 * rho);
    for (int i = 0; i < n; ++i) {
      for (int p = L.p_ptr[i]; p < L.p_ptr[i + 1]; ++p) L.p_val[p].setZero();
      for (int k = A.row_ptr[i]; k < A.row_ptr[i + 1]; ++k)
        L.p_val[L.a_to_p[k]].noalias() += A.val[k] * L.tentative[A.col[k]];
      const Mat<B, B> scaled = -omega * L.diag_inverse[i];
      for (int p = L.p_ptr[i]; p < L.p_ptr[i + 1]; ++p) L.p_val[p] = scaled * L.p_val[p];
      L.p_val[L.p_self[i]] += L.tentative[i];
    }
  }
  // A P.
  for (auto& v : L.ap_val) v.setZero();
  int idx = 0;
  for (int i = 0; i < n; ++i)
    for (int k = A.row_ptr[i]; k < A.row_ptr[i + 1]; ++k) {
      const int j = A.col[k];
      for (int q = L.p_ptr[j]; q < L.p_ptr[j + 1]; ++q)
        L.ap_val[L.ap_index[idx++]].noalias() += A.val[k] * L.p_val[q];
    }
  // Pᵀ (A P).
  for (auto& v : C.val) v.setZero();
  idx = 0;
  for (int i = 0; i < n; ++i)
    for (int p = L.p_ptr[i]; p < L.p_ptr[i + 1]; ++p) {
      const Mat<kModes, B> pt = L.p_val[p].transpose();
      for (int a = L.ap_ptr[i]; a < L.ap_ptr[i + 1]; ++a)
        C.val[L.ac_index[idx++]].noalias() += pt * L.ap_val[a];
    }
  // Coarse DOFs without support (columns of P that are zero: aggregates smaller than the
  // near-null space) are decoupled with a unit diagonal.
  for (int I = 0; I < C.n; ++I) {
    Mat<kModes, kModes>& D = C.val[C.diag[I]];
    const double scale = D.diagonal().cwiseAbs().maxCoeff();
    for (int c = 0; c < kModes; ++c)
      if (!(std::abs(D(c, c)) > 1e-14 * scale)) D(c, c) = scale > 0 ? scale : 1.0;
  }
}

template <int B>
bool FactorizeDense(Level<B>& L) {
  const int N = B * L.A.n;
  Eigen::MatrixXd D = Eigen::MatrixXd::Zero(N, N);
  for (int i = 0; i < L.A.n; ++i)
    for (int k = L.A.row_ptr[i]; k < L.A.row_ptr[i + 1]; ++k)
      D.block<B, B>(B * i, B * L.A.col[k]) = L.A.val[k];
  L.dense.compute(D);
  return L.dense.info() == Eigen::Success;
}

}  // namespace

struct SmoothedAggregationMultigrid::Impl {
  MultigridOptions options;
  Graph fine_graph;
  Level<3> fine;
  std::vector<Level<kModes>> coarse;  // levels 1, 2, …
  bool symbolic_done = false;
  // Fine level: position of each value of the upper CSC in the block matrix (and of its mirror).
  int csc_n = -1, csc_nnz = -1;
  std::vector<int> csc_block, csc_offset, mirror_block, mirror_offset;

  void SymbolicFine(const SymmetricCsc& A);
  void BuildCoarseLevels();

  template <int B>
  void Cycle(const Level<B>& L, int level, const Eigen::VectorXd& b, Eigen::VectorXd& x) const;
  void CycleCoarse(int level, const Eigen::VectorXd& b, Eigen::VectorXd& x) const {
    Cycle(coarse[level - 1], level, b, x);
  }
};

void SmoothedAggregationMultigrid::Impl::SymbolicFine(const SymmetricCsc& A) {
  const int n = A.n / 3;
  BlockMatrix<3>& F = fine.A;
  F.n = n;
  std::vector<std::vector<int>> rows(n);
  for (int c = 0; c < A.n; ++c)
    for (int k = A.col_ptr[c]; k < A.col_ptr[c + 1]; ++k) {
      const int bi = A.row_index[k] / 3, bj = c / 3;
      rows[bi].push_back(bj);
      rows[bj].push_back(bi);
    }
  F.row_ptr.assign(1, 0);
  F.col.clear();
  for (int i = 0; i < n; ++i) {
    rows[i].push_back(i);
    AppendSortedUniqueRow(rows[i], &F.col, &F.row_ptr);
  }
  F.diag.resize(n);
  for (int i = 0; i < n; ++i) F.diag[i] = Find(F.col, F.row_ptr[i], F.row_ptr[i + 1], i);
  F.val.assign(F.col.size(), Mat<3, 3>::Zero());
  csc_n = A.n;
  csc_nnz = A.nnz();
  csc_block.resize(A.nnz());
  csc_offset.resize(A.nnz());
  mirror_block.resize(A.nnz());
  mirror_offset.resize(A.nnz());
  for (int c = 0; c < A.n; ++c)
    for (int k = A.col_ptr[c]; k < A.col_ptr[c + 1]; ++k) {
      const int r = A.row_index[k];
      const int bi = r / 3, bj = c / 3;
      csc_block[k] = Find(F.col, F.row_ptr[bi], F.row_ptr[bi + 1], bj);
      csc_offset[k] = (r % 3) + 3 * (c % 3);  // column-major (r, c) in block (bi, bj)
      if (r == c) {
        mirror_block[k] = -1;
      } else {
        mirror_block[k] = Find(F.col, F.row_ptr[bj], F.row_ptr[bj + 1], bi);
        mirror_offset[k] = (c % 3) + 3 * (r % 3);
      }
    }
}

void SmoothedAggregationMultigrid::Impl::BuildCoarseLevels() {
  coarse.clear();
  fine.coarsest = 3 * fine.A.n <= options.coarsest_max_dofs || options.max_levels == 1;
  if (fine.coarsest) return;
  fine.agg = Aggregate(fine_graph, &fine.num_aggs);
  BlockMatrix<kModes> C = SymbolicTransfer(fine, options.smooth_prolongator);
  int prev_nodes = fine.A.n;
  while (true) {
    coarse.emplace_back();
    Level<kModes>& L = coarse.back();
    L.A = std::move(C);
    const int level = static_cast<int>(coarse.size());
    if (kModes * L.A.n <= options.coarsest_max_dofs || level + 1 >= options.max_levels ||
        L.A.n >= prev_nodes) {
      L.coarsest = true;
      break;
    }
    Graph g;
    g.ptr.assign(1, 0);
    for (int i = 0; i < L.A.n; ++i) {
      for (int k = L.A.row_ptr[i]; k < L.A.row_ptr[i + 1]; ++k)
        if (L.A.col[k] != i) g.adj.push_back(L.A.col[k]);
      g.ptr.push_back(static_cast<int>(g.adj.size()));
    }
    L.agg = Aggregate(g, &L.num_aggs);
    prev_nodes = L.A.n;
    C = SymbolicTransfer(L, options.smooth_prolongator);
  }
}

SmoothedAggregationMultigrid::SmoothedAggregationMultigrid(
    const std::vector<std::vector<int>>& adjacency, const MultigridOptions& options)
    : impl_(std::make_unique<Impl>()) {
  std::string error;
  DRAPELAB_CHECK_INPUT(options.IsValid(&error), "multigrid options: " << error);
  impl_->options = options;
  const int n = static_cast<int>(adjacency.size());
  Graph& g = impl_->fine_graph;
  g.ptr.assign(1, 0);
  for (int i = 0; i < n; ++i) {
    std::vector<int> row = adjacency[i];
    std::sort(row.begin(), row.end());
    row.erase(std::unique(row.begin(), row.end()), row.end());
    for (int j : row) {
      DRAPELAB_CHECK_INPUT(j >= 0 && j < n && j != i, "multigrid adjacency: node "
                                                          << i << " has neighbour " << j
                                                          << " (expected 0.." << n - 1
                                                          << ", not itself)");
      DRAPELAB_CHECK_INPUT(
          std::find(adjacency[j].begin(), adjacency[j].end(), i) != adjacency[j].end(),
          "multigrid adjacency: not symmetric (" << i << " lists " << j << ", " << j
                                                 << " does not list " << i << ")");
    }
    g.adj.insert(g.adj.end(), row.begin(), row.end());
    g.ptr.push_back(static_cast<int>(g.adj.size()));
  }
}

SmoothedAggregationMultigrid::~SmoothedAggregationMultigrid() = default;

bool SmoothedAggregationMultigrid::Setup(const SymmetricCsc& A, const MatrixX3d& positions_m) {
  Impl& m = *impl_;
  const int n = m.fine_graph.size();
  DRAPELAB_CHECK_INPUT(A.n == 3 * n, "multigrid Setup: matrix has " << A.n << " rows, expected 3 × "
                                                                    << n << " free vertices");
  DRAPELAB_CHECK_INPUT(positions_m.rows() == n, "multigrid Setup: positions have "
                                                    << positions_m.rows() << " rows, expected "
                                                    << n);
  if (!m.symbolic_done || m.csc_n != A.n || m.csc_nnz != A.nnz()) {
    m.SymbolicFine(A);
    m.BuildCoarseLevels();
    m.symbolic_done = true;
  }
  // Fine values.
  BlockMatrix<3>& F = m.fine.A;
  for (auto& v : F.val) v.setZero();
  for (int k = 0; k < A.nnz(); ++k) {
    const double a = A.values[k];
    F.val[m.csc_block[k]].data()[m.csc_offset[k]] = a;
    if (m.mirror_block[k] >= 0) F.val[m.mirror_block[k]].data()[m.mirror_offset[k]] = a;
  }
  if (!PrepareSmoother(m.fine)) return false;
  if (m.fine.coarsest) return FactorizeDense(m.fine);
  // Near-null space: rigid modes about each aggregate's centroid at the current positions.
  m.fine.nullspace.resize(n);
  for (int a = 0; a < m.fine.num_aggs; ++a) {
    const int first = m.fine.agg_ptr[a], last = m.fine.agg_ptr[a + 1];
    Vector3d c = Vector3d::Zero();
    for (int q = first; q < last; ++q) c += positions_m.row(m.fine.agg_nodes[q]).transpose();
    c /= (last - first);
    for (int q = first; q < last; ++q) {
      const int i = m.fine.agg_nodes[q];
      const Vector3d p = positions_m.row(i).transpose() - c;
      Mat<3, kModes>& N = m.fine.nullspace[i];
      N.leftCols<3>().setIdentity();
      // Rotation about axis e_k: e_k × p.
      N.col(3) << 0, -p.z(), p.y();
      N.col(4) << p.z(), 0, -p.x();
      N.col(5) << -p.y(), p.x(), 0;
    }
  }
  const bool smooth = m.options.smooth_prolongator;
  NumericTransfer(m.fine, smooth, m.coarse[0].A);
  for (size_t l = 0; l < m.coarse.size(); ++l) {
    Level<kModes>& L = m.coarse[l];
    if (!PrepareSmoother(L)) return false;
    if (L.coarsest) return FactorizeDense(L);
    // Near-null space of level l+1: the R factors of level l's aggregates.
    const auto& R = l == 0 ? m.fine.coarse_nullspace : m.coarse[l - 1].coarse_nullspace;
    L.nullspace.assign(R.begin(), R.end());
    NumericTransfer(L, smooth, m.coarse[l + 1].A);
  }
  return true;
}

template <int B>
void SmoothedAggregationMultigrid::Impl::Cycle(const Level<B>& L, int level,
                                               const Eigen::VectorXd& b, Eigen::VectorXd& x) const {
  if (L.coarsest) {
    x = L.dense.solve(b);
    return;
  }
  const int sweeps = options.smoothing_sweeps;
  ForwardSweepFromZero(L, b, x);
  if (sweeps == 1) {
    ResidualAfterFirstSweep(L, x, L.r);
  } else {
    for (int s = 1; s < sweeps; ++s) GaussSeidel(L, b, x, true);
    SmootherResidual(L, b, x, L.r);
  }
  Eigen::VectorXd bc = Eigen::VectorXd::Zero(kModes * L.num_aggs), xc;
  for (int i = 0; i < L.A.n; ++i)
    for (int p = L.p_ptr[i]; p < L.p_ptr[i + 1]; ++p)
      bc.segment<kModes>(kModes * L.p_col[p]).noalias() +=
          L.p_val[p].transpose() * L.r.template segment<B>(B * i);
  CycleCoarse(level + 1, bc, xc);
  for (int i = 0; i < L.A.n; ++i)
    for (int p = L.p_ptr[i]; p < L.p_ptr[i + 1]; ++p)
      x.segment<B>(B * i).noalias() += L.p_val[p] * xc.segment<kModes>(kModes * L.p_col[p]);
  for (int s = 0; s < sweeps; ++s) GaussSeidel(L, b, x, false);
}

void SmoothedAggregationMultigrid::Apply(const Eigen::VectorXd& r, Eigen::VectorXd& z) const {
  DRAPELAB_CHECK_INPUT(r.size() == 3 * impl_->fine.A.n, "multigrid Apply: vector of "
                                                            << r.size() << ", expected "
                                                            << 3 * impl_->fine.A.n);
  impl_->Cycle(impl_->fine, 0, r, z);
}

int SmoothedAggregationMultigrid::num_levels() const {
  return 1 + static_cast<int>(impl_->coarse.size());
}

std::vector<int> SmoothedAggregationMultigrid::level_dofs() const {
  std::vector<int> d{3 * impl_->fine.A.n};
  for (const auto& L : impl_->coarse) d.push_back(kModes * L.A.n);
  return d;
}

PcgResult SolveMultigridPcg(const SymmetricCsc& A, const SmoothedAggregationMultigrid& M,
                            const Eigen::VectorXd& b, double relative_tolerance, int max_iterations,
                            Eigen::VectorXd& x) {
  PcgResult result;
  const int n = A.n;
  DRAPELAB_CHECK_INPUT(b.size() == n, "PCG: right-hand side of " << b.size() << ", expected " << n);
  if (x.size() != n) x.setZero(n);
  const double bnorm = b.norm();
  if (bnorm == 0.0) {
    x.setZero();
    result.converged = true;
    return result;
  }
  PcgWork work;
  A.Multiply(x, work.Ap);
  work.r = b - work.Ap;
  if (work.r.norm() > bnorm) {  // a warm start worse than zero
    x.setZero();
    work.r = b;
  }
  const PcgOutcome pcg = RunPcg(
      MultiplyBy(A), [&](const Eigen::VectorXd& r, Eigen::VectorXd& z) { M.Apply(r, z); },
      ResidualAtMost(relative_tolerance * bnorm), max_iterations, x, work);
  result.iterations = pcg.iterations;
  result.relative_residual = pcg.residual_norm / bnorm;
  result.converged = pcg.converged;
  return result;
}

}  // namespace drapelab::sim
