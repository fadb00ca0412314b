#include "sim/assembler.h"

#include <algorithm>

#include "core/error.h"

namespace drapelab::sim {

void SymmetricCsc::Multiply(const Eigen::VectorXd& x, Eigen::VectorXd& y) const {
  y.setZero(n);
  for (int c = 0; c < n; ++c) {
    const double xc = x[c];
    double acc = 0.0;
    for (int k = col_ptr[c]; k < col_ptr[c + 1]; ++k) {
      const int r = row_index[k];
      const double a = values[k];
      if (r == c) {
        acc += a * xc;
      } else {
        acc += a * x[r];
        y[r] += a * xc;
      }
    }
    y[c] += acc;
  }
}

Eigen::VectorXd SymmetricCsc::Diagonal() const {
  Eigen::VectorXd d(n);
  for (int c = 0; c < n; ++c) d[c] = values[col_ptr[c + 1] - 1];  // the last row of a column is c
  return d;
}

HessianAssembler::HessianAssembler(const std::vector<int>& free_slot_of_vertex,
                                   const MatrixX3i& triangles, const std::vector<Hinge>& hinges) {
  int num_slots = 0;
  for (int s : free_slot_of_vertex) num_slots = std::max(num_slots, s + 1);
  // Upper neighbours: for slot J, the slots I < J coupled to it by an element.
  std::vector<std::vector<int>> upper(num_slots);
  auto couple = [&](const int* verts, int k) {
    for (int a = 0; a < k; ++a) {
      for (int b = 0; b < k; ++b) {
        const int I = free_slot_of_vertex[verts[a]], J = free_slot_of_vertex[verts[b]];
        if (I >= 0 && J >= 0 && I < J) upper[J].push_back(I);
      }
    }
  };
  for (int t = 0; t < triangles.rows(); ++t) {
    const int v[3] = {triangles(t, 0), triangles(t, 1), triangles(t, 2)};
    couple(v, 3);
  }
  for (const Hinge& h : hinges) {
    const int v[4] = {h.v0, h.v1, h.v2, h.v3};
    couple(v, 4);
  }
  for (auto& list : upper) {
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
  }
  for (const auto& list : upper) {
    DRAPELAB_CHECK(3 * list.size() + 1 <= 32767, "a vertex has too many neighbours");
  }
  const int n = 3 * num_slots;
  matrix_.n = n;
  matrix_.col_ptr.assign(n + 1, 0);
  for (int J = 0; J < num_slots; ++J) {
    for (int beta = 0; beta < 3; ++beta) {
      const int c = 3 * J + beta;
      matrix_.col_ptr[c + 1] =
          matrix_.col_ptr[c] + 3 * static_cast<int>(upper[J].size()) + beta + 1;
    }
  }
  matrix_.row_index.resize(matrix_.col_ptr[n]);
  matrix_.values.assign(matrix_.col_ptr[n], 0.0);
  diagonal_position_.resize(n);
  for (int J = 0; J < num_slots; ++J) {
    for (int beta = 0; beta < 3; ++beta) {
      const int c = 3 * J + beta;
      int k = matrix_.col_ptr[c];
      for (int I : upper[J]) {
        for (int alpha = 0; alpha < 3; ++alpha) matrix_.row_index[k++] = 3 * I + alpha;
      }
      for (int alpha = 0; alpha <= beta; ++alpha) matrix_.row_index[k++] = 3 * J + alpha;
      diagonal_position_[c] = k - 1;
    }
  }
  auto pair_slot = [&](int va, int vb) {
    PairSlot s;
    int I = free_slot_of_vertex[va], J = free_slot_of_vertex[vb];
    if (I < 0 || J < 0) return s;
    if (I == J) {
      s.diagonal = true;
      s.position = matrix_.col_ptr[3 * J] + 3 * static_cast<int>(upper[J].size());
      s.stride = static_cast<short>(matrix_.col_ptr[3 * J + 1] - matrix_.col_ptr[3 * J]);
      return s;
    }
    if (I > J) {
      std::swap(I, J);
      s.transposed = true;
    }
    const auto it = std::lower_bound(upper[J].begin(), upper[J].end(), I);
    DRAPELAB_CHECK(it != upper[J].end() && *it == I, "assembler pattern is missing a pair");
    const int index = static_cast<int>(it - upper[J].begin());
    s.position = matrix_.col_ptr[3 * J] + 3 * index;
    s.stride = static_cast<short>(matrix_.col_ptr[3 * J + 1] - matrix_.col_ptr[3 * J]);
    return s;
  };
  triangle_slots_.resize(triangles.rows());
  for (int t = 0; t < triangles.rows(); ++t) {
    int p = 0;
    for (int a = 0; a < 3; ++a) {
      for (int b = a; b < 3; ++b)
        triangle_slots_[t].pair[p++] = pair_slot(triangles(t, a), triangles(t, b));
    }
  }
  hinge_slots_.resize(hinges.size());
  for (size_t h = 0; h < hinges.size(); ++h) {
    const int v[4] = {hinges[h].v0, hinges[h].v1, hinges[h].v2, hinges[h].v3};
    int p = 0;
    for (int a = 0; a < 4; ++a) {
      for (int b = a; b < 4; ++b) hinge_slots_[h].pair[p++] = pair_slot(v[a], v[b]);
    }
  }
}

void HessianAssembler::SetZero() {
  std::fill(matrix_.values.begin(), matrix_.values.end(), 0.0);
}

void HessianAssembler::AddDiagonalBlock(int slot, const Matrix3d& block) {
  double* v = matrix_.values.data();
  for (int beta = 0; beta < 3; ++beta) {
    const int last = diagonal_position_[3 * slot + beta];  // entry (3s+β, 3s+β)
    for (int alpha = 0; alpha <= beta; ++alpha) v[last - beta + alpha] += block(alpha, beta);
  }
}

void HessianAssembler::AddToDiagonal(double value) {
  for (int p : diagonal_position_) matrix_.values[p] += value;
}

}  // namespace drapelab::sim
