#pragma once
/// Stage 5 of the grid detection (after DetectCorners): intersections the line fits could not
/// place, placed by fitting a picture of the printed grid to the image around them.
///
/// The model ("analysis by synthesis", as in Datta, Kim & Kanade 2009, "Accurate camera
/// calibration using iterative refinement of control points", ICCV Workshops, which refines
/// calibration-target corners by matching the target's known appearance): around intersection
/// (i,j) the cloth is a plane mapped to the image by a homography H from cell coordinates
/// (a, b) (pitches from the intersection along +i, +j) to pixels. Printed there are the lines
/// a = −1, 0, 1 and b = −1, 0, 1 (those inside the grid), each of width w pitches, blurred by a
/// Gaussian of σ pixels; the image is c0 + c_a·a + c_b·b + c1·L(a, b), L the union of the line
/// profiles (1 on a line, 0 between). H starts from the labelled corners of the same part within
/// two pitches and is refined by minimising, robustly, the misfit of the model to the image over
/// the intersection's own squares (those of its four cells that were detected, and only where
/// they are nearest) together with the distance of H's mapping of those corners from where they
/// were detected (a soft prior that keeps H a picture of the lattice around it). The corner is
/// H(0, 0). Unlike the line-profile fits, the model needs no line to go on past the crossing, so
/// T and L junctions on the border, at a flap's edge or beside a missing square are placed the
/// same way as crossings.
///
/// A fit is kept only when the model explains the image as a detected corner's does: the share
/// of the intensity variance it explains (R²) and its line contrast c1 compared with those of the
/// detected corners, which are fitted once for the scene's line width, blur and contrast.
///
/// The same fit then refines the border corners of the line fits (RefineBorderCorners), whose
/// one-armed stems it reads from every pixel of their squares instead of a short line profile.
#include <functional>
#include <optional>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "core/grid_spec.h"
#include "measure/grid_detection.h"

namespace drapelab::measure {

/// Result of one template fit (FitGridTemplate).
struct TemplateFit {
  Vector2d px = Vector2d::Zero();  ///< H(0,0), pixels
  double r2 = 0;                   ///< share of the window's intensity variance explained
  double contrast = 0;             ///< c1, intensity units (0..255) of the lines over the cloth
  /// c1 / (255 − c0): the lines' darkness as a share of the cloth's brightness beside them (c0,
  /// the model's intensity at the crossing without the lines; NaN where 255 − c0 ≤ 0). Shading
  /// scales cloth and lines alike and leaves it unchanged (so does a gamma curve).
  double relative_contrast = 0;
  double line_width_pitch = 0;  ///< w
  double blur_px = 0;           ///< σ
  int num_pixels = 0;           ///< pixels in the window
};

/// The images the fits read, made from stage 1's squares alone (so that they can be made on
/// another thread while the line fits run): intensity CV_32FC1 (255 − the line channel, lines
/// bright), inside CV_8UC1 (the mask eroded by one pixel), nearest CV_32SC1 (index of the square
/// whose interior is nearest each pixel, −1 none). All H×W.
struct TemplateImages {
  cv::Mat intensity, inside, nearest;
};
TemplateImages PrepareTemplateImages(const SquareSet& set);

/// The square-level facts the fit needs, built once per image from the detection's stages.
class GridTemplateFitter {
 public:
  /// set, lattice: stages 1 and 3 of the same image; grid: the grid as seen (seen labels).
  /// images: PrepareTemplateImages(set), or empty to have them made on the first fit.
  GridTemplateFitter(const SquareSet& set, const SquareLattice& lattice, const GridSpec& grid,
                     const TemplateFitOptions& options, TemplateImages images = {});
  /// Fits intersection (i,j) with `corners` (seen labels, any order) as the neighbours.
  /// line_width_pitch / blur_px ≤ 0: fitted too. Returns false when there is no square of its
  /// own, fewer than 4 neighbours of its part agree on a homography, or the window is empty.
  bool Fit(int i, int j, const std::vector<Corner>& corners, double line_width_pitch,
           double blur_px, TemplateFit* fit) const;
  /// Adds the intersections of `not_placed` the fit places (CornerSeed::kTemplate), in rounds,
  /// and removes them from `not_placed`; `mark` (may be empty) is called on each new corner
  /// before it is kept. corners stays sorted by (j, i). Returns how many were added.
  int AddCorners(std::vector<Corner>* corners, std::vector<CornerNotPlaced>* not_placed,
                 const std::function<void(Corner*)>& mark = {}) const;
  /// TemplateFitOptions::refine_border: moves each border corner of the line fits (px_gradient
  /// NaN) to its template fit where that is kept and within refine_max_shift_px. Returns how many.
  int RefineBorderCorners(std::vector<Corner>* corners) const;

 private:
  const SquareSet& set_;
  const SquareLattice& lattice_;
  const LatticeCells cells_;
  GridSpec grid_;
  TemplateFitOptions options_;
  /// Made by Prepare() on the first fit, unless the constructor was given them.
  mutable TemplateImages images_;
  void Prepare() const;
  /// The print as the image shows it: line width (pitches), blur (px), relative line contrast.
  struct Look {
    double width_pitch = 0, blur_px = 0, relative_contrast = 0;
  };
  /// Learnt on the first call from options_.num_reference_corners detected corners with four
  /// squares, then kept; none when no such corner fits.
  std::optional<Look> LearnScene(const std::vector<Corner>& corners) const;
  mutable bool look_learnt_ = false;
  mutable std::optional<Look> look_;
  /// The detection's pitch estimate (SquareSet::pitch_px), 25 px without one.
  double PitchPx() const;
  bool Accepted(const TemplateFit& f, double relative_contrast) const;
  /// Has a square of its own, and inside the grid squares on both sides of both its lines.
  bool Fittable(int i, int j) const;
  /// Has a square of its own, but inside the grid squares on one side of one of its lines only.
  bool OneSided(int i, int j) const;
  bool PartOfCorner(int i, int j, int part) const;
};

}  // namespace drapelab::measure
