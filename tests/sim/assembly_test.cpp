// The fused assembly of ClothEnergy::Evaluate (factored kernels scattered block by block) against
// the plain sum of the dense per-element kernels of sim/energies.h, which the finite-difference
// tests of energies_test check; and the closed-form dihedral gradient against the one derived
// with the Hessian.
#include <cmath>
#include <random>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "sim/assembler.h"
#include "sim/cloth_energy.h"
#include "sim/energies.h"
#include "sim/scene.h"
#include "sim/static_solver.h"
#include "sim/strain.h"

namespace drapelab::sim {
namespace {

/// Dense symmetric matrix of a SymmetricCsc.
Eigen::MatrixXd Dense(const SymmetricCsc& A) {
  Eigen::MatrixXd D = Eigen::MatrixXd::Zero(A.n, A.n);
  for (int c = 0; c < A.n; ++c) {
    for (int k = A.col_ptr[c]; k < A.col_ptr[c + 1]; ++k) {
      D(A.row_index[k], c) = A.values[k];
      D(c, A.row_index[k]) = A.values[k];
    }
  }
  return D;
}

struct Reference {
  double elastic_J = 0.0;
  Eigen::VectorXd gradient;  // elastic part only, full 3N
  Eigen::MatrixXd hessian;   // free DOFs
};

Reference KernelSum(const DrapeProblem& p, const std::vector<int>& slot, const MatrixX3d& x,
                    HessianMode mode) {
  const int n = p.mesh.num_vertices();
  int nf = 0;
  for (int s : slot) nf += s >= 0;
  Reference r;
  r.gradient.setZero(3 * n);
  r.hessian.setZero(3 * nf, 3 * nf);
  auto X = [&](int v) { return Vector3d(x.row(v).transpose()); };
  auto add = [&](const int* v, int k, const Eigen::VectorXd& g, const Eigen::MatrixXd& H) {
    for (int a = 0; a < k; ++a) {
      r.gradient.segment<3>(3 * v[a]) += g.segment<3>(3 * a);
      for (int b = 0; b < k; ++b) {
        if (slot[v[a]] < 0 || slot[v[b]] < 0) continue;
        r.hessian.block<3, 3>(3 * slot[v[a]], 3 * slot[v[b]]) += H.block<3, 3>(3 * a, 3 * b);
      }
    }
  };
  for (int t = 0; t < p.mesh.num_triangles(); ++t) {
    const int v[3] = {p.mesh.triangles(t, 0), p.mesh.triangles(t, 1), p.mesh.triangles(t, 2)};
    const TriangleRest rest =
        ComputeTriangleRest(p.mesh.uv.row(v[0]).transpose(), p.mesh.uv.row(v[1]).transpose(),
                            p.mesh.uv.row(v[2]).transpose());
    const TriangleEnergy e =
        StretchShearEnergy(rest, StiffnessOf(p.material), X(v[0]), X(v[1]), X(v[2]), mode);
    r.elastic_J += e.energy_J;
    add(v, 3, e.gradient_N, e.hessian_N_m);
  }
  for (const Hinge& h : BuildHinges(p.mesh)) {
    const int v[4] = {h.v0, h.v1, h.v2, h.v3};
    const HingeRest rest =
        ComputeHingeRest(p.mesh.uv.row(v[0]).transpose(), p.mesh.uv.row(v[1]).transpose(),
                         p.mesh.uv.row(v[2]).transpose(), p.mesh.uv.row(v[3]).transpose());
    const HingeEnergy e = BendEnergy(rest, HingeBendingRigidity(rest, p.material), X(v[0]), X(v[1]),
                                     X(v[2]), X(v[3]), mode);
    r.elastic_J += e.energy_J;
    add(v, 4, e.gradient_N, e.hessian_N_m);
  }
  return r;
}

TEST(Assembly, FusedAssemblyEqualsSumOfElementKernels) {
  Scene scene;
  scene.cloth.width_m = 0.06;
  scene.cloth.height_m = 0.05;
  scene.cloth.spacing_m = 0.01;
  scene.material.bend_u_Nm = 3e-5;  // anisotropic, so the hinge weights matter
  scene.material.bend_v_Nm = 1e-5;
  scene.material.stretch_v_N_m = 1200;
  PinSpec pin;
  pin.u_range_m = Vector2d(0, 0.02);
  pin.v_range_m = Vector2d(0.05, 0.05);
  scene.pins = {pin};
  scene.obstacles.clear();
  const DrapeProblem p = BuildDrapeProblem(scene);
  std::vector<int> slot(p.mesh.num_vertices(), 0);
  for (int v : p.pinned_vertices) slot[v] = -1;
  int next = 0;
  for (int& s : slot) s = s < 0 ? -1 : next++;
  const ClothEnergy energy(p, slot);
  HessianAssembler assembler = energy.MakeAssembler();
  // A random crumple: stretched, compressed (the projection clamps) and folded elements.
  std::mt19937 rng(3);
  std::normal_distribution<double> n01(0.0, 1.0);
  MatrixX3d x = p.mesh.xyz;
  for (int v = 0; v < x.rows(); ++v)
    x.row(v) = (0.9 * x.row(v).transpose() + 0.003 * Vector3d(n01(rng), n01(rng), 2.0 * n01(rng)))
                   .transpose();
  for (HessianMode mode : {HessianMode::kExact, HessianMode::kProjected, HessianMode::kNone}) {
    {
      Eigen::VectorXd g;
      const EnergyTerms terms = energy.Evaluate(x, p.material, &g, &assembler, mode);
      const Reference r = KernelSum(p, slot, x, mode);
      const double elastic = terms.stretch_shear_J + terms.bend_J;
      EXPECT_NEAR(elastic, r.elastic_J, 1e-13 * std::abs(r.elastic_J)) << static_cast<int>(mode);
      // Gravity is the only per-vertex term here: take it out.
      Eigen::VectorXd g_elastic = g;
      const Eigen::VectorXd mass = p.material.density_kg_m2 * energy.lumped_area_m2();
      for (int v = 0; v < x.rows(); ++v) g_elastic.segment<3>(3 * v) += mass[v] * p.gravity_m_s2;
      EXPECT_LT((g_elastic - r.gradient).norm(), 1e-12 * r.gradient.norm())
          << static_cast<int>(mode);
      if (mode == HessianMode::kNone) continue;
      const Eigen::MatrixXd H = Dense(assembler.matrix());
      EXPECT_LT((H - r.hessian).norm(), 1e-12 * r.hessian.norm()) << static_cast<int>(mode);
    }
  }
}

TEST(Assembly, ClosedFormDihedralGradientEqualsTheDerivedOne) {
  std::mt19937 rng(11);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    Vector3d x[4];
    for (auto& p : x) p = Vector3d(n01(rng), n01(rng), n01(rng));
    const DihedralAngleDerivatives full =
        DihedralAngleWithDerivatives(x[0], x[1], x[2], x[3], true);
    const DihedralAngleDerivatives fast =
        DihedralAngleWithDerivatives(x[0], x[1], x[2], x[3], false);
    EXPECT_NEAR(fast.angle_rad, full.angle_rad, 1e-14);
    EXPECT_LT((fast.gradient - full.gradient).norm(), 1e-11 * full.gradient.norm()) << trial;
  }
}

}  // namespace
}  // namespace drapelab::sim
