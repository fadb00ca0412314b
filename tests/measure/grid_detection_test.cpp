// Grid detection stages on the stand-alone synthetic grid (tests/measure/synthetic_grid.h).
#include "measure/grid_detection.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <utility>
#include <vector>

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

// A mask that stops short of the cloth — stereo depth missing on part of it (converging cameras
// with SGBM's left band, a shadow) — cuts the grid: the cut side has no accepted squares beyond
// it, like the margin beyond the grid's border, but the image shows the grid going on (square
// basins rejected for lying off the mask). The labels must come from the real border opposite.
TEST(GridDetection, AMaskCuttingThroughTheGridIsNotTakenForItsBorder) {
  const auto& s = Scene();
  const int u = s.grid.num_u;
  // Cut between columns 6 and 7 (keep the right part), or between rows 8 and 9 (keep the top).
  struct Cut {
    const char* name;
    bool keep(int i, int j) const { return vertical ? i >= 7 : j >= 9; }
    bool vertical;
  };
  for (const Cut cut : {Cut{"left part cut off", true}, Cut{"bottom part cut off", false}}) {
    cv::Mat mask = s.mask.clone();
    for (int y = 0; y < mask.rows; ++y)
      for (int x = 0; x < mask.cols; ++x) {
        // The cut runs midway between the two grid lines, row by row (or column by column).
        if (cut.vertical) {
          const int j = std::clamp(
              static_cast<int>(
                  std::lround((s.px_left[6].y() - y) /
                              (s.px_left[6].y() - s.px_left[6 + u * (s.grid.num_v - 1)].y()) *
                              (s.grid.num_v - 1))),
              0, s.grid.num_v - 1);
          const double x_cut = 0.5 * (s.px_left[6 + u * j].x() + s.px_left[7 + u * j].x());
          if (x < x_cut) mask.at<uint8_t>(y, x) = 0;
        } else {
          const int i = std::clamp(
              static_cast<int>(std::lround((x - s.px_left[u * 8].x()) /
                                           (s.px_left[u * 8 + u - 1].x() - s.px_left[u * 8].x()) *
                                           (u - 1))),
              0, u - 1);
          const double y_cut = 0.5 * (s.px_left[i + u * 8].y() + s.px_left[i + u * 9].y());
          if (y > y_cut) mask.at<uint8_t>(y, x) = 0;
        }
      }
    // With the default options, fold tracing on: traced from the first line inside a straight
    // cut, a noise minimum before the first crossing was counted as a crossing (1–2
    // intersections labelled a line off here before the faint-first-hit rule of TraceLine).
    const GridDetection det = DetectGrid(s.left, mask, s.grid);
    const Accuracy a = Evaluate(det.corners, s);
    // The intersections of the first line inside the cut have squares on one side only and are
    // dropped (CornerOptions::min_squares_inside); those beyond it are expected.
    int two_sided = 0;
    for (int j = 0; j < s.grid.num_v; ++j)
      for (int i = 0; i < u; ++i) two_sided += cut.keep(i - 1, j - 1) ? 1 : 0;
    std::cout << cut.name << ": " << det.lattice.anchoring << "found " << a.found << " of the "
              << two_sided << " intersections with squares on both sides, wrong labels "
              << a.wrong_label << "\n";
    EXPECT_EQ(a.wrong_label, 0) << cut.name;
    EXPECT_GE(a.found, 0.98 * two_sided) << cut.name;
    EXPECT_GE(a.within_1px, 0.995 * a.found) << cut.name;
  }
}

