// Ground truth → noise → fit → compare (issue 8): measured meshes simulated with a known
// material, then 1 mm noise per coordinate, 3 % of vertices dropped and 3 gross outliers of 3 cm
// (fixed seeds), fitted from a wrong start.
#include <cmath>

#include <gtest/gtest.h>

#include "fit/fit_io.h"
#include "fit/material_fit.h"
#include "fit_testing.h"

namespace drapelab::fit {
namespace {

using namespace testing_helpers;

const ParameterEstimate& Estimate(const FitSummary& s, MaterialParameter p) {
  for (const ParameterEstimate& e : s.estimates)
    if (e.parameter == p) return e;
  throw std::logic_error("parameter not fitted");
}

void ExpectRecovered(const FitSummary& s, MaterialParameter p, double truth,
                     double relative_tolerance) {
  const ParameterEstimate& e = Estimate(s, p);
  const double rel_error = std::abs(e.value_si - truth) / truth;
  EXPECT_LT(rel_error, relative_tolerance)
      << ToString(p) << ": " << e.value_si << " vs truth " << truth;
  EXPECT_TRUE(e.determined) << ToString(p);
  EXPECT_LT(std::abs(e.value_si - truth), 3.0 * e.std_error_si)
      << ToString(p) << ": truth " << truth << " not within 3 SE (" << e.value_si << " ± "
      << e.std_error_si << ")";
}

TEST(Recovery, BendingFromACantileverWithin5Percent) {
  const sim::Scene scene = Template("cantilever");
  const Material truth = scene.material;  // B = 5e-5 N·m
  Material initial = truth;
  initial.bend_u_Nm = 2e-5;
  const FitExperiment ex =
      MakeExperiment(scene, truth, initial, Grid(30, 5, 0.005), Corrupted(11), "cantilever");
  FitOptions options;
  options.parameters = {MaterialParameter::kBendU};
  const FitSummary s = FitMaterial({ex}, options);
  SCOPED_TRACE(FitReportText(s));
  ASSERT_TRUE(s.converged) << s.message;
  ExpectRecovered(s, MaterialParameter::kBendU, truth.bend_u_Nm, 0.05);
  EXPECT_GE(s.experiments[0].num_outliers, 2);  // the gross errors are seen as such
  EXPECT_LT(s.residual_sigma_m, 2e-3);
}

TEST(Recovery, StretchFromAGravityDrapeIsReportedAsNotDetermined) {
  const sim::Scene scene = Template("top_edge_hang");
  const Material truth = scene.material;
  Material initial = truth;
  initial.stretch_u_N_m = 500.0;
  initial.stretch_v_N_m = 8000.0;
  const FitExperiment ex =
      MakeExperiment(scene, truth, initial, Grid(21, 25, 0.02), Corrupted(13), "top-edge hang");
  FitOptions options;
  options.parameters = {MaterialParameter::kStretchU, MaterialParameter::kStretchV};
  const FitSummary s = FitMaterial({ex}, options);
  SCOPED_TRACE(FitReportText(s));
  const ParameterEstimate& v = Estimate(s, MaterialParameter::kStretchV);
  EXPECT_FALSE(v.determined) << "stretch_v = " << v.value_si << " ± " << v.std_error_si;
  bool warned = false;
  for (const std::string& w : s.warnings)
    warned = warned || w.find("stretch_v is not determined") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(Recovery, JointFitOfTwoCantileversSharesBendingAlongUAndV) {
  const sim::Scene along_u = Template("cantilever");
  // The same test with the strip cut along v (weft): swap the cloth axes and the clamp range.
  sim::Scene along_v = along_u;
  std::swap(along_v.cloth.width_m, along_v.cloth.height_m);
  along_v.placement.u_axis = Vector3d(0, 0, 1);
  along_v.placement.v_axis = Vector3d(1, 0, 0);
  along_v.pins[0].v_range_m = along_u.pins[0].u_range_m;
  along_v.pins[0].u_range_m.reset();
  along_v.obstacles[0].min_m = Vector3d(-0.10, -0.03, -0.01);
  along_v.obstacles[0].max_m = Vector3d(0.02, -0.001, 0.04);
  Material truth = along_u.material;
  truth.bend_u_Nm = 5e-5;
  truth.bend_v_Nm = 2e-5;
  Material initial = truth;
  initial.bend_u_Nm = initial.bend_v_Nm = 1e-5;
  const FitExperiment eu =
      MakeExperiment(along_u, truth, initial, Grid(30, 5, 0.005), Corrupted(21), "cantilever warp");
  const FitExperiment ev =
      MakeExperiment(along_v, truth, initial, Grid(5, 30, 0.005), Corrupted(22), "cantilever weft");
  FitOptions options;
  options.parameters = {MaterialParameter::kBendU, MaterialParameter::kBendV};
  const FitSummary s = FitMaterial({eu, ev}, options);
  SCOPED_TRACE(FitReportText(s));
  ASSERT_TRUE(s.converged) << s.message;
  ASSERT_EQ(s.experiments.size(), 2u);
  ExpectRecovered(s, MaterialParameter::kBendU, truth.bend_u_Nm, 0.05);
  ExpectRecovered(s, MaterialParameter::kBendV, truth.bend_v_Nm, 0.05);
}

}  // namespace
}  // namespace drapelab::fit
