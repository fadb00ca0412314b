#pragma once
/// Grid detection on the printed cloth (seed report "Image-Based Cloth Capture", section 3.2),
/// as separate stages, each with its own options, result and debug image:
///   1. DetectSquares      (3.2.1) line response → h-minima markers → cv::watershed → squares
///   2. FindNeighbourhoods (3.2.2) residue masks of small / larger dilations → 4-/8-neighbours
///   3. LabelSquares       (3.2.4, automatic) walk the 4-adjacency as a lattice → cell (a,b)
///   4. DetectCorners      (3.2.3) minimax point of the surrounding squares (distance transforms
///                          on crops), extrapolated where < 3 squares exist, then subpixel
///                          refinement on the grid lines.
/// DetectGrid runs the four in order. Pixel coordinates follow OpenCV (pixel centres at integer
/// coordinates, x right, y down). Grid index (i,j): (0,0) bottom-left intersection as seen by the
/// camera, i image-right, j image-up (DESIGN.md).
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "core/grid_spec.h"
#include "core/types.h"

namespace drapelab::measure {

/// Which image channel carries the grid lines (dark lines on a light cloth).
/// kAuto picks the colour channel with the largest local line contrast inside the mask
/// (the report used red, where the blue grid is darkest).
enum class LineChannel { kAuto, kRed, kGreen, kBlue, kGray };
/// "auto", "red", "green", "blue", "gray".
std::string_view ToString(LineChannel channel);
/// Parses the names above; throws InputError naming `what`.
LineChannel LineChannelFromString(std::string_view name, const std::string& what = "channel");

// ---------------------------------------------------------------------------------------------
// Stage 1: squares.

struct SquareDetectionOptions {
  LineChannel channel = LineChannel::kAuto;
  /// Expected grid pitch in pixels; 0 = estimate from the mask area and the grid size.
  double pitch_px = 0.0;
  /// Depth h of the extended minima (h-minima markers) on the 0..255 line response.
  int h_minima = 90;
  /// A basin whose interior (response below line_threshold) falls apart into several pieces of
  /// at least min_area_ratio × the median square area is split, each piece a marker: a square
  /// without a minimum of its own (squeezed beside a fold or the cloth's edge) is flooded from
  /// its neighbour's marker across the grid line between them (rotated: the right border column).
  bool split_disconnected_interiors = true;
  /// Lower depths tried inside merged basins (prefer splitting to merging), 0..255.
  std::vector<int> retry_h_minima = {50, 25};
  /// The depth tried inside every other basin too (0: none). A cell squeezed to a sliver (on a
  /// steep wall, beside a fold) has no marker of its own at h_minima where the line between it and
  /// its neighbour is faint, and is flooded into the neighbour's basin, which stays of square size.
  /// Session 18, the bundled 8-node Cusick drape seen from above: the sliver (13,9) in (12,9)'s
  /// basin put (12,10) on (13,10)'s crossing; with 50, 109 corners of 175 visible, 103 within
  /// 1 px, 0.52 px RMS (103, 97 and 0.70 px without). No other bundled scene changed but rotated
  /// (0.2484 → 0.2477 px RMS, 3D 0.81 → 0.83 mm; through SGBM 0.267 → 0.258 px).
  int retry_h_minima_every_basin = 50;
  /// Line response (0..255) at and above which a pixel is grid line, not square interior.
  int line_threshold = 128;
  /// Local contrast (max − min of the channel, 0..255) below which the response is 0.
  int min_contrast = 12;
  /// Basins with interior area below this × the median square area are rejected.
  double min_area_ratio = 0.3;
  /// Basins with interior area above this × the median are "merged": split with the retry
  /// depths, else rejected.
  double max_area_ratio = 2.0;
  /// Basins elongated beyond this (sqrt of the ratio of second-moment eigenvalues) are rejected
  /// (e.g. the cloth margin outside the grid).
  double max_elongation = 2.5;
  /// Dilation of the cloth mask, pixels; basins with less than `min_inside_mask` of their
  /// interior inside the dilated mask are rejected.
  int mask_dilation_px = 3;
  double min_inside_mask = 0.9;
  /// Throws InputError naming the field when a value is out of range.
  void Check() const;
};

struct Square {
  Vector2d centroid_px = Vector2d::Zero();  ///< interior centroid, pixels
  int area_px = 0;                          ///< interior area, pixels
  cv::Rect bbox;                            ///< interior bounding box, pixels
};

/// Result of DetectSquares.
struct SquareSet {
  cv::Mat labels;    ///< CV_32SC1 H×W: 1 + square index on square interiors, 0 elsewhere
  cv::Mat basins;    ///< CV_32SC1 H×W: watershed basin id (−1 on watershed lines)
  cv::Mat response;  ///< CV_8UC1 H×W contrast-enhanced line response, 255 = line
  cv::Mat channel;   ///< CV_8UC1 H×W the channel used (lines dark)
  cv::Mat mask;      ///< CV_8UC1 H×W the cloth mask used, 255 on the cloth (all 255 without one)
  std::vector<Square> squares;
  /// Per watershed basin id (index 0 unused), accepted or not: its interior (r < line threshold)
  /// area and bounding box, pixels (bbox empty when it has no interior). LabelSquares tells a
  /// grid square rejected off the mask (the grid goes on beyond a mask edge) from the margin.
  std::vector<Square> basin_interiors;
  LineChannel channel_used = LineChannel::kRed;
  double pitch_px = 0.0;        ///< pitch estimate used for the window sizes, pixels
  double line_width_px = 0.0;   ///< estimated line width, pixels
  double median_area_px = 0.0;  ///< median accepted interior area, pixels
  int num_markers = 0;          ///< extended-minima markers of the first pass
  int num_rejected_small = 0;
  int num_rejected_mask = 0;   ///< outside the dilated mask or touching the image border
  int num_rejected_large = 0;  ///< merged and not splittable, or elongated
  int num_split = 0;           ///< merged basins split by a retry with a lower h
  /// One line: counts of the above.
  std::string BriefReport() const;
  /// Index of the accepted square whose interior holds px (pixels, rounded to the nearest pixel
  /// centre); −1 on a line, off every square, off the image or for a non-finite px.
  int SquareAt(const Vector2d& px) const;
};

/// Stage 1 (report 3.2.1): line response r = 255·(B − c)/(B − D) of the channel c with B, D its
/// local max/min over ≈1.5 pitch (inverted: lines bright; contrast-enhanced), extended-minima
/// markers (h-minima by morphological reconstruction, Vincent 1993), cv::watershed; interiors
/// are basin pixels with r < line_threshold. color_bgr: CV_8UC3 H×W. mask: CV_8UC1 H×W
/// (nonzero = cloth) or empty for "whole image". Throws InputError for wrong image types/sizes,
/// FailureError when the mask is empty.
SquareSet DetectSquares(const cv::Mat& color_bgr, const cv::Mat& mask, const GridSpec& grid,
                        const SquareDetectionOptions& options = {});

/// Debug image: the colour image with every accepted square tinted and its outline drawn.
cv::Mat DrawSquares(const cv::Mat& color_bgr, const SquareSet& squares);

// ---------------------------------------------------------------------------------------------
// Stage 2: neighbourhoods.

struct NeighbourhoodOptions {
  /// Width of the small dilation's residue band beyond the gap to a neighbour, pixels.
  double edge_margin_px = 2.0;
  /// Larger dilation = 2·line width + this, pixels (reaches across an intersection).
  double corner_margin_px = 3.0;
  /// A 4-neighbour must fill the residue band along at least this fraction of the square's
  /// side (a diagonal neighbour only fills it at a tip). 4-neighbours must also lie within
  /// 1.5·line width + edge_margin_px.
  double min_edge_overlap = 0.25;
  void Check() const;
};

/// 4- and 8-neighbourhoods of every square (indices into SquareSet::squares).
struct Neighbourhoods {
  std::vector<std::vector<int>> edge;    ///< 4-neighbours (share a grid line segment)
  std::vector<std::vector<int>> corner;  ///< diagonal neighbours (share only an intersection)
};

/// Stage 2 (report 3.2.2): residue masks: the squares met by a small dilation of a square are
/// its 4-neighbours, those met only by the larger dilation its 8-neighbours. Dilations are
/// distance thresholds on a distance transform of the square's crop.
Neighbourhoods FindNeighbourhoods(const SquareSet& squares,
                                  const NeighbourhoodOptions& options = {});

// ---------------------------------------------------------------------------------------------
// Stage 3: lattice labels.

struct LatticeOptions {
  /// A neighbour vector must be within this (in units of the local cell step) of a lattice
  /// step to be followed.
  double step_tolerance = 0.4;
  /// With 3D per square: a lattice step between squares whose centres are further apart than
  /// this × the larger pitch on the cloth is not followed (a fold between them).
  double max_step_3d_fraction = 1.25;
  /// Parts of the lattice not reached from the central square (cut off by a fold) are labelled
  /// on their own when they have at least this many squares and can be anchored on their own.
  int min_component_squares = 12;
  /// A part that cannot be anchored as it is seen, whose outer lines on two perpendicular sides
  /// are printed borders lying on the main part (a margin, then the main part's squares), is a
  /// corner folded over the front, seen from its back: labelled as the mirror image of the grid
  /// corner it holds (one not seen in the main part), when exactly one corner fits.
  bool label_folded_flaps = true;
  /// An anchor for a grid that shows no printed border to count from (the image, the mask or a
  /// disc specimen's edge cuts it): the detected intersection nearest `px` (image pixels) is
  /// labelled `ij` (the labels as the image shows them: i right, j up), and the part it lies in
  /// is the main part, whatever borders are seen. Unset: the labels are anchored on the borders.
  struct Anchor {
    Vector2d px = Vector2d::Zero();
    Eigen::Vector2i ij = Eigen::Vector2i::Zero();
  };
  std::optional<Anchor> anchor;
  void Check() const;
};

/// Lattice cell of every square: cell (a,b) is the grid square whose bottom-left intersection is
/// (i,j) = (a,b) (after anchoring), a image-right, b image-up.
struct SquareLattice {
  std::vector<Eigen::Vector2i> cell;  ///< per square; (INT_MIN, INT_MIN) when unlabelled
  std::vector<Vector2d> axis_i_px;    ///< per square: image vector of one cell step along +i
  std::vector<Vector2d> axis_j_px;    ///< per square: image vector of one cell step along +j
  int num_labelled = 0;
  int num_rejected_duplicate = 0;     ///< two squares claimed one cell
  int num_rejected_inconsistent = 0;  ///< more inconsistent than consistent lattice edges
  int num_unreached = 0;              ///< not in any component
  int num_cut_3d = 0;                 ///< 4-adjacencies not followed: too far apart in 3D
  int num_components = 1;             ///< labelled parts (the central one + anchored others)
  int num_rejected_component = 0;     ///< squares of other parts that could not be anchored
  /// Squares of flaps folded over the front, seen from their back and labelled mirrored
  /// (LatticeOptions::label_folded_flaps).
  int num_mirrored = 0;
  /// Per square: the labelled part it belongs to (0 the main part, −1 unlabelled). Intersections
  /// are placed only between squares of one part.
  std::vector<int> part;
  /// Per square: 1 on a flap labelled mirrored. Its intersections are placed only with every
  /// square around them (the crease's rim, on the roll of the fold, is 1–2.5 px off).
  std::vector<char> mirrored;
  std::string anchoring;  ///< how the absolute (i,j) were fixed (human readable)
  /// Doubts about the anchoring worth a user's look (both borders of an axis seen fewer squares
  /// apart than the grid has: a --grid larger than the print?); empty when none.
  std::vector<std::string> warnings;
  bool IsLabelled(int square) const;
};

/// The labelled squares of a SquareLattice by cell, for what lies around an intersection (i,j):
/// its four cells are (i−1, j−1), (i, j−1), (i−1, j) and (i, j). Keeps a reference to `lattice`.
class LatticeCells {
 public:
  explicit LatticeCells(const SquareLattice& lattice);
  /// The labelled square of cell (a, b), or −1.
  int SquareAt(int a, int b) const;
  /// The squares of intersection (i,j)'s four cells, in the order above (−1 where none).
  std::vector<int> Around(int i, int j) const;
  /// The part (SquareLattice::part) most of `squares` belong to (−1 entries skipped; the lowest
  /// part on a tie), or −1 when none.
  int MajorityPart(const std::vector<int>& squares) const;
  /// Which sides of intersection (i,j) have a labelled square: left (cells i−1), right (cells i),
  /// below (cells j−1), above (cells j).
  struct Sides {
    bool left = false, right = false, below = false, above = false;
  };
  Sides SidesOf(int i, int j) const;

