// Accuracy of the grid measurement on the datasets:: renderer's stereo scenes (tea towel with
// yellow lines, stripes and fluff texture; shading, shadows, blur and noise), against the
// renderer's exact truth: detection rate, label correctness, pixel and 3D error.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "datasets/test_scene.h"
#include "measure/measure_capture.h"
#include "testing/test_utils.h"
#include "truth_match.h"

namespace drapelab::measure {
namespace {

struct Variant {
  const char* name;
  double bend_radius_m, fold_angle_deg, yaw_deg, pitch_deg, blur_sigma_px, noise_sigma_dn;
  uint64_t seed;
};

void PrintTo(const Variant& v, std::ostream* os) {
  *os << v.name;
}

class MeasureAccuracy : public ::testing::TestWithParam<Variant> {};

TEST_P(MeasureAccuracy, MeetsTheIssueTargets) {
  const Variant v = GetParam();
  datasets::TestSceneOptions o;
  o.bend_radius_m = v.bend_radius_m;
  o.fold_angle_deg = v.fold_angle_deg;
  o.yaw_deg = v.yaw_deg;
  o.pitch_deg = v.pitch_deg;
  o.render.blur_sigma_px = v.blur_sigma_px;
  o.render.noise_sigma_dn = v.noise_sigma_dn;
  o.render.seed = v.seed;
  const datasets::TestStereoScene scene = datasets::MakeTestStereoScene(o);
  const auto& r = scene.render;
  const GridSpec grid = scene.pattern.grid;

  capture::Capture cap;
  cap.color = r.left;
  cap.mask = r.mask_left;
  cap.depth = r.depth_left;
  const MeasureResult m = MeasureCapture(cap, grid, r.right, &r.calibration);
  cv::imwrite((testing::TempDir() / (std::string(v.name) + "_overlay.png")).string(),
              DrawOverlay(r.left, m));

  const auto& t = r.corners;
  int visible = 0;
  for (int k = 0; k < t.size(); ++k) visible += t.visible_left(k);
  std::map<std::pair<int, int>, int> truth_of;
  for (int k = 0; k < t.size(); ++k) truth_of[{t.ij(k, 0), t.ij(k, 1)}] = k;

  int found_visible = 0, within_1px = 0, wrong_label = 0, n3d = 0, stereo = 0;
  double sum2_px = 0, sum2_3d = 0, max_px = 0, sum2_border = 0, sum2_interior = 0;
  int n_border = 0, n_interior = 0;
  for (const auto& c : m.corners) {
    // Nearest visible true intersection, whatever its label.
    double best_d = 0;
    const int best = testing_truth::NearestVisibleLeft(t, c.px_left, &best_d);
    if (best_d <= 1.0)
      ++within_1px;
    else if (std::getenv("MEASURE_VERBOSE"))
      std::cout << "  off: (" << c.i << "," << c.j << ") " << best_d << " px\n";
    const int labelled = truth_of.at({c.i, c.j});
    if (best != labelled) ++wrong_label;
    if (t.visible_left(labelled)) ++found_visible;
    const double e = (t.px_left.row(labelled).transpose() - c.px_left).norm();
    sum2_px += e * e;
    if (std::getenv("MEASURE_DUMP"))
      std::fprintf(stderr, "E %s %d %d %.3f %.3f %.4f %.4f\n", v.name, c.i, c.j, c.px_left.x(),
                   c.px_left.y(), c.px_left.x() - t.px_left(labelled, 0),
                   c.px_left.y() - t.px_left(labelled, 1));
    const bool border = c.i == 0 || c.j == 0 || c.i == grid.num_u - 1 || c.j == grid.num_v - 1;
    (border ? sum2_border : sum2_interior) += e * e;
    (border ? n_border : n_interior)++;
    max_px = std::max(max_px, e);
    if (c.source != CornerSource::kNone) {
      sum2_3d += (t.xyz.row(labelled).transpose() - c.xyz_m).squaredNorm();
      ++n3d;
      if (c.source == CornerSource::kStereo) ++stereo;
    }
  }
  const int n = static_cast<int>(m.corners.size());
  const double rms_px = std::sqrt(sum2_px / std::max(1, n));
  const double rms_3d = std::sqrt(sum2_3d / std::max(1, n3d));
  std::cout << v.name << ": " << m.BriefReport() << "\n  found " << found_visible << "/" << visible
            << " visible, within 1 px " << within_1px << "/" << n << ", wrong labels "
            << wrong_label << ", pixel rms " << rms_px << " (max " << max_px << "), 3D rms "
            << rms_3d * 1e3 << " mm over " << n3d << " (" << stereo
            << " stereo); pixel rms interior " << std::sqrt(sum2_interior / std::max(1, n_interior))
            << " border " << std::sqrt(sum2_border / std::max(1, n_border)) << "\n";
  EXPECT_GE(found_visible, 0.98 * visible);
  EXPECT_GE(within_1px, 0.995 * n);
  EXPECT_EQ(wrong_label, 0);
  EXPECT_LE(rms_px, 0.3);
  EXPECT_LE(rms_3d, 1.5e-3);
  EXPECT_GE(stereo, 0.9 * n);
}

INSTANTIATE_TEST_SUITE_P(
    Scenes, MeasureAccuracy,
    ::testing::Values(Variant{"bent", 0.8, 0.0, 0.0, 0.0, 0.5, 1.5, 1},
                      Variant{"folds_yaw", 0.8, 12.0, 15.0, 0.0, 0.5, 1.5, 2},
                      Variant{"pitch_blur_noise", 1.2, 6.0, -10.0, 10.0, 1.0, 3.0, 3},
                      Variant{"flat", 0.0, 0.0, 0.0, 0.0, 0.5, 1.5, 4}),
    [](const ::testing::TestParamInfo<Variant>& info) { return std::string(info.param.name); });

}  // namespace
}  // namespace drapelab::measure
