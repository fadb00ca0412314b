#include "core/material.h"

#include <cmath>

#include "core/error.h"
#include "core/units.h"

namespace drapelab {

namespace {
constexpr std::array<std::string_view, kNumMaterialParameters> kNames = {
    "stretch_u", "stretch_v", "shear", "bend_u", "bend_v"};
constexpr std::array<std::string_view, kNumMaterialParameters> kKeys = {
    "stretch_u_N_m", "stretch_v_N_m", "shear_N_m", "bend_u_Nm", "bend_v_Nm"};
}  // namespace

void Material::Validate(const std::string& what) const {
  DRAPELAB_CHECK_INPUT(
      std::isfinite(density_kg_m2) && density_kg_m2 > 0,
      what << ": density_kg_m2 must be positive and finite, got " << density_kg_m2);
  for (int k = 0; k < kNumMaterialParameters; ++k) {
    const auto p = static_cast<MaterialParameter>(k);
    const double v = Get(*this, p);
    DRAPELAB_CHECK_INPUT(std::isfinite(v) && v >= 0,
                         what << ": " << KeyWithUnit(p) << " must be finite and ≥ 0, got " << v);
  }
}

std::string_view ToString(MaterialParameter p) {
  return kNames[static_cast<int>(p)];
}
std::string_view KeyWithUnit(MaterialParameter p) {
  return kKeys[static_cast<int>(p)];
}

MaterialParameter MaterialParameterFromString(std::string_view name) {
  for (int k = 0; k < kNumMaterialParameters; ++k) {
    if (kNames[k] == name || kKeys[k] == name) return static_cast<MaterialParameter>(k);
  }
  throw InputError("unknown material parameter '" + std::string(name) +
                   "' (expected one of stretch_u, stretch_v, shear, bend_u, bend_v)");
}

double Get(const Material& m, MaterialParameter p) {
  switch (p) {
    case MaterialParameter::kStretchU:
      return m.stretch_u_N_m;
    case MaterialParameter::kStretchV:
      return m.stretch_v_N_m;
    case MaterialParameter::kShear:
      return m.shear_N_m;
    case MaterialParameter::kBendU:
      return m.bend_u_Nm;
    case MaterialParameter::kBendV:
      return m.bend_v_Nm;
  }
  DRAPELAB_CHECK(false, "bad MaterialParameter " << static_cast<int>(p));
}

void Set(Material& m, MaterialParameter p, double value) {
  switch (p) {
    case MaterialParameter::kStretchU:
      m.stretch_u_N_m = value;
      return;
    case MaterialParameter::kStretchV:
      m.stretch_v_N_m = value;
      return;
    case MaterialParameter::kShear:
      m.shear_N_m = value;
      return;
    case MaterialParameter::kBendU:
      m.bend_u_Nm = value;
      return;
    case MaterialParameter::kBendV:
      m.bend_v_Nm = value;
      return;
  }
  DRAPELAB_CHECK(false, "bad MaterialParameter " << static_cast<int>(p));
}

KesValues ToKes(const Material& m) {
  return {units::SIBendingToKes(m.bend_u_Nm), units::SIBendingToKes(m.bend_v_Nm),
          units::SIShearToKes(m.shear_N_m)};
}
FastValues ToFast(const Material& m) {
  return {units::SIBendingToFast(m.bend_u_Nm), units::SIBendingToFast(m.bend_v_Nm),
          units::SIShearToFast(m.shear_N_m)};
}
void SetFromKes(Material& m, const KesValues& kes) {
  m.bend_u_Nm = units::KesBendingToSI(kes.bend_u_gf_cm2_per_cm);
  m.bend_v_Nm = units::KesBendingToSI(kes.bend_v_gf_cm2_per_cm);
  m.shear_N_m = units::KesShearToSI(kes.shear_gf_per_cm_deg);
}
void SetFromFast(Material& m, const FastValues& fast) {
  m.bend_u_Nm = units::FastBendingToSI(fast.bend_u_uNm);
  m.bend_v_Nm = units::FastBendingToSI(fast.bend_v_uNm);
  m.shear_N_m = units::FastShearToSI(fast.shear_N_m);
}

}  // namespace drapelab
