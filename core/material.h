#pragma once
/// Material: the cloth parameters of DESIGN.md, SI.
#include <array>
#include <string>
#include <string_view>

namespace drapelab {

/// Baraff–Witkin cloth material (DESIGN.md "Conventions of the physical model").
struct Material {
  double density_kg_m2 = 0.2;     ///< areal density ρ, kg/m²
  double stretch_u_N_m = 2000.0;  ///< k_u, stretch stiffness along u (warp), N/m
  double stretch_v_N_m = 2000.0;  ///< k_v, stretch stiffness along v (weft), N/m
  double shear_N_m = 50.0;        ///< k_shear, in-plane shear rigidity per radian, N/m
  double bend_u_Nm = 1e-5;        ///< B_u, flexural rigidity for curvature along u, N·m
  double bend_v_Nm = 1e-5;        ///< B_v, flexural rigidity for curvature along v, N·m

  /// Throws InputError naming the field unless every value is finite and positive
  /// (density > 0, stiffnesses ≥ 0; bending may be 0).
  void Validate(const std::string& what = "material") const;
};

/// The fitted/estimable parameters, in the order and with the names of `drapelab fit --params`.
enum class MaterialParameter { kStretchU = 0, kStretchV, kShear, kBendU, kBendV };
inline constexpr int kNumMaterialParameters = 5;

/// "stretch_u", "stretch_v", "shear", "bend_u", "bend_v".
std::string_view ToString(MaterialParameter p);
/// The scene/fit.json key with its unit: "stretch_u_N_m", ..., "bend_v_Nm".
std::string_view KeyWithUnit(MaterialParameter p);
/// Parses a --params name (without unit); throws InputError listing the valid names.
MaterialParameter MaterialParameterFromString(std::string_view name);
/// Value of one parameter in SI; and setter.
double Get(const Material& m, MaterialParameter p);
void Set(Material& m, MaterialParameter p, double value);

/// Material values in instrument units, for reports.
struct KesValues {
  double bend_u_gf_cm2_per_cm;
  double bend_v_gf_cm2_per_cm;
  double shear_gf_per_cm_deg;
};
struct FastValues {
  double bend_u_uNm;
  double bend_v_uNm;
  double shear_N_m;
};
KesValues ToKes(const Material& m);
FastValues ToFast(const Material& m);
/// Sets bending and shear of `m` from instrument values (other fields unchanged).
void SetFromKes(Material& m, const KesValues& kes);
void SetFromFast(Material& m, const FastValues& fast);

}  // namespace drapelab
