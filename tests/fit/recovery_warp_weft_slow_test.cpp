// Issue 8: the joint synthetic fit of bench/fit_bench.cpp's BM_Fit3ParametersWarpWeft — the seed's
// folded top-edge hang and the same fabric cut the other way (datasets/scenes/seed_top_edge*.json,
// 43×51 vertices), each measured on its 21×25 grid (1 mm noise, 3 % dropped, 3 outliers), started
// at shear ×2, bend_u ÷2, bend_v ×2. Before the pin fix: shear −86 %, rms 4.7 mm; after: shear
// +7.3 %, bend_u +0.3 %, bend_v −1.1 %, rms 2.88 mm, 3 LM iterations.
#include <cmath>

#include <gtest/gtest.h>

#include "fit/material_fit.h"
#include "fit/synthetic_measurement.h"
#include "sim/scene.h"
#include "sim/static_solver.h"
#include "testing/test_utils.h"

namespace drapelab::fit {
namespace {

TEST(RecoveryWarpWeft, JointFitRecoversShearWithin10AndBendingWithin5Percent) {
  std::vector<FitExperiment> experiments;
  Material truth;
  for (const char* name : {"seed_top_edge", "seed_top_edge_weft"}) {
    const sim::Scene scene = sim::LoadScene(
        (drapelab::testing::SourceDir() / "datasets" / "scenes" / (std::string(name) + ".json"))
            .string());
    truth = scene.material;
    const sim::DrapeResult drape = sim::SolveDrape(scene);
    ASSERT_TRUE(drape.summary.IsSolutionUsable()) << name;
    SyntheticMeasurementOptions m;
    m.grid.num_u = static_cast<int>(std::floor(scene.cloth.width_m / 0.02 + 1e-6));
    m.grid.num_v = static_cast<int>(std::floor(scene.cloth.height_m / 0.02 + 1e-6));
    m.grid.pitch_u_m = m.grid.pitch_v_m = 0.02;
    m.seed = 5 + experiments.size();
    FitExperiment ex;
    ex.name = name;
    ex.scene = scene;
    ex.scene.material.shear_N_m = 2.0 * truth.shear_N_m;
    ex.scene.material.bend_u_Nm = 0.5 * truth.bend_u_Nm;
    ex.scene.material.bend_v_Nm = 2.0 * truth.bend_v_Nm;
    ex.measured = MakeSyntheticMeasurement(drape.mesh, m);
    experiments.push_back(std::move(ex));
  }
  const FitSummary s = FitMaterial(experiments, FitOptions{});
  std::printf("%s\n", s.BriefReport().c_str());
  EXPECT_TRUE(s.converged);
  EXPECT_NEAR(s.material.shear_N_m / truth.shear_N_m, 1.0, 0.10);  // +7.3 %
  EXPECT_NEAR(s.material.bend_u_Nm / truth.bend_u_Nm, 1.0, 0.05);  // +0.3 %
  EXPECT_NEAR(s.material.bend_v_Nm / truth.bend_v_Nm, 1.0, 0.05);  // −1.1 %
  EXPECT_LT(s.rms_residual_m, 0.0035);                             // 2.88 mm
}

}  // namespace
}  // namespace drapelab::fit
