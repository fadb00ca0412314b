#include "core/units.h"

#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/material.h"

namespace drapelab {
namespace {

// FAST manual worked example: W = 168 g/m², C = 15.0 mm → B = W·C³·9.81e-6 = 5.56 µN·m.
TEST(Units, FastBendingRigidityFromBendingLengthMatchesTheWorkedExample) {
  const double density_kg_m2 = 168e-3;
  const double bending_length_m = units::MillimetresToMetres(15.0);
  const double b_Nm = units::BendingRigidityFromBendingLength(density_kg_m2, bending_length_m);
  EXPECT_NEAR(units::SIBendingToFast(b_Nm), 5.56, 0.005);
  // And FAST's own formula, B[µN·m] = W[g/m²]·C[mm]³·9.81e-6, digit for digit.
  EXPECT_NEAR(units::SIBendingToFast(b_Nm), 168.0 * 15.0 * 15.0 * 15.0 * 9.81e-6, 1e-12);
}

// Hand computation: 1 gf = 9.80665e-3 N; gf·cm²/cm = gf·cm = 9.80665e-3 N × 1e-2 m.
TEST(Units, KesBendingConvertsByGramForceCentimetres) {
  EXPECT_DOUBLE_EQ(units::KesBendingToSI(1.0), 9.80665e-5);
  // A typical shirting: B = 0.05 gf·cm²/cm = 4.903325 µN·m.
  EXPECT_NEAR(units::SIBendingToFast(units::KesBendingToSI(0.05)), 4.903325, 1e-9);
}

// 1 gf/cm/deg = 0.980665 N/m per degree = 0.980665·180/π N/m per radian = 56.18797 N/m.
TEST(Units, KesShearConvertsPerDegreeToPerRadian) {
  EXPECT_NEAR(units::KesShearToSI(1.0), 56.18796561619688, 1e-9);
  EXPECT_NEAR(units::KesShearToSI(0.5), 28.09398280809844, 1e-9);
}

TEST(Units, KesAndFastRoundTripThroughMaterial) {
  Material m;
  SetFromKes(m, KesValues{0.0312, 0.0871, 0.64});
  EXPECT_NEAR(m.bend_u_Nm, 0.0312 * 9.80665e-5, 1e-18);
  EXPECT_NEAR(m.shear_N_m, 0.64 * 0.980665 * 180 / std::numbers::pi, 1e-12);
  const KesValues kes = ToKes(m);
  EXPECT_NEAR(kes.bend_u_gf_cm2_per_cm, 0.0312, 1e-15);
  EXPECT_NEAR(kes.bend_v_gf_cm2_per_cm, 0.0871, 1e-15);
  EXPECT_NEAR(kes.shear_gf_per_cm_deg, 0.64, 1e-15);

  SetFromFast(m, FastValues{5.56, 7.1, 42.0});
  EXPECT_NEAR(m.bend_u_Nm, 5.56e-6, 1e-20);
  EXPECT_EQ(m.shear_N_m, 42.0);
  const FastValues fast = ToFast(m);
  EXPECT_NEAR(fast.bend_u_uNm, 5.56, 1e-12);
  EXPECT_NEAR(fast.bend_v_uNm, 7.1, 1e-12);
  // Between instruments: FAST 5.56 µN·m is 5.56e-6 / 9.80665e-5 gf·cm²/cm.
  EXPECT_NEAR(ToKes(m).bend_u_gf_cm2_per_cm, 5.56e-6 / 9.80665e-5, 1e-12);
}

// ASTM D1388 uses the 41.5° chord angle because there Peirce's C = l·(cos(θ/2)/(8 tan θ))^⅓ ≈ l/2.
TEST(Units, PeirceBendingLengthIsHalfTheOverhangAt41Point5Degrees) {
  const double overhang_m = 0.08;
  const double c = units::PeirceBendingLength(overhang_m, units::DegreesToRadians(41.5));
  EXPECT_NEAR(c / overhang_m, 0.5, 0.01);
  // At 30°: (cos 15° / (8 tan 30°))^⅓ = (0.9659258 / 4.6188022)^⅓ = 0.5935694.
  EXPECT_NEAR(units::PeirceBendingLength(1.0, units::DegreesToRadians(30.0)), 0.5935694, 1e-6);
  EXPECT_THROW(units::PeirceBendingLength(overhang_m, 0.0), InputError);
  EXPECT_THROW(units::PeirceBendingLength(-1.0, 0.5), InputError);
  EXPECT_THROW(units::PeirceBendingLength(1.0, std::numbers::pi / 2), InputError);
}

TEST(Units, LengthAndAngleConversionsInvert) {
  EXPECT_DOUBLE_EQ(units::MetresToMillimetres(units::MillimetresToMetres(20.0)), 20.0);
  EXPECT_DOUBLE_EQ(units::RadiansToDegrees(std::numbers::pi), 180.0);
  EXPECT_DOUBLE_EQ(units::SIShearToKes(units::KesShearToSI(0.37)), 0.37);
  EXPECT_DOUBLE_EQ(units::SIBendingToKes(units::KesBendingToSI(0.37)), 0.37);
}

TEST(Material, ParameterNamesRoundTripAndBadNamesAreInputErrors) {
  for (int k = 0; k < kNumMaterialParameters; ++k) {
    const auto p = static_cast<MaterialParameter>(k);
    EXPECT_EQ(MaterialParameterFromString(ToString(p)), p);
    EXPECT_EQ(MaterialParameterFromString(KeyWithUnit(p)), p);
    Material m;
    Set(m, p, 3.5 + k);
    EXPECT_EQ(Get(m, p), 3.5 + k);
  }
  try {
    MaterialParameterFromString("bend");
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown material parameter 'bend'"), std::string::npos);
  }
  Material bad;
  bad.density_kg_m2 = 0;
  EXPECT_THROW(bad.Validate(), InputError);
  bad = Material{};
  bad.shear_N_m = std::nan("");
  EXPECT_THROW(bad.Validate(), InputError);
  EXPECT_NO_THROW(Material{}.Validate());
}

}  // namespace
}  // namespace drapelab
