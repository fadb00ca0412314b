// Grid detection stages on the stand-alone synthetic grid (tests/measure/synthetic_grid.h).
#include "measure/grid_detection.h"

#include <cmath>
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "measure/synthetic_grid.h"
#include "testing/test_utils.h"

namespace drapelab::measure {
namespace {

struct Accuracy {
  int found = 0, within_1px = 0, wrong_label = 0;
  double rms_px = 0, max_px = 0;
};

Accuracy Evaluate(const std::vector<Corner>& corners, const testing::SyntheticGrid& s) {
  Accuracy a;
  double sum2 = 0;
  for (const auto& c : corners) {
    ++a.found;
    // Nearest true intersection, whatever its label.
    int best = -1;
    double best_d = 1e300;
    for (size_t k = 0; k < s.px_left.size(); ++k) {
      const double d = (s.px_left[k] - c.px).norm();
      if (d < best_d) {
        best_d = d;
        best = static_cast<int>(k);
      }
    }
    if (best_d <= 1.0) ++a.within_1px;
    if (best != c.i + s.grid.num_u * c.j) ++a.wrong_label;
    sum2 += best_d * best_d;
    a.max_px = std::max(a.max_px, best_d);
  }
  a.rms_px = a.found ? std::sqrt(sum2 / a.found) : 0;
  return a;
}

const testing::SyntheticGrid& Scene() {
  static const testing::SyntheticGrid scene = testing::RenderSyntheticGrid();
  return scene;
}

TEST(GridDetection, FindsLabelsAndLocatesEveryIntersectionOfACurvedSheet) {
  const auto& s = Scene();
  const GridDetection det = DetectGrid(s.left, s.mask, s.grid);
  const Accuracy a = Evaluate(det.corners, s);
  cv::imwrite((testing::TempDir() / "detection.png").string(), DrawDetection(s.left, det));
  RecordProperty("report", det.BriefReport());
  std::cout << det.BriefReport() << "\nfound " << a.found << "/" << s.px_left.size() << " rms "
            << a.rms_px << " max " << a.max_px << " wrong labels " << a.wrong_label << "\n";
  EXPECT_GE(a.found, 0.98 * s.px_left.size());
  EXPECT_GE(a.within_1px, 0.995 * a.found);
  EXPECT_EQ(a.wrong_label, 0);
  EXPECT_LE(a.rms_px, 0.3);
}

TEST(GridDetection, StagesReportSquaresAndNeighbourhoods) {
  const auto& s = Scene();
  const SquareSet squares = DetectSquares(s.left, s.mask, s.grid);
  // 20×24 grid squares, each with 2–4 edge neighbours.
  EXPECT_GE(squares.squares.size(), 0.98 * 20 * 24);
  EXPECT_LE(squares.squares.size(), 20 * 24);
  const Neighbourhoods nb = FindNeighbourhoods(squares);
  int interior_with_4 = 0, with_4_diag = 0;
  for (size_t k = 0; k < squares.squares.size(); ++k) {
    EXPECT_GE(nb.edge[k].size(), 2u);
    EXPECT_LE(nb.edge[k].size(), 4u);
    EXPECT_LE(nb.corner[k].size(), 4u)
        << "square " << k << " at " << squares.squares[k].centroid_px.transpose() << " edge "
        << nb.edge[k].size() << " line width " << squares.line_width_px;
    if (nb.edge[k].size() == 4) ++interior_with_4;
    if (nb.corner[k].size() == 4) ++with_4_diag;
  }
  EXPECT_GE(interior_with_4, 0.95 * 18 * 22);
  EXPECT_GE(with_4_diag, 0.9 * 18 * 22);
}

TEST(GridDetection, ImageWithoutGridFailsWithWhatWasFound) {
  testing::SyntheticGridOptions o;
  o.draw_grid = false;
  const auto s = testing::RenderSyntheticGrid(o);
  try {
    DetectGrid(s.left, s.mask, s.grid);
    FAIL() << "expected FailureError";
  } catch (const FailureError& e) {
    EXPECT_NE(std::string(e.what()).find("squares"), std::string::npos) << e.what();
  }
}

TEST(GridDetection, WrongGridSizeFails) {
  const auto& s = Scene();
  GridSpec small = s.grid;
  small.num_u = 11;
  small.num_v = 13;
  EXPECT_THROW(DetectGrid(s.left, s.mask, small), FailureError);
}

TEST(GridDetection, EmptyMaskFails) {
  const auto& s = Scene();
  const cv::Mat empty = cv::Mat::zeros(s.mask.size(), CV_8U);
  EXPECT_THROW(DetectGrid(s.left, empty, s.grid), FailureError);
}

TEST(GridDetection, OverridesRejectAndRelabel) {
  const auto& s = Scene();
  GridDetection det = DetectGrid(s.left, s.mask, s.grid);
  const auto path = testing::TempDir() / "override.json";
  std::ofstream(path)
      << R"({"reject": [[3, 4]], "relabel": [{"from": [0, 0], "to": [0, 0]}], "shift": [0, 0]})";
  const LabelOverrides ov = ReadLabelOverrides(path);
  const size_t before = det.corners.size();
  ApplyLabelOverrides(ov, s.grid, &det.corners);
  EXPECT_EQ(det.corners.size(), before - 1);
  for (const auto& c : det.corners) EXPECT_FALSE(c.i == 3 && c.j == 4);
  std::ofstream(path) << R"({"rejekt": []})";
  EXPECT_THROW(ReadLabelOverrides(path), InputError);
}

}  // namespace
}  // namespace drapelab::measure
