#pragma once
/// From a capture to a measured cloth: grid detection on the left (and right) image, 3D corners,
/// the uv-xyz ClothMesh, the dense (u,v) image, and the files of `drapelab measure`
/// (corners.csv, overlay PNG, the textured heightfield of the depth map).
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "capture/capture_types.h"
#include "core/cloth_mesh.h"
#include "core/grid_spec.h"
#include "core/stereo_calibration.h"
#include "measure/corners_3d.h"
#include "measure/grid_detection.h"

namespace drapelab::measure {

/// A direction in the image: right = +x (columns), up = −y (rows run down).
enum class ImageDirection { kRight, kUp, kLeft, kDown };

/// Where the cloth's +u and +v grid axes run in the (left) image. The detector labels
/// intersections as it sees them — i to image-right, j to image-up, (0,0) bottom-left (DESIGN.md)
/// — which is the cloth's own (i,j) only when the specimen hangs with u to the right and v up. A
/// specimen cut the other way and hung turned (u vertical), or seen from its back, has its own
/// labels elsewhere; with its axes given, corners, mesh, corners.csv, overlay and dense uv are in
/// the cloth's (i,j) and (u,v). The square lattice (GridDetection::lattice) stays in the image
/// frame. One axis must be horizontal and the other vertical; the grid is seen as
/// num_v × num_u intersections when u is vertical.
struct ClothAxes {
  ImageDirection u = ImageDirection::kRight;
  ImageDirection v = ImageDirection::kUp;

