#pragma once
/// Fixed-pattern assembly of per-element Hessians into a symmetric sparse matrix on the free
/// degrees of freedom (3 per unpinned vertex). The pattern and, for every element, the slots its
/// 3×3 blocks land in are computed once per mesh; assembly then writes values in place
/// (ipc-toolkit style: kernels return fixed-size matrices, one assembler scatters them).
#include <vector>

#include <Eigen/Core>

#include "core/types.h"
#include "sim/strain.h"

namespace drapelab::sim {

/// Symmetric n×n matrix stored as its upper triangle in compressed sparse columns (row indices
/// sorted within each column) — the layout CHOLMOD (stype = 1) and Eigen (Upper) read directly.
struct SymmetricCsc {
  int n = 0;
  std::vector<int> col_ptr;    ///< n+1 column starts
  std::vector<int> row_index;  ///< nnz row indices, ≤ column
  std::vector<double> values;  ///< nnz values

  int nnz() const { return static_cast<int>(values.size()); }
  /// y = A x with the full symmetric A (x, y: n).
  void Multiply(const Eigen::VectorXd& x, Eigen::VectorXd& y) const;
  /// The diagonal, n.
  Eigen::VectorXd Diagonal() const;
};

/// Assembles element Hessians of a mesh into a SymmetricCsc on the free DOFs.
class HessianAssembler {
 public:
  /// `free_slot_of_vertex`: for each vertex its free-vertex slot (DOFs 3s..3s+2) or −1 when
  /// pinned. Elements: the mesh triangles and the hinges.
  HessianAssembler(const std::vector<int>& free_slot_of_vertex, const MatrixX3i& triangles,
                   const std::vector<Hinge>& hinges);

  SymmetricCsc& matrix() { return matrix_; }
  const SymmetricCsc& matrix() const { return matrix_; }
  void SetZero();

  /// Adds the 9×9 Hessian of triangle t (vertex order of `triangles`) to `values` (a buffer of
  /// nnz doubles with this pattern; default the matrix's own values).
  void AddTriangle(int t, const Matrix9d& hessian, double* values = nullptr) {
    AddElement<3>(triangle_slots_[t], hessian, values ? values : matrix_.values.data());
  }
  /// Adds the 12×12 Hessian of hinge h (order v0, v1, v2, v3).
  void AddHinge(int h, const Matrix12d& hessian, double* values = nullptr) {
    AddElement<4>(hinge_slots_[h], hessian, values ? values : matrix_.values.data());
  }
  /// Adds a 3×3 block to the diagonal of free vertex slot s.
  void AddDiagonalBlock(int slot, const Matrix3d& block);
  /// Adds `value` to every diagonal entry.
  void AddToDiagonal(double value);
  /// Positions of the n diagonal entries in values.
  const std::vector<int>& diagonal_positions() const { return diagonal_position_; }

  /// Per element vertex pair (a ≤ b, row-major over the upper triangle of the element's
  /// vertices): where its 3×3 block lands. Entry (row 3I+α, column 3J+β) of the block (I ≤ J the
  /// two free slots) is at values position p_β + α with p_0 = position, p_1 = p_0 + stride,
  /// p_2 = p_1 + stride + 1 (stride = length of column 3J); the block is stored transposed when
  /// the slots are in reverse order; position −1 when a vertex is pinned. 8 bytes, so the slot
  /// tables stream fast.
  struct PairSlot {
    int position = -1;
    short stride = 0;
    bool transposed = false;
    bool diagonal = false;
    int p(int beta) const { return position + beta * stride + (beta == 2 ? 1 : 0); }
  };
  template <int K>
  struct ElementSlots {
    PairSlot pair[K * (K + 1) / 2];
  };
  /// Slots of triangle t / hinge h (pairs in the order of AddTriangle / AddHinge).
  const ElementSlots<3>& triangle_slots(int t) const { return triangle_slots_[t]; }
  const ElementSlots<4>& hinge_slots(int h) const { return hinge_slots_[h]; }
  /// Adds the 3×3 block B (rows: the pair's first vertex a, columns: its second vertex b) of an
  /// element Hessian to `values` through slot s; B is any callable B(row, col) → double (only the
  /// upper triangle of a diagonal block is read). Used by the fused assembly, which never forms
  /// the dense element matrix; entries are computed where they are stored.
  template <typename Block>
  static void AddBlock(const PairSlot& s, const Block& B, double* v) {
    if (s.position < 0) return;
    const int p0 = s.position, p1 = p0 + s.stride, p2 = p1 + s.stride + 1;
    if (s.diagonal) {
      v[p0] += B(0, 0);
      v[p1] += B(0, 1);
      v[p1 + 1] += B(1, 1);
      v[p2] += B(0, 2);
      v[p2 + 1] += B(1, 2);
      v[p2 + 2] += B(2, 2);
    } else if (!s.transposed) {  // column β of vertex b's slot, rows α of vertex a's slot
      for (int alpha = 0; alpha < 3; ++alpha) {
        v[p0 + alpha] += B(alpha, 0);
        v[p1 + alpha] += B(alpha, 1);
        v[p2 + alpha] += B(alpha, 2);
      }
    } else {  // vertex a's slot is the column: store Bᵀ
      for (int alpha = 0; alpha < 3; ++alpha) {
        v[p0 + alpha] += B(0, alpha);
        v[p1 + alpha] += B(1, alpha);
        v[p2 + alpha] += B(2, alpha);
      }
    }
  }

 private:
  template <int K>
  void AddElement(const ElementSlots<K>& slots, const Eigen::Matrix<double, 3 * K, 3 * K>& H,
                  double* v) {
    int p = 0;
    for (int a = 0; a < K; ++a) {
      for (int b = a; b < K; ++b, ++p) {
        const PairSlot& s = slots.pair[p];
        if (s.position < 0) continue;
        const int pos[3] = {s.p(0), s.p(1), s.p(2)};
        if (s.diagonal) {
          for (int beta = 0; beta < 3; ++beta) {
            for (int alpha = 0; alpha <= beta; ++alpha)
              v[pos[beta] + alpha] += H(3 * a + alpha, 3 * a + beta);
          }
        } else if (!s.transposed) {
          // Block rows = vertex a, columns = vertex b.
          for (int beta = 0; beta < 3; ++beta) {
            for (int alpha = 0; alpha < 3; ++alpha)
              v[pos[beta] + alpha] += H(3 * a + alpha, 3 * b + beta);
          }
        } else {
          for (int beta = 0; beta < 3; ++beta) {
            for (int alpha = 0; alpha < 3; ++alpha)
              v[pos[beta] + alpha] += H(3 * b + alpha, 3 * a + beta);
          }
        }
      }
    }
  }

  SymmetricCsc matrix_;
  std::vector<int> diagonal_position_;
  std::vector<ElementSlots<3>> triangle_slots_;
  std::vector<ElementSlots<4>> hinge_slots_;
};

}  // namespace drapelab::sim