 private:
  const SquareLattice& lattice_;
  std::map<std::pair<int, int>, int> square_at_;
};

/// Stage 3 (report 3.2.4, automatic): breadth-first walk over the 4-adjacency from a central
/// square, each step classified as ±i/±j in the local (perspective-adapted) cell axes; duplicate
/// and inconsistent squares rejected. With `square_xyz_m` (per square: its centre in 3D, any
/// metric frame, NaN unknown) a step is followed only between squares at most
/// max_step_3d_fraction × pitch apart (a fold can put squares side by side in the image that
/// are several rows apart on the cloth). Parts not reached from the central square are labelled
/// on their own and kept when they can be anchored on their own. Anchoring: when the detected
/// cells span exactly (num_u−1)×(num_v−1), the outermost detected lines are the grid's border;
/// otherwise a side is the border where the cloth beyond its outer line carries no grid square
/// (margin, mask edge) — not even a square-sized basin rejected for lying off the mask (a mask
/// that cuts through the grid is not its border) — and no other labelled part lies up to 3 steps
/// beyond; a side is a whole side (its outer line holds at least half as many squares as the part
/// spans along it, not the last step of a staircase cut by a diagonal silhouette). The main part
/// is the central one unless another part has more border evidence (2 per axis spanned whole, 1
/// per axis with a border found): a corner folded over the middle. Other parts count only a
/// printed margin (cloth beyond the outer line) as border, never the mask's edge or the image's:
/// a silhouette (a crease, a flap folded over the front showing the grid mirrored) is no border.
/// A part that still cannot be anchored may be a corner folded over the front, seen from its
/// back, and is then labelled mirrored (LatticeOptions::label_folded_flaps). The parts dropped,
/// and why, are listed in `anchoring`.
/// Throws FailureError (with what was found) when nothing can be labelled, the detected lattice is
/// larger than the grid (wrong --grid), or the labels cannot be anchored.
SquareLattice LabelSquares(const SquareSet& squares, const Neighbourhoods& neighbourhoods,
                           const GridSpec& grid, const LatticeOptions& options = {},
                           const std::vector<Vector3d>* square_xyz_m = nullptr);

// ---------------------------------------------------------------------------------------------
// Stage 4: corners.

/// The last step of DetectCorners (grid_template.h): intersections the line fits left without a
/// corner placed by fitting the printed grid's picture to the image around them.
struct TemplateFitOptions {
  bool enabled = true;
  /// Window: cell coordinates within ±half_window_pitch of the intersection.
  double half_window_pitch = 0.6;
  /// A pixel is used only within cell_margin_pitch of the cell of the square it is nearest.
  double cell_margin_pitch = 0.12;
  /// On the grid's border, pixels beyond the border line's centre by more than this (pitches)
  /// are not used: the margin beyond may carry stripes close to the border line.
  double border_margin_pitch = 0.05;
  /// The prior on the neighbours' positions: a neighbour's misfit of prior_scale_px counts as much
  /// as an intensity misfit of robust_scale (the robust loss's scale, 0..255 intensity units).
  double prior_scale_px = 1.0;
  double robust_scale = 20.0;
  /// Kept only when R² ≥ min_r2 and the relative line contrast c1 / (255 − c0)
  /// (TemplateFit::relative_contrast) lies within min_contrast_ratio of the detected corners'
  /// median, both ways. Relative, so that shade (a fold's far side, a roll) does not refuse a
  /// print that is there: on bundled corner_fold's roll the rim corner (19,7) has 0.46 of the
  /// scene's absolute contrast and 1.00 of its relative one. min_r2 is the 5th percentile of R²
  /// over detected corners on the bundled scenes (0.86).
  double min_r2 = 0.85;
  double min_contrast_ratio = 0.5;
  /// Rounds: corners placed in one round are neighbours in the next.
  int max_rounds = 6;
  /// Detected corners fitted (with free line width and blur) to learn the scene's width, blur
  /// and contrast; evenly spread over those with four squares.
  int num_reference_corners = 6;
  /// Then move each border corner of the line fits (no gradient estimate: the grid's border and
  /// the rims) to its template fit, where that is kept by the rules above and lies within
  /// refine_max_shift_px (a larger disagreement leaves the line fit: on rotated's top border,
  /// beside a margin stripe 1–2 px away, two fits 0.6 and 0.8 px away were 1.0 px off). In both
  /// images (MeasureCapture), so that the two estimates of a stereo pair are alike. Measured over
  /// the border corners of the five bundled scenes: 368 moved, 0.242 → 0.105 px RMS, none beyond
  /// 0.7 px.
  bool refine_border = true;
  double refine_max_shift_px = 0.5;
  /// Also place intersections inside the grid whose squares all lie on one side of one of their
  /// lines (beyond it the grid may go on under an occluding flap or a fold's roll, whose outline
  /// the fit can take for the line: fold_over reach16cm's hidden (13,1), (13,3) were placed
  /// 3.5 px off). They are marked Corner::one_sided and are no neighbour for other fits;
  /// MeasureCapture keeps them only where the depth map puts the crossing on its own part's
  /// surface (measure_capture.h).
  bool one_sided = true;
  void Check() const;
};

struct CornerOptions {
  /// Gaussian smoothing of the channel before the gradient-based refinement, pixels.
  double smoothing_sigma_px = 1.0;
  /// Refinement window radius as a fraction of the local pitch (kept off the next line).
  double window_fraction = 0.3;
  int max_iterations = 20;
  /// Inside the grid, refine on the channel divided by its background (the local maximum over
  /// cloth pixels within a line width + 1.5 px, blurred with the mask's normalisation): a shading
  /// ramp across a line (a fold's flank) adds its gradient to one edge of the line and subtracts
  /// it from the other, which pulls the gradient estimate sideways by 0.3–0.6 px (rotated). The
  /// estimate on the channel itself decides whether a crossing is found; the flattened one
  /// replaces it where it lands within flatten_max_shift_px (a background taken across a crease
  /// or an occluding edge can pull it onto other print: corner_fold's folded tip). Border and rim
  /// intersections keep the channel (margin print beside the border line).
  bool flatten_shading = true;
  double flatten_max_shift_px = 1.0;
  /// Corners whose refinement moves them further than this × pitch are rejected.
  double max_shift_fraction = 0.25;
  /// Minimum ratio of the structure tensor's eigenvalues (a crossing, not a single line).
  double min_eigen_ratio = 0.08;
  /// Border corners are started from the position extrapolated from the next two intersections
  /// inwards; grid corners (L junctions) whose line-profile fit ends further than this × pitch
  /// from it are dropped (the fit locked onto print in the margin, e.g. the stripes' corner).
  double max_border_disagreement_fraction = 0.1;
  /// Also refit interior crossings with the line-profile fit (always done on the grid border,
  /// where the gradient estimate is biased by print beyond the border line).
  bool line_fit_interior = false;
  /// Line-profile fits per corner, each started from the previous crossing (the extrapolated
  /// start of a border corner can be a few pixels off where the grid lines bend).
  int line_fit_rounds = 2;
  /// Rim corners (L junctions at a silhouette, both lines ending there): start from the crossing
  /// of the row and column traced from the intersections inside (TraceLine, cut where a trace
  /// turns round the junction onto the other line), with the traced lines' directions at their
  /// ends, and fit each line's offset and slope. The chords to the neighbours inside miss the
  /// lines' bend towards the rim: on corner_fold's roll the start from them lay 5 px off and the
  /// fits 1.0–5 px off (dropped); traced, the starts lie 0.4–0.9 px and the fits 0.03–0.34 px
  /// from the truth (corner_fold 449 → 452 found, every other scene unchanged; docs/measure.md).
  /// False: chords.
  bool trace_rim_lines = true;
  /// ... such a fit is kept only where both lines fit their samples to this RMS, pixels (all
  /// samples, outliers included: two dark features across a line, e.g. the line and the
  /// silhouette beside it, alternate in its samples; measured 0.36 / 0.65 px on one, 0.04–0.13
  /// px on the good fits).
  double rim_trace_max_rms_px = 0.3;
  /// ... and where that fit fails, lands beyond the shift limit or fits its samples roughly, the
  /// lines are fitted again with the traced directions kept and only their offsets free (the
  /// slopes fitted on one short arm each, bent towards the rim, made the two lines nearly
  /// parallel: corner_fold's (12,2) landed 5.9 px off, with offsets only 0.30 px, its samples fit
  /// to 0.06 and 0.28 px). The same limits and rim_trace_max_rms_px apply to the result.
  bool rim_offset_only_fallback = true;
  /// A T junction on a flap's grid border with one of its two squares missing (the cell beside
  /// it lies over the flap's crease, where the cloth rolls over) is kept when its line-profile
  /// fit succeeds and both lines fit their samples to this RMS, pixels (all samples, outliers
  /// included; the limit of rim_trace_max_rms_px); otherwise it is dropped like any corner with
  /// a square missing. Measured on corner_fold and the folds of tests/measure/fold_over: 9
  /// corners added, 0.29–0.69 px from the truth, no other corner moved; a limit of 0.5 px adds 4
  /// more (0.40–0.55 px), 0.1 px none. Off a flap the same rule added corners too, but in
  /// stereo a new right-image corner pulled its pair in the left up to 0.8 px (rotated (14,0):
  /// 0.09 → 0.89 px). 0: such junctions are always dropped.
  double flap_border_max_rms_px = 0.3;
  /// When only one of the two lines fits from the start, re-centre the start on it and fit both
  /// again (a start several pixels off along one line leaves the other's samples on the crossing).
  bool line_fit_recentre = true;
  /// Otherwise inside the grid the gradient estimate is kept unless the line-profile fit lands
  /// further than this from it, pixels (where asymmetric surroundings bias the gradient estimate:
  /// a fold's shading, a foreshortened square beside the crossing).
  double interior_line_fit_switch_px = 0.5;
  /// ... only beside a foreshortened square (interior area below this × the median) or a cell
  /// without a square (squeezed beside a fold seen edge-on: rotated 387 → 389 of 406 within 1 px).
  double foreshortened_area_ratio = 0.7;
  /// > 0: every other interior crossing is fitted too and switched to the line-profile fit where
  /// it lands further than this from the gradient estimate, pixels (the shading beside a fold
  /// seen edge-on biases the gradient estimate by 1–2 px with all four squares present). Off by
  /// default: at 0.8 px the rotated scene gains 389 → 394 of 406 corners within 1 px, but the
  /// blurred, noisy accuracy_synth scene loses 2 found corners (515 → 513 of 525, below 98 %)
  /// and its pixel RMS rises 0.280 → 0.303 px. ≤ 0: one crossing in eight (line width only).
  double interior_line_fit_far_switch_px = 0.0;
  /// Intersections inside the grid (not on its border) with fewer labelled squares around them
  /// than this are dropped: squares on one side only mean the edge of a fold or an occlusion.
  int min_squares_inside = 3;
  /// ... except rim intersections: fewer squares around, the cloth's outline (mask edge) within
  /// rim_distance_fraction × pitch of the seed — the grid lines run up to the silhouette where
  /// the cloth turns away (a crease seen edge-on). They are fitted on the arms of their grid
  /// lines that exist, like border intersections, and kept when both lines fit, the crossing
  /// agrees with the position extrapolated inwards and lies on the cloth. Occlusion edges
  /// (more cloth beyond) are not rims; measure/measure_capture drops corners there by depth.
  bool rim_corners = true;
  /// ... and intersections beside the free edge of a flap folded over the front (SquareLattice::
  /// mirrored) with this part's squares on one side only: the flap hides the cells beyond (their
  /// visible slivers are too narrow to be detected) and a flap square lies 0.5–1.6 pitch straight
  /// out. Fitted like rim intersections (the line along the edge on both arms, the other on its
  /// one arm) from the position extrapolated from the two intersections inwards; dropped with a
  /// labelled square of another part within 0.4 pitch (the flap's border line, where the sheet's
  /// hidden intersections would be placed).
  bool flap_edge_corners = true;
  /// Such an intersection is kept only where its line fit lands within this × pitch of the
  /// position extrapolated from the two intersections inwards. Measured on a 24 px pitch: the
  /// visible ones 0.03–0.92 px from it (bundled corner_fold, the exact folds of
  /// tests/measure/fold_over); the sheet's hidden ones, found on the dark rim of the flap's edge
  /// just over them, 1.65–5.2 px.
  double flap_edge_max_disagreement_fraction = 0.05;
  /// ... and where the line ending there is seen on past the crossing line, towards the flap: as
  /// dark there (over 2 px from beyond the crossing line's half width) as this fraction of its
  /// darkness on the other side. The sheet's intersection just under the flap's edge has no such
  /// stub; it is found on the half of its line the edge leaves, about 1 px from where it projects.
  double flap_edge_min_stub_darkness = 0.5;
  /// The stub is sampled from this far beyond the crossing line's half width, pixels, over
  /// flap_edge_stub_length_px. The visible intersections beside corner_fold's flap have stubs of
  /// 1–3 px before the flap's margin: a window from 1.5 px over 2 px missed three of them (0.16–
  /// 0.45 px off when kept). From 0.25–0.75 px over 1–1.5 px the exact folds of
  /// tests/measure/fold_over keep 0 wrong labels; from 0 px (the crossing line's blurred edge), or
  /// over 0.5 px, a hidden intersection placed from the right image gets a wrong label.
  double flap_edge_stub_from_px = 0.5;
  double flap_edge_stub_length_px = 1.0;
  /// Intersections inside the grid with one of their four squares missing: the grid lines' arms
  /// beside the missing cell run over a crease's roll, a flap's margin or a cell too
  /// foreshortened to detect, where they bend or meet other print. With this on:
  /// - on a flap folded over the front (SquareLattice::mirrored), where the missing cell lies on
  ///   the crease's roll, the intersection is fitted on the two arms between present squares
  ///   only (one arm per line, its direction the chord to the neighbour on it) and kept where
  ///   that fit succeeds; the neighbour must not be on the grid's border (its position is still
  ///   a seed then). The gradient estimate is 0.3–0.9 px off there on corner_fold, a fit over
  ///   both arms 1.0–4.5 px on the exact folds of tests/measure/fold_over; the one-arm fit
  ///   0.1–0.3 px on corner_fold. Off: these intersections are dropped;
  /// - elsewhere, where the fit over every arm would replace the gradient estimate
  ///   (interior_line_fit_switch_px), it is fitted again on those two arms, and that fit decides
  ///   (the steep fold's (13,10), beside the flap's edge: 2.9 px off over every arm).
  bool fit_beside_missing_square = true;
  /// Grid lines are fitted on the cloth mask dilated by this many pixels (a stereo mask can stop
  /// short of the border line).
  int line_fit_mask_dilation_px = 5;
  double rim_distance_fraction = 0.3;
  /// Border intersections whose border line bends differently from the parallel grid line one
  /// step inside (second differences of the two polylines differ by more than this, pixels) are
  /// dropped, worst first.
  double max_border_curvature_deviation_px = 1.5;
  /// Fold tracing: from a corner whose next intersection along a grid line is missing (squares
  /// squeezed beside a fold seen edge-on are not detected), the dark line is traced in short steps
  /// (re-centred on the detrended profile minimum across it) and the crossing lines are counted as
  /// minima of the channel on both sides of it; a missing intersection is added only where a traced
  /// row and a traced column both reach it with the same counted label and their crossing lies
  /// within trace_agreement_px of both hits. A trace that reaches a known intersection at another
  /// position than its count says is discarded.
  bool trace_fold_lines = true;
  double trace_agreement_px = 1.0;
  /// The crossing placed from the traces must lie within trace_agreement_px of every hit across
  /// the hit's traced line and within this along it: a hit is a minimum of the crossing profile,
  /// whose position along the traced line is uncertain by about a line width over the sine of the
  /// crossing angle (rows climbing through a fold seen edge-on cross the columns at 30–50°).
  /// Measured (2.0 against the isotropic 1.0 px): rotated 494 → 496 found, two_corner 522 → 523
  /// (the new one 1.1 px off), the other scenes unchanged, 0 wrong labels.
  double trace_agreement_along_px = 2.0;
  /// Minimum depth of the traced line across it, grey levels (0..255); a crossing line's minimum on
  /// its sides must be twice as deep. Measured (rotated / corner_fold found): 1.25 → 442 (1 wrong
  /// label) / 429, 2 → 453 / 430, 3 → 460 / 431, 4 → 460 / 433, all with 0 wrong labels.
  double trace_min_prominence = 4.0;
  /// Bridging: a grid line traced from a known intersection through the next known one along it,
  /// at most this many steps away (≥ 2; < 2 = off), has exactly gap − 1 crossings in between:
  /// the most prominent minima of its crossing profile, taken only when the weakest of them is at
  /// least trace_bridge_min_prominence deep (grey levels, both sides summed) and
  /// trace_bridge_min_ratio times as deep as the strongest other minimum there.
  int trace_bridge_max_gap = 6;
  double trace_bridge_min_prominence = 4.0;
  double trace_bridge_min_ratio = 2.0;
  TemplateFitOptions template_fit;
  void Check() const;
};

/// How the starting point of a corner was found.
/// kTraced: found by fold tracing (CornerOptions::trace_fold_lines), no squares around it.
/// kTemplate: placed by the grid template fit (grid_template.h) after the line fits gave none.
enum class CornerSeed { kMinimax, kExtrapolated, kCellGeometry, kTraced, kTemplate };
std::string_view ToString(CornerSeed seed);

struct Corner {
  int i = 0, j = 0;                     ///< grid index
  Vector2d px = Vector2d::Zero();       ///< refined position, pixels
  Vector2d seed_px = Vector2d::Zero();  ///< starting point, pixels
  CornerSeed seed = CornerSeed::kMinimax;
  int num_squares = 0;  ///< labelled squares around it (1..4)
  /// Inside the grid: the gradient (Förstner) estimate, pixels; `px` too unless the line-profile
  /// fit replaced it (`line_fit`). NaN on the grid border (always the line fit there). The
  /// gradient estimate's bias is the same in both stereo images and cancels in the disparity;
  /// stereo uses it in both images unless both took the line fit (corners_3d.h).
  Vector2d px_gradient = Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  bool line_fit = false;  ///< px is the line-profile fit (always on the border)
  /// Beside the free edge of a flap folded over the front, an occluding edge within about a
  /// pitch, with this part's squares on one side only (CornerOptions::flap_edge_corners). The image
  /// alone cannot always tell such a corner from the sheet's intersection hidden just under the
  /// flap; MeasureCapture keeps it only where the depth map confirms it (measure_capture.h).
  bool beside_flap_edge = false;
  /// Placed by the template fit with its squares, inside the grid, on one side of one of its
  /// lines only (TemplateFitOptions::one_sided). Like beside_flap_edge, the image alone cannot
  /// tell it from an intersection hidden just beyond an occluding outline; MeasureCapture keeps
  /// it only where the depth map confirms it.
  bool one_sided = false;
  /// An L junction on a silhouette, placed on its lines traced from inside
  /// (CornerOptions::trace_rim_lines): where the cloth turns away from the camera, off the plane
  /// of its neighbours.
  bool rim_traced = false;
};

/// Why DetectCorners placed no corner at an intersection of the grid (GridDetection::not_placed),
/// by the stage that decided it (docs/measure.md describes each check).
enum class CornerDrop {
  kNoSquare,            ///< no labelled square beside it: outside the detected grid, hidden, or its
                        ///< squares too foreshortened or cut to be detected
  kNotRefined,          ///< seeded, but no crossing found near the seed
  kRimWithoutStart,     ///< at a silhouette with one side missing: no start for its line fit
  kLinesNotFitted,      ///< on the border or a rim: its two lines could not both be fitted
  kFitTooFar,           ///< the line fit landed beyond the shift limit from its start
  kOffCloth,            ///< a rim crossing off the cloth
  kNoStubPastEdge,      ///< beside a flap's edge, its line does not go on past the crossing
  kTracedFitRough,      ///< a rim L junction whose traced lines fit their samples too roughly
  kBorderCurvature,     ///< its border line bends unlike the grid line inside
  kSquaresMissing,      ///< too few squares around it
  kFlapSquaresMissing,  ///< on a flap, squares missing and not fitted on the crease
  kOtherPartEdge,       ///< at the edge of another labelled part of the grid
  kDuplicate,           ///< on the same crossing as another label
  // Dropped by MeasureCapture after the detection:
  kAtOcclusionEdge,  ///< at an occlusion edge of the depth map (it may be hidden)
  kOffSheetSurface,  ///< beside a flap's edge, off the sheet's surface in depth
  kNeighbourTooFar,  ///< further from a neighbour in 3D than the line between them can stretch
  kOverridden,       ///< rejected or relabelled away by the overrides file (keep last: tests loop
                     ///< to it)
};
/// A short English phrase for the reason ("no labelled square beside it", ...).
const char* ToString(CornerDrop why);
/// The reason as an identifier for files and scripts ("no_square", "not_refined", ...).
const char* ToCode(CornerDrop why);

/// A grid intersection without a corner, and why.
struct CornerNotPlaced {
  int i = 0, j = 0;
  CornerDrop why = CornerDrop::kNoSquare;
  /// Where the detector had it when it was dropped (pixels; NaN when it never had an estimate:
  /// kNoSquare, kNotRefined).
  Vector2d px = Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
};

/// Reasons for intersections without a corner, by their (i, j): the reason and where the
/// intersection was when it was dropped (NaN when it had no estimate).
using NotPlacedReasons = std::map<std::pair<int, int>, std::pair<CornerDrop, Vector2d>>;
/// Every intersection of `grid` without one of `corners`, sorted by (j, i), with its reason from
/// `why`, or `fallback` (no position) where `why` has no entry.
std::vector<CornerNotPlaced> IntersectionsWithoutCorner(const GridSpec& grid,
                                                        const std::vector<Corner>& corners,
                                                        const NotPlacedReasons& why,
                                                        CornerDrop fallback);

/// Stage 4 (report 3.2.3): for every intersection with ≥ 1 labelled square around it, the point
/// minimising the largest distance to the surrounding squares (3–4 squares, or 2 diagonal ones;
/// distance transforms on crops), else extrapolated along the grid lines from refined neighbours
/// (border intersections with one 4-neighbour, grid corners), else from the cell geometry; then
/// refined on the grid lines: the point q minimising Σ w (∇I·(p − q))² over a Gaussian window of
/// the smoothed channel (Förstner 1987; the gradient on both edges of a dark line makes q its
/// centre line, so q is the crossing of the line centres), weights zero off the cloth.
/// `not_placed` (optional): every grid intersection left without a corner and why, by (j, i).
std::vector<Corner> DetectCorners(const SquareSet& squares, const SquareLattice& lattice,
                                  const GridSpec& grid, const cv::Mat& mask,
                                  const CornerOptions& options = {},
                                  std::vector<CornerNotPlaced>* not_placed = nullptr);

// ---------------------------------------------------------------------------------------------
// All stages.

struct GridDetectionOptions {
  SquareDetectionOptions squares;
  NeighbourhoodOptions neighbourhoods;
  LatticeOptions lattice;
  CornerOptions corners;
  void Check() const;
};

struct GridDetection {
  SquareSet squares;
  Neighbourhoods neighbourhoods;
  SquareLattice lattice;
  std::vector<Corner> corners;  ///< sorted by (j, i)
  /// Every grid intersection without a corner and why, sorted by (j, i) (after MeasureCapture:
  /// in the cloth's labels, with the corners it dropped).
  std::vector<CornerNotPlaced> not_placed;
  std::string BriefReport() const;
  /// "not placed: N of M intersections — n₁ <reason> (i,j) (i,j) …; n₂ …", at most
  /// `max_labels` labels per reason; empty when every intersection has a corner.
  std::string NotPlacedReport(int max_labels = 6) const;
  /// not_placed as CSV: header "i,j,px,py,reason,description", one intersection a row (px,py
  /// "nan" without an estimate; reason: ToCode; description: ToString, quoted).
  std::string NotPlacedCsv() const;
};

/// 3D point seen at a pixel of the image (metres, any fixed frame); false when unknown.
using PointLookup = std::function<bool(const Vector2d& px, Vector3d* xyz_m)>;

/// Runs the four stages. With `xyz_at` the labelling checks every lattice step in 3D (see
/// LabelSquares). Throws FailureError (message: what was found) when no grid is found.
GridDetection DetectGrid(const cv::Mat& color_bgr, const cv::Mat& mask, const GridSpec& grid,
                         const GridDetectionOptions& options = {}, const PointLookup& xyz_at = {});
/// DetectGrid's stages 2–4 on the squares stage 1 found (DetectSquares with the same mask, grid
/// and options.squares): the same result as DetectGrid. For callers that need the squares' pitch
/// estimate before the rest (MeasureCapture starts the right image with it).
GridDetection DetectGridFromSquares(SquareSet squares, const cv::Mat& mask, const GridSpec& grid,
                                    const GridDetectionOptions& options = {},
                                    const PointLookup& xyz_at = {});

/// Debug image: squares tinted, corners (red: minimax seed, orange: extrapolated) and (i,j)
/// labels every `label_every` intersections (and on the border).
cv::Mat DrawDetection(const cv::Mat& color_bgr, const GridDetection& detection,
                      int label_every = 2);

// ---------------------------------------------------------------------------------------------
// Manual corrections.

/// A JSON override file: {"reject": [[i, j], ...], "relabel": [{"from": [i, j], "to": [i, j]},
/// ...], "shift": [di, dj], "anchor": {"px": [x, y], "ij": [i, j]}}. "shift" is added to every
/// label first (fixes an anchoring off by whole cells), then relabels apply, then rejections (by
/// the final label). "anchor" labels a grid that shows no border to count from: the intersection
/// nearest the left image's pixel (x, y) is the cloth's (i, j) (LatticeOptions::anchor); it
/// excludes a shift.
struct LabelOverrides {
  struct Anchor {
    Vector2d px = Vector2d::Zero();                ///< left image, pixels
    Eigen::Vector2i ij = Eigen::Vector2i::Zero();  ///< the cloth's label (as corners.csv names it)
  };
  std::vector<Eigen::Vector2i> reject;
  std::vector<std::pair<Eigen::Vector2i, Eigen::Vector2i>> relabel;
  Eigen::Vector2i shift = Eigen::Vector2i::Zero();
  std::optional<Anchor> anchor;
  std::string source;  ///< where they were read from, for messages (ReadLabelOverrides)

  /// Throws InputError naming `source` and the entry when a rejected, relabelled or anchored
  /// (i,j) lies outside `grid` (a typo would otherwise change nothing, silently).
  void Validate(const GridSpec& grid) const;
};
/// Throws InputError naming the file and the bad key.
LabelOverrides ReadLabelOverrides(const std::filesystem::path& path);
/// Applies the overrides; corners relabelled outside the grid or onto a duplicate label are
/// dropped. Returns the number of corners changed or dropped.
int ApplyLabelOverrides(const LabelOverrides& overrides, const GridSpec& grid,
                        std::vector<Corner>* corners);

}  // namespace drapelab::measure
