#pragma once
/// Per-element energy kernels (STYLE.md: free functions returning fixed-size values), with
/// the strain definitions of sim/strain.h. Energies integrate over the rest area (DESIGN.md):
///  - stretch (Baraff & Witkin 1998 eq. 10 with C = ‖w‖−1, scaled by the rest area ā):
///      E = ½ ā (k_u (‖w_u‖−1)² + k_v (‖w_v‖−1)²)
///  - shear (BW eq. 11, C = w_u·w_v):  E = ½ ā k_shear (w_u·w_v)²
///  - bend (Grinspun et al. 2003 discrete-shell hinge, flat rest angle):
///      E = ½ B_e θ² ‖ē‖²/(Ā1+Ā2) = (1/6) B_e θ² · 3‖ē‖²/(Ā1+Ā2),
///    so that a cylinder of curvature κ on the regular grid stores ½ B κ² per unit area.
/// Gradients and Hessians are derived by hand (see energies.cpp) and checked against finite
/// differences in tests/sim/energies_test.cpp. Positions are metres, energies joules, gradients
/// newtons, Hessians N/m. Vertex order of the 9/12-vectors: x0, x1, x2[, x3], each x,y,z.
#include "core/types.h"
#include "sim/strain.h"

namespace drapelab::sim {

/// How a per-element Hessian is returned.
enum class HessianMode {
  kExact = 0,  ///< the true second derivative (may be indefinite)
  kProjected,  ///< positive semi-definite: stretch with the negative (compressive) transverse
               ///< term clamped to 0; shear and bend in Gauss–Newton form (the curvature
               ///< terms s·∂²s, θ·∂²θ dropped); both are PSD by construction
  kNone,       ///< energy and gradient only
};

/// Stiffness of a triangle (N/m). Energy is linear in each of them.
struct TriangleStiffness {
  double stretch_u_N_m = 0.0;
  double stretch_v_N_m = 0.0;
  double shear_N_m = 0.0;
};

struct TriangleEnergy {
  double energy_J = 0.0;
  Vector9d gradient_N = Vector9d::Zero();
  Matrix9d hessian_N_m = Matrix9d::Zero();
};

/// Stretch + shear of one triangle with rest data `rest` at positions x0,x1,x2 (m).
TriangleEnergy StretchShearEnergy(const TriangleRest& rest, const TriangleStiffness& stiffness,
                                  const Vector3d& x0, const Vector3d& x1, const Vector3d& x2,
                                  HessianMode mode = HessianMode::kExact);

struct HingeEnergy {
  double energy_J = 0.0;
  Vector12d gradient_N = Vector12d::Zero();
  Matrix12d hessian_N_m = Matrix12d::Zero();
};

/// Gradient (Vector12d, 1/m) and Hessian (Matrix12d, 1/m²) of the signed dihedral angle of
/// sim/strain.h DihedralAngle with respect to x0..x3. Undefined when a triangle is degenerate.
struct DihedralAngleDerivatives {
  double angle_rad = 0.0;
  Vector12d gradient = Vector12d::Zero();
  Matrix12d hessian = Matrix12d::Zero();
};
DihedralAngleDerivatives DihedralAngleWithDerivatives(const Vector3d& x0, const Vector3d& x1,
                                                      const Vector3d& x2, const Vector3d& x3,
                                                      bool with_hessian = true);

/// Bending energy of one hinge with flexural rigidity bend_Nm (B_e, N·m; HingeBendingRigidity).
HingeEnergy BendEnergy(const HingeRest& rest, double bend_Nm, const Vector3d& x0,
                       const Vector3d& x1, const Vector3d& x2, const Vector3d& x3,
                       HessianMode mode = HessianMode::kExact);

/// Stiffness of a triangle for a material.
inline TriangleStiffness StiffnessOf(const Material& m) {
  return {m.stretch_u_N_m, m.stretch_v_N_m, m.shear_N_m};
}

}  // namespace drapelab::sim
