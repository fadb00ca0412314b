#include "sim/energies.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

#include "sim/element_kernels.h"

namespace drapelab::sim {
namespace {

Matrix3d Skew(const Vector3d& v) {
  Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

}  // namespace

TriangleEnergy StretchShearEnergy(const TriangleRest& rest, const TriangleStiffness& k,
                                  const Vector3d& x0, const Vector3d& x1, const Vector3d& x2,
                                  HessianMode mode) {
  // The factored form of sim/element_kernels.h, expanded into the dense 9-vector / 9×9 matrix.
  const Vector3d& al = rest.alpha_1_m;
  const Vector3d& be = rest.beta_1_m;
  const detail::StretchShearFactors f = detail::ComputeStretchShear(rest, k, x0, x1, x2, mode);
  TriangleEnergy out;
  out.energy_J = f.energy_J;
  for (int i = 0; i < 3; ++i) out.gradient_N.segment<3>(3 * i) = al[i] * f.gu + be[i] * f.gv;
  if (mode == HessianMode::kNone) return out;
  Vector3d s[3];
  for (int i = 0; i < 3; ++i) s[i] = al[i] * f.wv + be[i] * f.wu;
  for (int i = 0; i < 3; ++i) {
    for (int j = i; j < 3; ++j) {
      const Matrix3d block = detail::StretchShearBlock(f, al[i], be[i], s[i], al[j], be[j], s[j]);
      out.hessian_N_m.block<3, 3>(3 * i, 3 * j) = block;
      if (j != i) out.hessian_N_m.block<3, 3>(3 * j, 3 * i) = block.transpose();
    }
  }
  return out;
}

DihedralAngleDerivatives DihedralAngleWithDerivatives(const Vector3d& x0, const Vector3d& x1,
                                                      const Vector3d& x2, const Vector3d& x3,
                                                      bool with_hessian) {
  // θ = atan2(s, c) with e = x1−x0, a = x2−x0, b = x3−x0,
  //   s = ‖e‖ D, D = e·(a×b)   (since (e×a)×(b×e) = −D e, s = −((e×a)×(b×e))·ê),
  //   c = (e×a)·(b×e) = (e·b)(a·e) − (e·e)(a·b).
  // Derivatives are taken in the 9 variables (e, a, b) and mapped to x0..x3.
  if (!with_hessian) {  // closed form (sim/element_kernels.h), much cheaper
    const detail::DihedralGradient g = detail::ComputeDihedralGradient(x0, x1, x2, x3);
    DihedralAngleDerivatives out;
    out.angle_rad = g.angle_rad;
    for (int k = 0; k < 4; ++k) out.gradient.segment<3>(3 * k) = g.g[k];
    return out;
  }
  using Vector9 = Eigen::Matrix<double, 9, 1>;
  using Matrix9 = Eigen::Matrix<double, 9, 9>;
  const Vector3d e = x1 - x0, a = x2 - x0, b = x3 - x0;
  const double L = e.norm();
  const double D = e.dot(a.cross(b));
  const double p = e.dot(b), q = a.dot(e), r = e.dot(e), t = a.dot(b);
  const double s = L * D;
  const double c = p * q - r * t;
  const double R = s * s + c * c;

  DihedralAngleDerivatives out;
  out.angle_rad = std::atan2(s, c);

  Vector9 gD, gL = Vector9::Zero(), gp = Vector9::Zero(), gq = Vector9::Zero(),
              gr = Vector9::Zero(), gt = Vector9::Zero();
  gD << a.cross(b), b.cross(e), e.cross(a);
  const Vector3d eh = e / L;
  gL.head<3>() = eh;
  gp.head<3>() = b;
  gp.tail<3>() = e;
  gq.head<3>() = a;
  gq.segment<3>(3) = e;
  gr.head<3>() = 2.0 * e;
  gt.segment<3>(3) = b;
  gt.tail<3>() = a;
  const Vector9 gs = D * gL + L * gD;
  const Vector9 gc = q * gp + p * gq - t * gr - r * gt;
  const Vector9 gtheta = (c * gs - s * gc) / R;

  auto map_gradient = [](const Vector9& g9) {
    Vector12d g;
    g.segment<3>(3) = g9.head<3>();
    g.segment<3>(6) = g9.segment<3>(3);
    g.segment<3>(9) = g9.tail<3>();
    g.head<3>() = -(g9.head<3>() + g9.segment<3>(3) + g9.tail<3>());
    return g;
  };
  out.gradient = map_gradient(gtheta);

  const Matrix3d I = Matrix3d::Identity();
  Matrix9 hD = Matrix9::Zero();
  hD.block<3, 3>(0, 3) = -Skew(b);
  hD.block<3, 3>(0, 6) = Skew(a);
  hD.block<3, 3>(3, 6) = -Skew(e);
  hD.block<3, 3>(3, 0) = hD.block<3, 3>(0, 3).transpose();
  hD.block<3, 3>(6, 0) = hD.block<3, 3>(0, 6).transpose();
  hD.block<3, 3>(6, 3) = hD.block<3, 3>(3, 6).transpose();
  Matrix9 hs = L * hD + gL * gD.transpose() + gD * gL.transpose();
  hs.block<3, 3>(0, 0) += D * (I - eh * eh.transpose()) / L;
  // c'' = q p'' + p q'' − t r'' − r t'' + p'q'ᵀ + q'p'ᵀ − r't'ᵀ − t'r'ᵀ.
  Matrix9 hc =
      gp * gq.transpose() + gq * gp.transpose() - gr * gt.transpose() - gt * gr.transpose();
  hc.block<3, 3>(0, 6) += q * I;  // p'' couples e and b
  hc.block<3, 3>(6, 0) += q * I;
  hc.block<3, 3>(0, 3) += p * I;  // q'' couples e and a
  hc.block<3, 3>(3, 0) += p * I;
  hc.block<3, 3>(0, 0) -= 2.0 * t * I;  // r'' = 2I on e
  hc.block<3, 3>(3, 6) -= r * I;        // t'' couples a and b
  hc.block<3, 3>(6, 3) -= r * I;
  // θ'' = (c s'' − s c'')/R + (s'c'ᵀ − c's'ᵀ)/R − θ' (2 s s' + 2 c c')ᵀ/R; the antisymmetric
  // part cancels, so take the symmetric part.
  const Vector9 w = 2.0 * (s * gs + c * gc) / R;
  const Matrix9 h9 =
      (c * hs - s * hc) / R - 0.5 * (gtheta * w.transpose() + w * gtheta.transpose());

  // Map with x0 = −(e + a + b) coefficients: H12[k][l] for k,l ≥ 1 is h9[k−1][l−1].
  Matrix12d& H = out.hessian;
  H.block<9, 9>(3, 3) = h9;
  for (int l = 0; l < 3; ++l) {
    const Matrix3d col =
        -(h9.block<3, 3>(0, 3 * l) + h9.block<3, 3>(3, 3 * l) + h9.block<3, 3>(6, 3 * l));
    H.block<3, 3>(0, 3 + 3 * l) = col;
    H.block<3, 3>(3 + 3 * l, 0) = col.transpose();
  }
  H.block<3, 3>(0, 0) = -(H.block<3, 3>(0, 3) + H.block<3, 3>(0, 6) + H.block<3, 3>(0, 9));
  return out;
}

HingeEnergy BendEnergy(const HingeRest& rest, double bend_Nm, const Vector3d& x0,
                       const Vector3d& x1, const Vector3d& x2, const Vector3d& x3,
                       HessianMode mode) {
  const bool need_theta_hessian = mode == HessianMode::kExact;
  const DihedralAngleDerivatives d =
      DihedralAngleWithDerivatives(x0, x1, x2, x3, need_theta_hessian);
  const double K = bend_Nm * detail::HingeGeometricFactor(rest);
  HingeEnergy out;
  out.energy_J = K * d.angle_rad * d.angle_rad;
  out.gradient_N = 2.0 * K * d.angle_rad * d.gradient;
  if (mode == HessianMode::kNone) return out;
  out.hessian_N_m = 2.0 * K * d.gradient * d.gradient.transpose();
  if (need_theta_hessian) out.hessian_N_m += 2.0 * K * d.angle_rad * d.hessian;
  return out;
}

}  // namespace drapelab::sim