  /// Parses "U,V" with U, V in {right, up, left, down}, e.g. "up,left" (a specimen turned 90°
  /// anticlockwise). Throws InputError naming `what` and the text.
  static ClothAxes Parse(const std::string& text, const std::string& what = "cloth axes");
  std::string ToString() const;
  bool IsImageFrame() const { return u == ImageDirection::kRight && v == ImageDirection::kUp; }
  bool UIsVertical() const { return u == ImageDirection::kUp || u == ImageDirection::kDown; }
  /// Throws InputError unless one axis is horizontal and the other vertical.
  void Check() const;
  /// The grid as the image shows it (counts and pitches swapped when u is vertical; origin 0).
  GridSpec SeenGrid(const GridSpec& cloth) const;
  /// Relabels corners detected on SeenGrid(cloth) with the cloth's own (i,j), re-sorted by (j, i).
  void ToCloth(const GridSpec& cloth, std::vector<Corner>* corners) const;
  /// ... likewise the intersections the detection did not place (GridDetection::not_placed).
  void ToCloth(const GridSpec& cloth, std::vector<CornerNotPlaced>* not_placed) const;
  /// The cloth's own (i,j) of the intersection seen at (i_seen, j_seen) on SeenGrid(cloth).
  Eigen::Vector2i ClothLabel(const GridSpec& cloth, int i_seen, int j_seen) const;
};

struct MeasureOptions {
  GridDetectionOptions detection;  ///< left image (and right image, with its own pitch)
  Corner3dOptions corners_3d;
  /// The cloth's axes in the image (default: u right, v up, the image frame).
  ClothAxes cloth_axes;
  /// Applied to the left corners, after the relabelling by cloth_axes (so the override file
  /// names the labels the user reads on the overlay and in corners.csv).
  std::optional<LabelOverrides> overrides;
  /// Occlusion edges in the depth map: a left corner is dropped when more than
  /// `max_occluded_fraction` of the valid depths within `occlusion_window_radius_px` deviate by
  /// more than `occlusion_depth_step_m` from the plane fitted to them, and the window holds a
  /// step: two 4-adjacent pixels whose depths differ by more than `occlusion_depth_step_m` and by
  /// more than `occlusion_jump_ratio` times the differences beside them along the same row or
  /// column (another part of the cloth in front of or behind it: a fold's tip poking through).
  /// A fold seen nearly edge-on is off the plane but steep and continuous, and is kept.
  /// ≤ 0 disables the check.
  double occlusion_depth_step_m = 0.004;
  double max_occluded_fraction = 0.05;
  double occlusion_jump_ratio = 3.0;
  int occlusion_window_radius_px = 5;
  /// The window's radius for corners beside a flap's free edge (Corner::beside_flap_edge), which
  /// lies a few pixels away by construction: detection has placed them only where no square of
  /// the flap lies within 0.4 pitch, and the depth test looks at the crossing itself.
  int flap_edge_occlusion_radius_px = 2;
  /// Such corners are kept only on their own part's surface: the depth at the crossing and up to
  /// this far beyond it towards the flap's edge (pixels) within occlusion_depth_step_m of the
  /// surface extrapolated from the two corners inwards (without a depth map they are dropped).
  double flap_edge_clear_px = 2.0;
  /// Corners the template fit placed with their squares on one side of a line only
  /// (Corner::one_sided) are kept by the same surface test, at the crossing itself and this far
  /// beyond it (pixels), and not by the occlusion window: the occluding outline can lie closer to
  /// a visible crossing than any window (bundled corner_fold: the flap's edge 1 px below (13,10),
  /// 2 px beside (9,1)). Measured on the 18 fold_over cases (true and SGBM depth): the hidden
  /// intersections the fit places on a roll's or a flap's outline are all dropped by it.
  double one_sided_clear_px = 0.0;
  /// A marked corner (beside_flap_edge or one_sided) that fails that test is still kept where the
  /// cloth ends beside it and nothing lies between it and its neighbours: at least this fraction
  /// of the disc around it, of radius its mean distance to its 4-neighbours, has no depth (off the
  /// cloth), and from every 4-neighbour to the crossing the depth along the straight line, pixel
  /// by pixel, is known and steps by no more than occlusion_depth_step_m. Its squares then end at
  /// the cloth's own silhouette against the background, and the extrapolation fails only because
  /// the cloth turns away there. Measured on corner_fold: (19,7), 0.62 px from its truth, 4.8 mm
  /// off the straight extrapolation round the roll (off-cloth share 0.34), and (9,0), 0.30 px,
  /// 7.4 mm off it at the crease's tip (0.39; the roll lies 22 mm in front 3 px beside it, not
  /// between it and its neighbours). fold_over reach34cm's hidden (4,0), 2.1 px from where it
  /// projects at the sheet's bottom edge (0.40), is dropped: its crossing lies on the flap, 8 mm in
  /// front of the sheet from 4 px before it. Through SGBM it adds no corner on corner_fold,
  /// rotated and the 18 folds of tests/measure/fold_over (their corners are unchanged). ≤ 0
  /// disables it.
  double silhouette_off_cloth_fraction = 0.25;
  /// With the right image, a corner the occlusion test drops is kept where it is triangulated
  /// with the right corner of the same label, passes the 3D stage's stereo checks, and every
  /// prediction of its depth by its triangulated neighbours that passed the occlusion test (the
  /// midpoint of the two beside it along a grid line, the extrapolation from the two inwards; at
  /// least one) lies within Corner3dOptions::max_depth_roughness_m of it. Stereo matching fails
  /// on a fold seen steeply and leaves steps in the depth map there that no occluder made
  /// (bundled rotated through SGBM: 23 corners along its fold); a corner detected on an
  /// occluder's outline, its intersection hidden, triangulates inconsistently with its
  /// neighbours. (The 3D stage's own roughness test needs only one prediction to agree: on
  /// rotated it kept (15,23) 11 mm off.)
  bool occlusion_edge_kept_if_triangulated = true;
  /// With the right image, a rim L junction the detection dropped only because its traced lines
  /// fit their samples roughly (CornerDrop::kTracedFitRough: a line bent towards the silhouette
  /// within the samples) is kept at its lines' crossing where it passes the same stereo checks and
  /// its stereo depth agrees within occlusion_depth_step_m with the depth map at its left pixel
  /// (its left position is the uncertain one: off along the epipolar line it still triangulates
  /// with the right corner, at the wrong depth). Measured on corner_fold: (17,6), 0.10 px and
  /// 0.26 mm from its truth with samples fitted to 1.08 and 1.03 px, the right corner 0.38 px
  /// from its truth; (18,7), 1.37 px off, has no right corner and stays out. Rendered with other
  /// noise seeds (2–5) (17,6) is kept 0.45 and 1.20 px from its truth and left out twice (with
  /// seed 5 its fit lies 1.24 px off, 7.4 mm in depth, and only the depth map's check drops it).
  bool rough_rim_kept_if_triangulated = true;
  /// Intersections the right image shows and the left does not — a fold the left camera sees
  /// more obliquely than the right, its lines too thin to resolve (bundled rotated scene: columns
  /// 12–13 of the fold 2–5 px apart in the left image, 7–9 px in the right) — are placed in the
  /// left image where the right camera's ray through the right corner meets the depth map's
  /// surface (TransferRightCornerToLeft; source kRightDepth). One is kept where it lands on the
  /// cloth away from occlusion edges and every 4-neighbour measured from the left image is
  /// between transfer_min_pitch_ratio and transfer_max_pitch_ratio pitches from it in 3D (at
  /// least one such neighbour: a label off by one lands on a neighbour, 0 or 2 pitches away).
  /// Labels named by the override file are not transferred. Needs the right image, the
  /// calibration and the depth map.
  bool transfer_right_only = true;
  double transfer_min_pitch_ratio = 0.5;
  double transfer_max_pitch_ratio = 1.5;
  /// Two 4-neighbouring corners cannot lie further apart in 3D than the printed line between them
  /// is long, stretched: a corner with such a link is a crossing one line off its label (measured
  /// on the bundled Cusick drape's 8-node variant: (12,10), traced across a sliver of a cell on a
  /// steep wall, 2.13 pitches from (11,10)). Where a link is longer than this × the median link
  /// (median: so that a wrong --pitch-mm does not drop every corner), the corner with the larger
  /// share of such links (then the larger mean |log| of its links' ratios) is dropped, until none
  /// is left (CornerDrop::kNeighbourTooFar). ≤ 0 disables it.
  double max_link_to_median_ratio = 1.4;
  void Check() const;
};

/// The check of MeasureOptions::max_link_to_median_ratio on `corners` (grid labels, xyz in any
/// metric frame; those without a 3D source are not checked and do not count): the labels to
/// drop, in the order dropped. pitch_u_m, pitch_v_m: the grid's pitches (m).
std::vector<std::pair<int, int>> CornersTooFarFromTheirNeighbours(
    const std::vector<Corner3d>& corners, double pitch_u_m, double pitch_v_m,
    double max_link_to_median_ratio);

struct MeasureResult {
  GridDetection left;
  std::optional<GridDetection> right;  ///< when a right image was given and a grid found in it
  std::string right_failure;           ///< why the right image gave no grid (empty otherwise)
  std::vector<Corner3d> corners;       ///< one per left corner, sorted by (j, i)
  Corner3dSummary corners_3d_summary;
  ClothMesh mesh;  ///< num_u × num_v vertices, invalid where not measured
  cv::Mat uv;      ///< CV_32FC2 H×W dense (u,v), metres, NaN off the grid
  /// The measured scale: the median over the mesh's measured 4-neighbour pairs of their 3D
  /// distance over their rest distance (the pitch), and how many pairs. NaN without a pair.
  double neighbour_to_pitch_ratio = std::numeric_limits<double>::quiet_NaN();
  int num_neighbour_pairs = 0;
  /// What the caller should be told (the CLI prints each as "warning: …"): a scale beyond
  /// [0.8, 1.25] over at least 10 pairs — a grid pitch given in the wrong unit or for another
  /// print, or a calibration of another rig; cloth stretched by its own weight stays well inside.
  std::vector<std::string> warnings;
  std::string BriefReport() const;
};

/// MeasureResult::neighbour_to_pitch_ratio of a mesh (rest uv and xyz in metres, valid flags),
/// over its 4-neighbour pairs along the grid (mesh ij), with the number of pairs used.
double NeighbourToPitchRatio(const ClothMesh& mesh, int* num_pairs = nullptr);

/// The occlusion test MeasureCapture drops left corners by (MeasureOptions::occlusion_*): true when
/// the depth map (CV_32FC1 H×W, metres, NaN or ≤ 0 unknown) around pixel px is off its fitted plane
/// and steps. False when the check is disabled or the depth map is empty.
bool AtOcclusionEdge(const cv::Mat& depth, const Vector2d& px, const MeasureOptions& options);

/// The surface test MeasureCapture keeps the corners marked Corner::beside_flap_edge or
/// Corner::one_sided by (MeasureOptions::flap_edge_clear_px, one_sided_clear_px): such a corner
/// stays where, on every side with its two next corners along the grid found and unmarked (at
/// least one such side), the depth extrapolated from them holds within occlusion_depth_step_m at
/// the crossing and the clear distance beyond (depth: CV_32FC1 H×W, metres, NaN or ≤ 0 unknown;
/// corners in pixels of the same image), or where it lies at the cloth's own silhouette
/// (MeasureOptions::silhouette_off_cloth_fraction). Unmarked corners are kept as they are; without
/// a depth map the marked ones are dropped. Order kept.
std::vector<Corner> KeepMarkedCornersOnTheirSurface(const std::vector<Corner>& corners,
                                                    const cv::Mat& depth,
                                                    const MeasureOptions& options);

/// The point where the right camera's ray through px_right (original right image, pixels) first
/// meets, going out from the right camera, the surface the left camera sees: the depth map
/// (CV_32FC1 H×W on the original left image, metres along the optical axis, NaN or ≤ 0 unknown,
/// bilinear between pixels). Returns xyz in the left camera frame (metres) and its left pixel.
/// A crossing where the depth map jumps (an occluding edge of the left view, the test of
/// AtOcclusionEdge with a radius of 1 px) is not the surface and the search goes on. Where the
/// left camera sees the surface obliquely its left pixel is well determined: a depth error δz
/// moves it by δz over the difference of the surface's and the ray's depth slopes per pixel.
/// Returns false when the ray meets no continuous part of the map (or the map is empty).
bool TransferRightCornerToLeft(const cv::Mat& depth, const StereoCalibration& calib,
                               const Vector2d& px_right, const MeasureOptions& options,
                               Vector3d* xyz_m, Vector2d* px_left);

/// ClothMesh::FromGrid(num_u, num_v, pitch, origin) with xyz = the corners' xyz (left camera
/// frame, metres) and valid = 1 where a corner has 3D, 0 elsewhere (xyz NaN there).
ClothMesh BuildClothMesh(const GridSpec& grid, const std::vector<Corner3d>& corners);

/// Dense (u,v) for every cloth pixel inside a grid square whose four corners were found:
/// bilinear interpolation of the corners' uv, inverted per pixel (the pixel's bilinear
/// coordinates (s,t) in the quad of the four corner pixels, Newton iteration).
/// Returns CV_32FC2 H×W (u_m, v_m), NaN elsewhere. mask: CV_8UC1 (nonzero = cloth) or empty.
cv::Mat DenseUv(const GridSpec& grid, const std::vector<Corner>& corners, cv::Size image_size,
                const cv::Mat& mask);

/// The whole measurement: detect the grid on capture.color (inside capture.mask), on the right
/// image if given (BGR, original/unrectified right camera; needs `calib`), xyz per corner
/// (stereo, else depth lookup), mesh and dense uv. `grid` is the cloth's grid (num_u along u);
/// options.cloth_axes says how it lies in the image. Throws FailureError (with what was found)
/// when no grid is found in the left image, InputError for bad inputs.
MeasureResult MeasureCapture(const capture::Capture& capture, const GridSpec& grid,
                             const cv::Mat& right_bgr, const StereoCalibration* calib,
                             const MeasureOptions& options = {});

/// corners.csv (DESIGN.md): header `i,j,u_m,v_m,px,py,x_m,y_m,z_m` then one row per corner;
/// xyz `nan` when unknown. Written atomically.
void WriteCornersCsv(const std::filesystem::path& path, const GridSpec& grid,
                     const std::vector<Corner3d>& corners);

/// Overlay PNG content: DrawDetection plus 3D source (green ring: stereo, blue ring: depth).
cv::Mat DrawOverlay(const cv::Mat& color_bgr, const MeasureResult& result);

/// xyz (left camera frame, m) of every `step`-th pixel with valid depth (finite, > 0): Z·K⁻¹[x y 1]
/// with the left camera's distortion undone (calib), or capture.points. A CV_32FC3 image of
/// ceil(rows/step) × ceil(cols/step); NaN where unknown. With `only` (CV_8UC1, the capture's
/// size) the pixels where it is 0 stay NaN. Throws InputError when neither calib (with depth)
/// nor capture.points is there.
cv::Mat BackProjectDepth(const capture::Capture& capture, const StereoCalibration* calib, int step,
                         const cv::Mat& only = cv::Mat());

/// The heightfield mesh of the depth map (report Figure 7): a vertex every `step_px` pixels
/// where depth is valid (xyz in the left camera frame: Z·K⁻¹[x y 1] undistorted, or
/// capture.points), two triangles per 2×2 block of valid vertices whose depths differ by less
/// than `max_depth_jump_m`, coloured by the image. Writes `path` as PLY (binary, per-vertex
/// colours) when it ends in .ply, or as OBJ + MTL + PNG texture when it ends in .obj.
/// Returns the number of vertices. Throws InputError when neither calib nor points is given.
int WriteHeightfieldMesh(const std::filesystem::path& path, const capture::Capture& capture,
                         const StereoCalibration* calib, int step_px = 2,
                         double max_depth_jump_m = 0.02);

}  // namespace drapelab::measure
