// The bending rigidity from the mean DC of several specimens (BendingFromDcOptions::specimens):
// on the bundled Cusick experiment, the mean DC of three of its own drapes at 2 times its bending
// rigidity (imperfection seeds 1–3) gives 2 back, with three drapes per rigidity in the fit.
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "fit/drape_coefficient_fit.h"
#include "sim/drape_coefficient.h"
#include "sim/scene.h"
#include "sim/static_solver.h"
#include "testing/test_utils.h"

namespace drapelab::fit {
namespace {

TEST(BendingFromDcSpecimens, TheMeanOfThreeDrapesGivesTheirRigidityBack) {
  const sim::Scene scene = sim::LoadScene(
      (drapelab::testing::SourceDir() / "datasets" / "experiments" / "cusick.json").string());
  ASSERT_GT(scene.placement.imperfection_m, 0);
  constexpr int kSpecimens = 3;
  // The target: three specimens at 2 × the rigidity, as a test of three specimens reports them.
  double dc_mean = 0, dc_min = 1, dc_max = -1;
  for (int k = 0; k < kSpecimens; ++k) {
    sim::Scene s = scene;
    s.material.bend_u_Nm *= 2;
    s.material.bend_v_Nm *= 2;
    s.placement.imperfection_seed += k;
    const sim::DrapeResult r = sim::SolveDrape(s);
    ASSERT_TRUE(r.summary.IsSolutionUsable()) << r.summary.BriefReport();
    const sim::DrapeCoefficient dc = sim::CusickDrapeCoefficient(r.mesh, s.obstacles.at(0));
    std::printf("target specimen %d (seed %u): DC %.4f, %d nodes\n", k + 1,
                s.placement.imperfection_seed, dc.coefficient, dc.nodes);
    dc_mean += dc.coefficient / kSpecimens;
    dc_min = std::min(dc_min, dc.coefficient);
    dc_max = std::max(dc_max, dc.coefficient);
  }
  BendingFromDcOptions o;
  o.specimens = kSpecimens;
  const BendingFromDc r = FitBendingToDrapeCoefficient(scene, dc_mean, dc_min, dc_max, o);
  const double relative_sigma = r.dc_scatter / r.trend_slope;
  std::printf(
      "target DC %.4f (%.4f–%.4f); factor %.4f in [%.4f, %.4f], ±%.1f %% (scatter of the means "
      "%.4f, one specimen's SD %.4f, slope %.3f); %d rigidities, %d drapes\n",
      dc_mean, dc_min, dc_max, r.factor, r.factor_lower, r.factor_upper, 100 * relative_sigma,
      r.dc_scatter, r.dc_specimen_sd, r.trend_slope, r.solves, r.drapes);
  for (const auto& [dc, nodes] : r.specimens_at_factor)
    std::printf("  at the estimate: DC %.4f, %d nodes\n", dc, nodes);
  EXPECT_EQ(r.specimens, kSpecimens);
  EXPECT_EQ(r.drapes, kSpecimens * r.solves);
  ASSERT_EQ(static_cast<int>(r.specimens_at_factor.size()), kSpecimens);
  double mean_at = 0;
  for (const auto& [dc, nodes] : r.specimens_at_factor) mean_at += dc / kSpecimens;
  EXPECT_NEAR(r.dc_at_factor, mean_at, 1e-12);
  // The specimens of one rigidity differ (their folds do), so their SD is positive.
  EXPECT_GT(r.dc_specimen_sd, 0.0);
  // The estimate lies within 2σ of the truth, σ from the means' scatter about their trend.
  EXPECT_LT(relative_sigma, 0.10);
  EXPECT_NEAR(std::log(r.factor / 2), 0, 2 * relative_sigma);
  // The interval holds the truth: the specimens' range, widened by their scatter.
  EXPECT_LT(r.factor_lower, 2.0);
  EXPECT_GT(r.factor_upper, 2.0);
  EXPECT_FALSE(r.lower_at_bound);
  EXPECT_FALSE(r.upper_at_bound);
}

}  // namespace
}  // namespace drapelab::fit
