#pragma once
/// Unit conversions at the edges of drapelab (inside, everything is SI).
///
/// Instrument units:
///  - Kawabata KES-F: bending rigidity B in gf·cm²/cm, shear rigidity G in gf/(cm·degree).
///  - FAST (SiroFAST): bending rigidity B in µN·m, shear rigidity G in N/m.
/// Standard gravity g0 = 9.80665 m/s² defines the gram-force (1 gf = 9.80665e-3 N).
#include <numbers>

namespace drapelab::units {

inline constexpr double kStandardGravity_m_s2 = 9.80665;
inline constexpr double kGramForce_N = 9.80665e-3;
inline constexpr double kRadiansPerDegree = std::numbers::pi / 180.0;

constexpr double MillimetresToMetres(double mm) {
  return mm * 1e-3;
}
constexpr double MetresToMillimetres(double m) {
  return m * 1e3;
}
constexpr double DegreesToRadians(double deg) {
  return deg * kRadiansPerDegree;
}
constexpr double RadiansToDegrees(double rad) {
  return rad / kRadiansPerDegree;
}

/// KES-F bending rigidity (gf·cm²/cm) → N·m (per unit width): 1 gf·cm²/cm = 9.80665e-5 N·m.
constexpr double KesBendingToSI(double b_gf_cm2_per_cm) {
  return b_gf_cm2_per_cm * kGramForce_N * 1e-2;
}
constexpr double SIBendingToKes(double b_Nm) {
  return b_Nm / (kGramForce_N * 1e-2);
}

/// KES-F shear rigidity G (gf/cm/degree) → N/m per radian of shear angle:
/// 1 gf/cm = 0.980665 N/m, and per degree = 180/π per radian.
constexpr double KesShearToSI(double g_gf_per_cm_deg) {
  return g_gf_per_cm_deg * (kGramForce_N / 1e-2) / kRadiansPerDegree;
}
constexpr double SIShearToKes(double g_N_m) {
  return g_N_m * kRadiansPerDegree / (kGramForce_N / 1e-2);
}

/// FAST bending rigidity (µN·m) ↔ N·m.
constexpr double FastBendingToSI(double b_uNm) {
  return b_uNm * 1e-6;
}
constexpr double SIBendingToFast(double b_Nm) {
  return b_Nm * 1e6;
}
/// FAST shear rigidity G (N/m) is already SI.
constexpr double FastShearToSI(double g_N_m) {
  return g_N_m;
}
constexpr double SIShearToFast(double g_N_m) {
  return g_N_m;
}

/// Flexural rigidity from a bending length (Peirce 1930; FAST and ASTM D1388):
///   B = ρ g C³, ρ areal density (kg/m²), C bending length (m), g = 9.81 m/s² → N·m.
/// FAST's own formula B[µN·m] = W[g/m²] · C[mm]³ · 9.81e-6 is this with g = 9.81.
/// Example (FAST manual): W = 168 g/m², C = 15.0 mm → B = 5.56 µN·m.
constexpr double BendingRigidityFromBendingLength(double density_kg_m2, double bending_length_m,
                                                  double gravity_m_s2 = 9.81) {
  return density_kg_m2 * gravity_m_s2 * bending_length_m * bending_length_m * bending_length_m;
}

/// Peirce's bending length from a cantilever test: C = l · (cos(θ/2) / (8 tan θ))^(1/3),
/// l the overhang (m), θ the chord angle to the horizontal (rad). ASTM D1388 uses θ = 41.5°,
/// where C = l/2. (Peirce, J. Text. Inst. 21, 1930.)
double PeirceBendingLength(double overhang_m, double chord_angle_rad);

}  // namespace drapelab::units
