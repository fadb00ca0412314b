// The bending rigidity a Cusick drape coefficient implies (fit/drape_coefficient_fit.h): on the
// bundled Cusick experiment, the DCs its own drapes have at 2 and 8 times its bending rigidity
// (and at 1 time) give those factors back; nonsense is refused.
#include "fit/drape_coefficient_fit.h"

#include <cmath>
#include <cstdio>
#include <string>

#include <gtest/gtest.h>

#include "core/error.h"
#include "sim/drape_coefficient.h"
#include "sim/scene.h"
#include "sim/static_solver.h"
#include "testing/test_utils.h"

namespace drapelab::fit {
namespace {

sim::Scene Cusick() {
  return sim::LoadScene(
      (drapelab::testing::SourceDir() / "datasets" / "experiments" / "cusick.json").string());
}

double DcAt(sim::Scene scene, double factor) {
  scene.material.bend_u_Nm *= factor;
  scene.material.bend_v_Nm *= factor;
  const sim::DrapeResult r = sim::SolveDrape(scene);
  EXPECT_TRUE(r.summary.IsSolutionUsable()) << r.summary.BriefReport();
  return sim::CusickDrapeCoefficient(r.mesh, scene.obstacles.at(0)).coefficient;
}

TEST(BendingFromDc, TheExperimentsOwnCoefficientsGiveTheirRigiditiesBack) {
  const sim::Scene scene = Cusick();
  const double dc1 = DcAt(scene, 1), dc2 = DcAt(scene, 2), dc8 = DcAt(scene, 8);
  std::printf("DC at 1, 2, 8 × the scene's bending rigidity: %.4f %.4f %.4f\n", dc1, dc2, dc8);
  BendingFromDcOptions o;
  o.progress = [](int n, double f, double dc) {
    std::printf("  solve %d: factor %.4f, DC %.4f\n", n, f, dc);
  };
  const BendingFromDc r = FitBendingToDrapeCoefficient(scene, dc2, dc1, dc8, o);
  std::printf("factor %.4f in [%.4f, %.4f], DC there %.4f, %d nodes, %d solves\n", r.factor,
              r.factor_lower, r.factor_upper, r.dc_at_factor, r.nodes_at_factor, r.solves);
  // The estimate lies within the scatter of the drapes about their trend, σ = dc_scatter /
  // (d DC / d log factor) (the test asks 2σ). Measured: scatter 0.010, slope 0.25, σ 4.0 %.
  // (From the flat symmetric start, whose drapes have 4 or 8 nodes only, it was 0.042, 0.29 and
  // 14 % once the hem could no longer cut through the disk's rim; with the imperfect start the
  // drapes' folds change gradually with the rigidity.)
  const double relative_sigma = r.dc_scatter / r.trend_slope;
  std::printf("DC scatter %.4f, slope %.3f per e-fold: factor ± %.1f %%\n", r.dc_scatter,
              r.trend_slope, 100 * relative_sigma);
  EXPECT_LT(relative_sigma, 0.10) << "a DC determines the bending rigidity to 10 % (4.0 % here)";
  EXPECT_NEAR(std::log(r.factor / 2), 0, 2 * relative_sigma);
  // The interval's ends: 1 and 8, widened by 2σ of DC. Near 8 × the DC flattens towards 1 (0.84
  // at 4 ×, 0.96 at 16 ×), so the upper end is only bounded below.
  EXPECT_LT(r.factor_lower, 1.0);
  EXPECT_GT(r.factor_lower, std::exp(-4 * relative_sigma));
  EXPECT_GT(r.factor_upper, 8.0);
  EXPECT_NEAR(r.bend_u_Nm / scene.material.bend_u_Nm, r.factor, 1e-12);
  EXPECT_NEAR(r.bend_v_Nm / scene.material.bend_v_Nm, r.factor, 1e-12);
  EXPECT_FALSE(r.lower_at_bound);
  EXPECT_FALSE(r.upper_at_bound);
  // Folded (the drapes of this experiment have 5 to 8 nodes).
  EXPECT_GE(r.nodes_at_factor, 4);
  EXPECT_LE(r.nodes_at_factor, 10);
  EXPECT_EQ(r.solves, static_cast<int>(r.samples.size()));
  for (const auto& [f, dc] : r.samples) std::printf("  %.4f %.4f\n", f, dc);
}

TEST(BendingFromDc, NonsenseIsRefused) {
  const sim::Scene scene = Cusick();
  using drapelab::testing::InputErrorMessage;
  EXPECT_NE(InputErrorMessage([&] {
              FitBendingToDrapeCoefficient(scene, 0.4, 0.5, 0.6);
            }).find("DC_lower ≤ DC ≤ DC_upper"),
            std::string::npos);
  EXPECT_NE(InputErrorMessage([&] {
              FitBendingToDrapeCoefficient(scene, 1.0, 0.9, 1.0);
            }).find("finite bending"),
            std::string::npos);
  EXPECT_NE(InputErrorMessage([&] {
              FitBendingToDrapeCoefficient(scene, std::nan(""), 0.3, 0.5);
            }).find("DC_lower"),
            std::string::npos);
  sim::Scene no_disk = scene;
  no_disk.obstacles.clear();
  EXPECT_NE(InputErrorMessage([&] {
              FitBendingToDrapeCoefficient(no_disk, 0.4, 0.3, 0.5);
            }).find("exactly one disk"),
            std::string::npos);
  BendingFromDcOptions o;
  o.max_factor = 0.5;
  EXPECT_NE(InputErrorMessage([&] {
              FitBendingToDrapeCoefficient(scene, 0.4, 0.3, 0.5, o);
            }).find("max_factor"),
            std::string::npos);
  o = BendingFromDcOptions();
  o.specimens = 0;
  EXPECT_NE(InputErrorMessage([&] {
              FitBendingToDrapeCoefficient(scene, 0.4, 0.3, 0.5, o);
            }).find("specimens must be in [1, 20]"),
            std::string::npos);
  // Several specimens from a flat start would all drape the same.
  o.specimens = 3;
  sim::Scene flat = scene;
  flat.placement.imperfection_m = 0;
  EXPECT_NE(InputErrorMessage([&] {
              FitBendingToDrapeCoefficient(flat, 0.4, 0.3, 0.5, o);
            }).find("imperfect start"),
            std::string::npos);
  // Too few solves for the roots: a failure, not a wrong answer.
  o = BendingFromDcOptions();
  o.max_solves = 2;
  EXPECT_THROW(FitBendingToDrapeCoefficient(scene, 0.7, 0.6, 0.8, o), FailureError);
}

}  // namespace
}  // namespace drapelab::fit
