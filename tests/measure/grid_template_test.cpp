// The grid template fit (measure/grid_template.h) on the stand-alone synthetic grid
// (tests/measure/synthetic_grid.h): its accuracy against the renderer's truth, the intersections
// it places back, and the windows it must refuse.
#include "measure/grid_template.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <iostream>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "measure/grid_detection.h"
#include "measure/synthetic_grid.h"

namespace drapelab::measure {
namespace {

const testing::SyntheticGrid& Scene() {
  static const testing::SyntheticGrid scene = testing::RenderSyntheticGrid();
  return scene;
}

const GridDetection& Detection() {
  static const GridDetection det = DetectGrid(Scene().left, Scene().mask, Scene().grid);
  return det;
}

Vector2d Truth(int i, int j) {
  return Scene().px_left[i + Scene().grid.num_u * j];
}

std::vector<Corner> Without(const std::vector<Corner>& corners,
                            const std::vector<std::pair<int, int>>& keys) {
  std::vector<Corner> out;
  for (const Corner& c : corners)
    if (std::find(keys.begin(), keys.end(), std::make_pair(c.i, c.j)) == keys.end())
      out.push_back(c);
  return out;
}

// Every `stride`-th detected corner of `s`, fitted with its own corner left out of the neighbours
// and the line width and blur free: the errors against the truth (px) and the fits.
struct LeftOutFits {
  std::vector<double> errors_px;
  std::vector<TemplateFit> fits;
  double Rms() const {
    double sum2 = 0;
    for (double e : errors_px) sum2 += e * e;
    return std::sqrt(sum2 / errors_px.size());
  }
};
LeftOutFits FitLeftOut(const testing::SyntheticGrid& s, const GridDetection& det, size_t stride) {
  const GridTemplateFitter fitter(det.squares, det.lattice, s.grid, {});
  LeftOutFits out;
  for (size_t k = 0; k < det.corners.size(); k += stride) {
    const Corner& c = det.corners[k];
    TemplateFit f;
    EXPECT_TRUE(fitter.Fit(c.i, c.j, Without(det.corners, {{c.i, c.j}}), 0, 0, &f))
        << c.i << "," << c.j;
    out.errors_px.push_back((f.px - s.px_left[c.i + s.grid.num_u * c.j]).norm());
    out.fits.push_back(f);
  }
  return out;
}

TEST(GridTemplate, FitsTheIntersectionsOfACurvedSheetToTheirTruth) {
  // Every 7th intersection, fitted with its own corner left out of the neighbours and the line
  // width and blur free. The print: lines 2 mm wide at a 20 mm pitch (0.1 pitch), blurred by
  // 0.6 px.
  const LeftOutFits r = FitLeftOut(Scene(), Detection(), 7);
  std::vector<double> widths;
  for (const TemplateFit& f : r.fits) {
    widths.push_back(f.line_width_pitch);
    EXPECT_GE(f.r2, 0.85);
  }
  std::nth_element(widths.begin(), widths.begin() + widths.size() / 2, widths.end());
  const double rms = r.Rms(), max_e = *std::max_element(r.errors_px.begin(), r.errors_px.end());
  std::cout << r.fits.size() << " fits: " << rms << " px rms, max " << max_e
            << " px; median line width " << widths[widths.size() / 2] << " pitch\n";
  // Measured: 75 fits, 0.019 px rms, max 0.07 px, median width 0.105 pitch.
  EXPECT_LE(rms, 0.05);
  EXPECT_LE(max_e, 0.2);
  EXPECT_NEAR(widths[widths.size() / 2], 0.1, 0.02);
}

TEST(GridTemplate, PlacesBackCrossingsAndBorderJunctionsTheDetectionLost) {
  // Four crossings around one square in the middle and two T junctions on the bottom border,
  // taken out of the detection and offered as not placed.
  const auto& det = Detection();
  const std::vector<std::pair<int, int>> lost = {{10, 12}, {11, 12}, {10, 13},
                                                 {11, 13}, {5, 0},   {6, 0}};
  std::vector<Corner> corners = Without(det.corners, lost);
  ASSERT_EQ(corners.size() + lost.size(), det.corners.size());
  std::vector<CornerNotPlaced> not_placed;
  for (const auto& [i, j] : lost) not_placed.push_back({i, j, CornerDrop::kFitTooFar});
  const GridTemplateFitter fitter(det.squares, det.lattice, Scene().grid, {});
  int marked = 0;
  EXPECT_EQ(fitter.AddCorners(&corners, &not_placed, [&](Corner*) { ++marked; }),
            static_cast<int>(lost.size()));
  EXPECT_EQ(marked, static_cast<int>(lost.size()));
  EXPECT_TRUE(not_placed.empty());
  ASSERT_EQ(corners.size(), det.corners.size());
  for (size_t k = 1; k < corners.size(); ++k)
    EXPECT_TRUE(std::tie(corners[k - 1].j, corners[k - 1].i) < std::tie(corners[k].j, corners[k].i))
        << "not sorted by (j, i)";
  for (const Corner& c : corners) {
    if (std::find(lost.begin(), lost.end(), std::make_pair(c.i, c.j)) == lost.end()) continue;
    EXPECT_EQ(c.seed, CornerSeed::kTemplate);
    const double e = (c.px - Truth(c.i, c.j)).norm();
    std::cout << "(" << c.i << "," << c.j << ") placed " << e << " px from its truth\n";
    EXPECT_LE(e, 0.1) << c.i << "," << c.j;  // measured 0.006–0.033 px
  }
  // The overlay draws them in cyan (BGR 255, 200, 0), the others not.
  GridDetection shown = det;
  shown.corners = corners;
  const cv::Mat overlay = DrawDetection(Scene().left, shown);
  for (const Corner& c : corners) {
    // The centre of the corner's cross (drawn at the pixel the 1/16-px position falls in).
    const cv::Vec3b colour =
        overlay.at<cv::Vec3b>(static_cast<int>(std::lround(c.px.y() * 16)) >> 4,
                              static_cast<int>(std::lround(c.px.x() * 16)) >> 4);
    const bool cyan = colour == cv::Vec3b(255, 200, 0);
    EXPECT_EQ(cyan, c.seed == CornerSeed::kTemplate) << c.i << "," << c.j << ": " << colour;
  }
}

TEST(GridTemplate, PlacesAOneSidedIntersectionMarkedAndOnlyWhenAsked) {
  // The two squares right of (10,12), cells (10,11) and (10,12), taken out of the lattice as if
  // an occluder covered them: (10,12) keeps squares on its left only. Its corner taken out too.
  const auto& det = Detection();
  SquareLattice cut = det.lattice;
  int removed = 0;
  for (size_t s = 0; s < cut.cell.size(); ++s)
    if (cut.cell[s] == Eigen::Vector2i(10, 11) || cut.cell[s] == Eigen::Vector2i(10, 12)) {
      cut.cell[s] = Eigen::Vector2i(INT_MIN, INT_MIN);
      ++removed;
    }
  ASSERT_EQ(removed, 2);
  auto place = [&](bool one_sided, std::vector<Corner>* corners) {
    *corners = Without(det.corners, {{10, 12}});
    std::vector<CornerNotPlaced> not_placed = {{10, 12, CornerDrop::kSquaresMissing}};
    TemplateFitOptions o;
    o.one_sided = one_sided;
    return GridTemplateFitter(det.squares, cut, Scene().grid, o).AddCorners(corners, &not_placed);
  };
  std::vector<Corner> corners;
  EXPECT_EQ(place(false, &corners), 0);
  ASSERT_EQ(place(true, &corners), 1);
  const auto it = std::find_if(corners.begin(), corners.end(),
                               [](const Corner& c) { return c.i == 10 && c.j == 12; });
  ASSERT_NE(it, corners.end());
  EXPECT_TRUE(it->one_sided);
  const double e = (it->px - Truth(10, 12)).norm();
  std::cout << "one-sided (10,12) placed " << e << " px from its truth\n";
  EXPECT_LE(e, 0.1);
  // The other corners, fitted with both sides, are not marked.
  EXPECT_EQ(
      std::count_if(corners.begin(), corners.end(), [](const Corner& c) { return c.one_sided; }),
      1);
}

TEST(GridTemplate, RefusesAnIntersectionWhosePrintIsNotThere) {
  // The print within 0.7 pitch of (10,12) painted over with the cloth's white: the squares stay
  // detected, the lines of the fit's window are gone, and the fit must not place it.
  const auto& det = Detection();
  GridDetection blank = det;
  blank.squares.channel = det.squares.channel.clone();
  const Vector2d p = Truth(10, 12);
  const int radius = static_cast<int>(std::lround(0.7 * (Truth(11, 12) - p).norm()));
  cv::circle(blank.squares.channel, cv::Point(std::lround(p.x()), std::lround(p.y())), radius,
             cv::Scalar(230), cv::FILLED);
  std::vector<Corner> corners = Without(det.corners, {{10, 12}});
  std::vector<CornerNotPlaced> not_placed = {{10, 12, CornerDrop::kFitTooFar}};
  const GridTemplateFitter fitter(blank.squares, blank.lattice, Scene().grid, {});
  TemplateFit f;
  if (fitter.Fit(10, 12, corners, 0.1, 0.7, &f))
    std::cout << "painted over: R² " << f.r2 << ", contrast " << f.contrast << "\n";
  EXPECT_EQ(fitter.AddCorners(&corners, &not_placed), 0);
  EXPECT_EQ(not_placed.size(), 1u);
  // The same intersection with its print is placed (the test can fail).
  std::vector<CornerNotPlaced> again = {{10, 12, CornerDrop::kFitTooFar}};
  std::vector<Corner> corners2 = Without(det.corners, {{10, 12}});
  EXPECT_EQ(
      GridTemplateFitter(det.squares, det.lattice, Scene().grid, {}).AddCorners(&corners2, &again),
      1);
}

TEST(GridTemplate, PlacesAnIntersectionInTheShade) {
  // The channel around (10,12) darkened to 35 % (within 2 pitches, back to full brightness at 3),
  // as on the shaded side of a fold: cloth and lines darken alike, so the lines' absolute contrast
  // falls to about a third of the scene's while their contrast relative to the cloth beside them
  // stays. The fit must place it as in the light.
  const auto& det = Detection();
  GridDetection shaded = det;
  shaded.squares.channel = det.squares.channel.clone();
  const Vector2d p = Truth(10, 12);
  const double pitch_px = (Truth(11, 12) - p).norm();
  for (int y = 0; y < shaded.squares.channel.rows; ++y)
    for (int x = 0; x < shaded.squares.channel.cols; ++x) {
      const double r = (Vector2d(x, y) - p).norm() / pitch_px;
      const double shade = r <= 2 ? 0.35 : r >= 3 ? 1.0 : 0.35 + 0.65 * (r - 2);
      uchar& v = shaded.squares.channel.at<uchar>(y, x);
      v = cv::saturate_cast<uchar>(shade * v);
    }
  std::vector<Corner> corners = Without(det.corners, {{10, 12}});
  const GridTemplateFitter fitter(shaded.squares, shaded.lattice, Scene().grid, {});
  const GridTemplateFitter light(det.squares, det.lattice, Scene().grid, {});
  TemplateFit in_shade, in_light;
  ASSERT_TRUE(fitter.Fit(10, 12, corners, 0.1, 0.7, &in_shade));
  ASSERT_TRUE(light.Fit(10, 12, corners, 0.1, 0.7, &in_light));
  std::cout << "contrast in the light " << in_light.contrast << " (relative "
            << in_light.relative_contrast << "), in the shade " << in_shade.contrast
            << " (relative " << in_shade.relative_contrast << ")\n";
  // The shade takes the absolute contrast below half the light's (a rule on it would refuse) ...
  EXPECT_LT(in_shade.contrast, 0.5 * in_light.contrast);
  // ... and leaves the relative contrast within 10 %.
  EXPECT_NEAR(in_shade.relative_contrast, in_light.relative_contrast,
              0.1 * in_light.relative_contrast);
  std::vector<CornerNotPlaced> not_placed = {{10, 12, CornerDrop::kFitTooFar}};
  ASSERT_EQ(fitter.AddCorners(&corners, &not_placed), 1);
  const auto it = std::find_if(corners.begin(), corners.end(),
                               [](const Corner& c) { return c.i == 10 && c.j == 12; });
  ASSERT_NE(it, corners.end());
  const double e = (it->px - p).norm();
  std::cout << "(10,12) in the shade placed " << e << " px from its truth\n";
  EXPECT_LE(e, 0.1);
}

TEST(GridTemplate, FitsALargePrintOnACoarserRaster) {
  // A close-up: 11×9 lines at a pitch of about 75 px (f = 3750 px at 1 m), sampled every 2nd
  // pixel. Every 3rd intersection, its own corner left out.
  testing::SyntheticGridOptions o;
  o.num_u = 11;
  o.num_v = 9;
  o.focal_px = 3750;
  const testing::SyntheticGrid s = testing::RenderSyntheticGrid(o);
  const GridDetection det = DetectGrid(s.left, s.mask, s.grid);
  ASSERT_GT(det.squares.pitch_px, 60);
  const LeftOutFits r = FitLeftOut(s, det, 3);
  const double rms = r.Rms();
  std::cout << r.fits.size() << " fits at a pitch of " << det.squares.pitch_px << " px: " << rms
            << " px rms\n";
  EXPECT_LE(rms, 0.1);  // measured 0.062 px (33 fits)
}

TEST(GridTemplate, RefinesTheBorderCornersOfTheLineFits) {
  // DetectGrid with and without TemplateFitOptions::refine_border: the border corners (line fits,
  // no gradient estimate) move by at most refine_max_shift_px and come closer to their truth; the
  // corners inside do not move.
  const auto& s = Scene();
  GridDetectionOptions off;
  off.corners.template_fit.refine_border = false;
  const GridDetection without = DetectGrid(s.left, s.mask, s.grid, off);
  const GridDetection& with = Detection();
  ASSERT_EQ(with.corners.size(), without.corners.size());
  double sum2_before = 0, sum2_after = 0;
  int moved = 0, border = 0;
  for (size_t k = 0; k < with.corners.size(); ++k) {
    const Corner& a = without.corners[k];
    const Corner& b = with.corners[k];
    ASSERT_EQ(std::make_pair(a.i, a.j), std::make_pair(b.i, b.j));
    const double shift = (a.px - b.px).norm();
    if (a.px_gradient.allFinite()) {
      EXPECT_EQ(shift, 0.0) << a.i << "," << a.j;
      continue;
    }
    ++border;
    moved += shift > 0;
    EXPECT_LE(shift, off.corners.template_fit.refine_max_shift_px) << a.i << "," << a.j;
    sum2_before += (a.px - Truth(a.i, a.j)).squaredNorm();
    sum2_after += (b.px - Truth(b.i, b.j)).squaredNorm();
  }
  const double before = std::sqrt(sum2_before / border), after = std::sqrt(sum2_after / border);
  std::cout << border << " border corners, " << moved << " moved: " << before << " → " << after
            << " px rms\n";
  EXPECT_GE(moved, border / 2);
  EXPECT_LT(after, 0.5 * before);
}

TEST(GridTemplate, OptionsOutOfRangeAreRefusedByName) {
  TemplateFitOptions o;
  o.half_window_pitch = 0;
  EXPECT_THROW(o.Check(), InputError);
  o = {};
  o.max_rounds = 0;
  EXPECT_THROW(o.Check(), InputError);
  o = {};
  o.prior_scale_px = -1;
  try {
    o.Check();
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("prior_scale_px"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace drapelab::measure
