#pragma once
/// Internal to drapelab_sim (not a public API): the per-element math of sim/energies.h in the
/// factored form that both the public kernels (StretchShearEnergy, BendEnergy, which expand it
/// into dense 9×9 / 12×12 matrices) and the fused assembly of ClothEnergy::Evaluate (which
/// scatters it block by block, with no dense element matrix) are built from, so the finite-
/// difference tests of the kernels guard the assembly too.
///
/// Stretch + shear of a triangle (BW, sim/energies.h). With w_u = Σ α_i x_i, w_v = Σ β_i x_i,
/// n_u = w_u/‖w_u‖, c_u = 1 − 1/‖w_u‖ (clamped at 0 when projected), s_i = α_i w_v + β_i w_u
/// (= ∂(w_u·w_v)/∂x_i) and ā the rest area, the 3×3 Hessian block of vertices i, j is
///   H_ij = (ā k_u c_u α_iα_j + ā k_v c_v β_iβ_j + ā k_s (w_u·w_v)(α_iβ_j + β_iα_j)) I
///          + α_iα_j U + β_iβ_j V + ā k_s s_i s_jᵀ,
///   U = ā k_u (1 − c_u) n_u n_uᵀ,  V = ā k_v (1 − c_v) n_v n_vᵀ
/// (the (w_u·w_v) I term is dropped when projected: Gauss–Newton shear). 1 − c = 1/‖w‖ > 0, so
/// the projected blocks form a PSD matrix (sums of PSD rank-1 terms and c ≥ 0 identities).
///
/// Bend: θ of sim/strain.h DihedralAngle with its gradient in closed form (Bridson et al. 2003):
/// with e = x1 − x0, n_A = e × (x2 − x0), n_B = (x3 − x0) × e (the triangles' normals),
///   ∂θ/∂x2 = ‖e‖ n_A/‖n_A‖²,  ∂θ/∂x3 = ‖e‖ n_B/‖n_B‖²  (both wings rising fold the hinge),
///   ∂θ/∂x0 = −(1 − t_2) ∂θ/∂x2 − (1 − t_3) ∂θ/∂x3,  ∂θ/∂x1 = −t_2 ∂θ/∂x2 − t_3 ∂θ/∂x3,
/// t_k = (x_k − x0)·e/‖e‖² (the foot of x_k on the edge). The Gauss–Newton (projected) hinge
/// Hessian is 2K ∇θ ∇θᵀ, one rank-1 block 2K g_a g_bᵀ per vertex pair.
#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

#include "core/types.h"
#include "sim/energies.h"
#include "sim/strain.h"