TEST(GridDetection, SaysWhyEachIntersectionWithoutACornerWasNotPlaced) {
  // The mask cut midway between columns 6 and 7, the right part kept (as above).
  const auto& s = Scene();
  const int u = s.grid.num_u, v = s.grid.num_v;
  cv::Mat mask = s.mask.clone();
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x) {
      const int j = std::clamp(static_cast<int>(std::lround(
                                   (s.px_left[6].y() - y) /
                                   (s.px_left[6].y() - s.px_left[6 + u * (v - 1)].y()) * (v - 1))),
                               0, v - 1);
      if (x < 0.5 * (s.px_left[6 + u * j].x() + s.px_left[7 + u * j].x()))
        mask.at<uint8_t>(y, x) = 0;
    }
  const GridDetection det = DetectGrid(s.left, mask, s.grid);
  std::cout << det.NotPlacedReport() << "\n";
  // Every intersection is either a corner or not placed, once.
  std::map<std::pair<int, int>, int> seen;
  for (const auto& c : det.corners) ++seen[{c.i, c.j}];
  for (const auto& n : det.not_placed) ++seen[{n.i, n.j}];
  EXPECT_EQ(static_cast<int>(seen.size()), u * v);
  for (const auto& [ij, num] : seen) EXPECT_EQ(num, 1) << ij.first << "," << ij.second;
  for (size_t k = 1; k < det.not_placed.size(); ++k) {
    const auto& a = det.not_placed[k - 1];
    const auto& b = det.not_placed[k];
    EXPECT_TRUE(a.j < b.j || (a.j == b.j && a.i < b.i)) << "not sorted by (j, i)";
  }
  int beyond = 0;
  for (const auto& n : det.not_placed) {
    // Beyond the cut (cells i−1 and i both cut off): no square beside them.
    if (n.i <= 5) {
      EXPECT_EQ(n.why, CornerDrop::kNoSquare) << n.i << "," << n.j << ": " << ToString(n.why);
      EXPECT_FALSE(n.px.allFinite()) << n.i << "," << n.j;
      ++beyond;
    }
    // The first line inside has squares on one side: dropped by a later check, where it was
    // found (within a pixel or two of its truth: one-sided, not refined on its lines).
    if (n.i == 7) {
      EXPECT_NE(n.why, CornerDrop::kNoSquare) << n.i << "," << n.j;
      ASSERT_TRUE(n.px.allFinite()) << n.i << "," << n.j;
      EXPECT_LE((n.px - s.px_left[n.i + u * n.j]).norm(), 3.0) << n.i << "," << n.j;
    }
  }
  EXPECT_EQ(beyond, 6 * v);
  EXPECT_NE(det.NotPlacedReport().find("no labelled square beside it"), std::string::npos);
}

TEST(GridDetection, EveryReasonForANotPlacedIntersectionHasItsOwnName) {
  std::map<std::string, int> codes, texts;
  for (int k = 0; k <= static_cast<int>(CornerDrop::kOverridden); ++k) {
    const auto why = static_cast<CornerDrop>(k);
    ++codes[ToCode(why)];
    ++texts[ToString(why)];
  }
  EXPECT_EQ(codes.count("unknown") + texts.count("unknown"), 0u);
  EXPECT_EQ(static_cast<int>(codes.size()), static_cast<int>(CornerDrop::kOverridden) + 1);
  EXPECT_EQ(static_cast<int>(texts.size()), static_cast<int>(CornerDrop::kOverridden) + 1);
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
  // A label outside the grid is a typo, named, not an entry that silently changes nothing.
  std::ofstream(path) << R"({"reject": [[3, 4], [21, 0]]})";
  EXPECT_EQ(testing::InputErrorMessage([&] { ReadLabelOverrides(path).Validate(s.grid); }),
            path.string() + ": reject [21, 0] is outside the 21×25 grid (i 0..20, j 0..24)");
  std::ofstream(path) << R"({"relabel": [{"from": [0, 0], "to": [0, 25]}]})";
  EXPECT_THROW(ReadLabelOverrides(path).Validate(s.grid), InputError);
  std::ofstream(path) << R"({"reject": [[20, 24]], "relabel": [{"from": [0, 0], "to": [1, 0]}]})";
  EXPECT_NO_THROW(ReadLabelOverrides(path).Validate(s.grid));
  // The anchor: read, checked against the grid, and not with a shift.
  std::ofstream(path) << R"({"anchor": {"px": [512.5, 300], "ij": [10, 12]}})";
  const LabelOverrides a = ReadLabelOverrides(path);
  ASSERT_TRUE(a.anchor);
  EXPECT_EQ(a.anchor->px, Vector2d(512.5, 300));
  EXPECT_EQ(a.anchor->ij, Eigen::Vector2i(10, 12));
  std::ofstream(path) << R"({"anchor": {"px": [512, 300], "ij": [10, 25]}})";
  EXPECT_NE(testing::InputErrorMessage([&] {
              ReadLabelOverrides(path).Validate(s.grid);
            }).find("anchor.ij [10, 25] is outside"),
            std::string::npos);
  std::ofstream(path) << R"({"anchor": {"px": [512, 300], "ij": [10, 12]}, "shift": [1, 0]})";
  EXPECT_NE(testing::InputErrorMessage([&] { ReadLabelOverrides(path); }).find("not both"),
            std::string::npos);
  std::ofstream(path) << R"({"anchor": {"px": ["a", 300], "ij": [10, 12]}})";
  EXPECT_NE(testing::InputErrorMessage([&] { ReadLabelOverrides(path); }).find("anchor.px"),
            std::string::npos);
  std::ofstream(path) << R"({"anchor": {"px": [512, 300]}})";
  EXPECT_NE(testing::InputErrorMessage([&] { ReadLabelOverrides(path); }).find("anchor:"),
            std::string::npos);
}

}  // namespace
}  // namespace drapelab::measure

