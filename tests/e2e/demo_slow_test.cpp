// `drapelab demo` end to end: synthetic stereo render → capture → measure → maps → fit (two
// specimens, joint fit), scored against the render's ground truth (the demo scene's material is the
// truth).
#include <cmath>
#include <fstream>
#include <regex>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "testing/test_utils.h"

namespace drapelab {
namespace {

namespace fs = std::filesystem;

TEST(Demo, RunsThePipelineAndRecoversBendingAndShearWithin15PercentFromStereoImages) {
  const fs::path out = testing::TempDir() / "demo";
  const auto r = testing::RunDrapelab("demo --out '" + out.string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* f :
       {"synth/left.png", "synth/right.png", "synth/calib.yaml", "synth/truth.h5", "cap.h5",
        "mesh.h5", "corners.csv", "overlay.png", "maps/stats.csv", "maps/strain_u_pct_uv.png",
        "maps/curvature_u_1_m_image.png", "fit.json", "fit_report.txt", "fit_report.png",
        "second/synth/left.png", "second/mesh.h5", "second/fit_scene.json"}) {
    EXPECT_TRUE(fs::exists(out / f)) << f;
  }
  // Capture: depth against the rendered truth (issue 5: median ≤ 1.5 mm, ≥ 95 % valid).
  std::smatch m;
  ASSERT_TRUE(std::regex_search(
      r.output, m,
      std::regex(R"(depth valid ([0-9.]+)% of cloth pixels, median \|depth error\| ([0-9.]+) mm)")))
      << r.output;
  EXPECT_GE(std::stod(m[1]), 95.0);
  EXPECT_LE(std::stod(m[2]), 1.5);
  // Measure: the targets of issue 6 (≥ 98 % of visible intersections, 3D RMS ≤ 1.5 mm at ~1 m).
  ASSERT_TRUE(std::regex_search(
      r.output, m,
      std::regex(R"(measure +([0-9]+) of ([0-9]+) visible intersections, 3D RMS ([0-9.]+) mm)")))
      << r.output;
  EXPECT_GE(std::stod(m[1]), 0.98 * std::stod(m[2]));
  EXPECT_LE(std::stod(m[3]), 1.5);
  // Fit (issue 8: bending and shear within 15 % through the pipeline): the joint fit of the seed's
  // top-edge hang (its vertical folds bend the cloth along u) and the same hang of a specimen cut
  // the other way (bending along v); truth shear 50 N/m, B_u = B_v = 1e-5 N·m.
  nlohmann::json fit;
  std::ifstream(out / "fit.json") >> fit;
  EXPECT_TRUE(fit.at("converged").get<bool>());
  ASSERT_EQ(fit.at("experiments").size(), 2u);
  for (const auto& [key, truth] : {std::pair<std::string, double>{"shear_N_m", 50.0},
                                   {"bend_u_Nm", 1e-5},
                                   {"bend_v_Nm", 1e-5}}) {
    const double value = fit.at("material").at(key).get<double>();
    EXPECT_NEAR(value, truth, 0.15 * truth) << key << "\n" << r.output;
  }
}

}  // namespace
}  // namespace drapelab