namespace drapelab::sim::detail {

struct StretchShearFactors {
  double energy_J = 0.0;
  Vector3d gu, gv;  ///< ∂E/∂w_u, ∂E/∂w_v, N; the gradient of vertex i is α_i gu + β_i gv
  Vector3d wu, wv;
  double iu = 0.0, iv = 0.0, iuv = 0.0;  ///< identity coefficients, N/m
  double shear_a = 0.0;                  ///< ā k_s, N/m
  Matrix3d U, V;                         ///< N/m
};

/// Energy, gradient factors and (mode ≠ kNone) Hessian factors of one triangle.
inline StretchShearFactors ComputeStretchShear(const TriangleRest& rest, const TriangleStiffness& k,
                                               const Vector3d& x0, const Vector3d& x1,
                                               const Vector3d& x2, HessianMode mode) {
  const Vector3d& al = rest.alpha_1_m;
  const Vector3d& be = rest.beta_1_m;
  StretchShearFactors f;
  f.wu = al[0] * x0 + al[1] * x1 + al[2] * x2;
  f.wv = be[0] * x0 + be[1] * x1 + be[2] * x2;
  const double a = rest.area_m2;
  const double lu = f.wu.norm(), lv = f.wv.norm();
  const double su = lu - 1.0, sv = lv - 1.0, sh = f.wu.dot(f.wv);
  // A collapsed direction has no defined unit vector; any unit vector gives a valid subgradient.
  const double inv_lu = lu > 1e-300 ? 1.0 / lu : 0.0, inv_lv = lv > 1e-300 ? 1.0 / lv : 0.0;
  const Vector3d nu = lu > 1e-300 ? Vector3d(inv_lu * f.wu) : Vector3d::UnitX();
  const Vector3d nv = lv > 1e-300 ? Vector3d(inv_lv * f.wv) : Vector3d::UnitY();
  f.energy_J =
      0.5 * a * (k.stretch_u_N_m * su * su + k.stretch_v_N_m * sv * sv + k.shear_N_m * sh * sh);
  f.gu = a * (k.stretch_u_N_m * su * nu + k.shear_N_m * sh * f.wv);
  f.gv = a * (k.stretch_v_N_m * sv * nv + k.shear_N_m * sh * f.wu);
  if (mode == HessianMode::kNone) return f;
  // ∂²/∂w² of ½(‖w‖−1)² = ŵŵᵀ + (1 − 1/‖w‖)(I − ŵŵᵀ) = c I + (1 − c) ŵŵᵀ.
  double cu = lu > 1e-300 ? 1.0 - inv_lu : 0.0;
  double cv = lv > 1e-300 ? 1.0 - inv_lv : 0.0;
  const bool projected = mode == HessianMode::kProjected;
  if (projected) {
    cu = std::max(cu, 0.0);
    cv = std::max(cv, 0.0);
  }
  f.iu = a * k.stretch_u_N_m * cu;
  f.iv = a * k.stretch_v_N_m * cv;
  f.iuv = projected ? 0.0 : a * k.shear_N_m * sh;
  f.shear_a = a * k.shear_N_m;
  f.U = (a * k.stretch_u_N_m * (1.0 - cu)) * (nu * nu.transpose());
  f.V = (a * k.stretch_v_N_m * (1.0 - cv)) * (nv * nv.transpose());
  return f;
}

/// The Hessian block H_ij (rows vertex i, columns vertex j) from the factors; s_i, s_j the
/// shear-condition gradients α_i w_v + β_i w_u.
inline Matrix3d StretchShearBlock(const StretchShearFactors& f, double al_i, double be_i,
                                  const Vector3d& s_i, double al_j, double be_j,
                                  const Vector3d& s_j) {
  const double aa = al_i * al_j, bb = be_i * be_j, ab = al_i * be_j + be_i * al_j;
  Matrix3d B = aa * f.U + bb * f.V + (f.shear_a * s_i) * s_j.transpose();
  B.diagonal().array() += f.iu * aa + f.iv * bb + f.iuv * ab;
  return B;
}

struct DihedralGradient {
  double angle_rad = 0.0;
  Vector3d g[4];  ///< ∂θ/∂x_k, 1/m
};

/// θ (as DihedralAngle) and its closed-form gradient. Undefined when a triangle is degenerate.
inline DihedralGradient ComputeDihedralGradient(const Vector3d& x0, const Vector3d& x1,
                                                const Vector3d& x2, const Vector3d& x3) {
  const Vector3d e = x1 - x0, a = x2 - x0, b = x3 - x0;
  const Vector3d nA = e.cross(a), nB = b.cross(e);
  const double e2 = e.squaredNorm(), L = std::sqrt(e2);
  DihedralGradient d;
  // Same expression as DihedralAngle: s = ‖e‖ e·(a×b) = ‖e‖ b·n_A, c = n_A·n_B.
  d.angle_rad = std::atan2(L * b.dot(nA), nA.dot(nB));
  d.g[2] = (L / nA.squaredNorm()) * nA;
  d.g[3] = (L / nB.squaredNorm()) * nB;
  const double t2 = a.dot(e) / e2, t3 = b.dot(e) / e2;
  d.g[0] = -(1.0 - t2) * d.g[2] - (1.0 - t3) * d.g[3];
  d.g[1] = -t2 * d.g[2] - t3 * d.g[3];
  return d;
}

/// ½ ‖ē‖²/(Ā1+Ā2): the hinge energy is B_e · this · θ².
inline double HingeGeometricFactor(const HingeRest& rest) {
  return 0.5 * rest.edge_length_m * rest.edge_length_m / rest.area_sum_m2;
}

}  // namespace drapelab::sim::detail