namespace drapelab::measure {
namespace {

// Squares in the cell whose corners are intersections (a,b), (a+1,b), (a,b+1), (a+1,b+1).
int SquaresInCell(const SquareSet& set, const testing::SyntheticGrid& s, int a, int b) {
  const int nu = s.grid.num_u;
  const Vector2d p00 = s.px_left[a + nu * b], p11 = s.px_left[a + 1 + nu * (b + 1)];
  const Vector2d p10 = s.px_left[a + 1 + nu * b], p01 = s.px_left[a + nu * (b + 1)];
  const Vector2d lo = p00.cwiseMin(p11).cwiseMin(p10).cwiseMin(p01),
                 hi = p00.cwiseMax(p11).cwiseMax(p10).cwiseMax(p01);
  int n = 0;
  for (const Square& q : set.squares)
    if ((q.centroid_px.array() > lo.array()).all() && (q.centroid_px.array() < hi.array()).all())
      ++n;
  return n;
}

TEST(GridDetection, SplitsABasinWhoseInteriorFallsApart) {
  // A shaded square beside a faint grid line (as beside a fold seen edge-on): its minimum is
  // shallower than h below the faint line, so the h-minima give it no marker and the watershed
  // floods it from its neighbour's across the line. The line stays line pixels, so the basin's
  // interior is in two pieces; split, they are two squares again. The line is blended 25 % towards
  // white (its response stays ≥ line_threshold, ≈ 150–180) and the square darkened to 65 % (its
  // interior response ≈ 100, less than h_minima = 90 below the line).
  constexpr double kFaint = 0.25, kShade = 0.65;
  testing::SyntheticGrid s = Scene();
  const int nu = s.grid.num_u, a = 10, b = 12;  // cells (a,b) and (a+1,b); the line i = a+1
  const Vector2d p = s.px_left[a + 1 + nu * b], q = s.px_left[a + 1 + nu * (b + 1)];
  cv::Mat img = s.left.clone();
  // The quad of cell (a+1, b), the shaded one.
  cv::Mat quad = cv::Mat::zeros(img.size(), CV_8U);
  {
    std::vector<cv::Point> pts;
    for (const auto& [di, dj] :
         {std::pair{1, 0}, std::pair{2, 0}, std::pair{2, 1}, std::pair{1, 1}}) {
      const Vector2d c = s.px_left[a + di + nu * (b + dj)];
      pts.emplace_back(static_cast<int>(std::lround(c.x())), static_cast<int>(std::lround(c.y())));
    }
    cv::fillConvexPoly(quad, pts, cv::Scalar(1));
  }
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) {
      const Vector2d r(x, y);
      const double t = std::clamp((r - p).dot(q - p) / (q - p).squaredNorm(), 0.0, 1.0);
      const double d_line = (r - p - t * (q - p)).norm();
      cv::Vec3b& v = img.at<cv::Vec3b>(y, x);
      auto blend = [&](double f) {
        for (int k = 0; k < 3; ++k) v[k] = cv::saturate_cast<uint8_t>(v[k] + f * (255 - v[k]));
      };
      auto shade = [&](double f) {
        for (int k = 0; k < 3; ++k) v[k] = cv::saturate_cast<uint8_t>(v[k] * f);
      };
      const double along = t * (q - p).norm();
      if (d_line < 2.0 && along > 3.0 && along < (q - p).norm() - 3.0) blend(kFaint);
      if (quad.at<uint8_t>(y, x)) shade(kShade);
    }
  SquareDetectionOptions on, off;
  on.retry_h_minima.clear();  // only the interior split may separate them
  off = on;
  off.split_disconnected_interiors = false;
  const SquareSet with = DetectSquares(img, s.mask, s.grid, on);
  const SquareSet without = DetectSquares(img, s.mask, s.grid, off);
  std::cout << "cells (a,b), (a+1,b): " << SquaresInCell(with, s, a, b) << ", "
            << SquaresInCell(with, s, a + 1, b) << " squares split (" << with.num_split
            << " split), " << SquaresInCell(without, s, a, b) << ", "
            << SquaresInCell(without, s, a + 1, b) << " without; squares " << with.squares.size()
            << " / " << without.squares.size() << "\n";
  // Without the split the shaded square is lost (flooded into its neighbour's basin) ...
  EXPECT_EQ(SquaresInCell(without, s, a + 1, b), 0);
  EXPECT_EQ(SquaresInCell(without, s, a, b), 1);
  // ... with it both are found, each once, and nothing else changes.
  EXPECT_EQ(SquaresInCell(with, s, a, b), 1);
  EXPECT_EQ(SquaresInCell(with, s, a + 1, b), 1);
  EXPECT_EQ(with.num_split, 1);
  EXPECT_EQ(with.squares.size(), 20u * 24u);
}

}  // namespace
}  // namespace drapelab::measure
