#pragma once
/// RenderStereo: photographs a cloth mesh with its printed pattern through a calibrated rig and
/// returns the images together with exact ground truth (depth, mask, grid intersections).
///
/// Method (docs/synth.md):
///  - Rays, not remapping: every sub-pixel sample's viewing ray is the exact undistorted ray of
///    its (distorted) pixel position — the inverse of OpenCV's distortion model solved by Newton
///    iteration on the pixel-centre lattice, bilinearly interpolated between pixel centres (error
///    < 1e-4 px for ordinary lenses). Triangles are rasterised in normalised image coordinates,
///    where they stay straight, with a z-buffer.
///  - Perspective-correct interpolation of rest (u,v), vertex normals and shadow factors
///    (barycentrics divided by depth); the pattern is evaluated procedurally per sample
///    (Pattern::Color, analytically box-filtered over the sample footprint), never from a bitmap.
///  - S×S supersampling per pixel (S odd: the centre sample is the pixel centre, which gives the
///    exact depth/mask truth); pixels inside one smooth piece of cloth are shaded once with the
///    pattern box-filtered over the whole pixel, edge pixels per sample. Lambertian shading with
///    ambient light and a wrapped ("soft") key light, optional self-shadowing from a shadow map
///    (per vertex, PCF-softened), a dark background, Gaussian defocus blur, Gaussian sensor noise,
///    8-bit quantisation.
///  - Deterministic: identical inputs and seed → identical bytes, independent of thread count.
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "core/cloth_mesh.h"
#include "core/stereo_calibration.h"
#include "datasets/pattern.h"
#include "datasets/rig.h"

namespace drapelab::datasets {

struct RenderOptions {
  int supersampling = 3;        ///< S: S×S samples per pixel; odd, 1..7
  double ambient = 0.30;        ///< ambient light, fraction of full white
  double key_intensity = 0.75;  ///< key light at normal incidence, fraction of full white
  /// Direction towards the key light, world frame (normalised internally): upper left, in front.
  Vector3d key_direction_world = Vector3d(-0.35, 0.55, 0.75);
  double key_wrap = 0.25;            ///< wrap lighting softness, [0, 1) (0 = pure Lambert)
  bool shadows = true;               ///< self-shadowing from a shadow map
  double shadow_softness_m = 0.004;  ///< PCF radius of the shadow map, m
  double background = 0.05;          ///< background grey level, [0, 1]
  double blur_sigma_px = 0.5;        ///< Gaussian defocus blur, pixels (0 disables)
  double noise_sigma_dn = 1.5;       ///< Gaussian sensor noise, 8-bit digital numbers (0 disables)
  uint64_t seed = 0;                 ///< sensor-noise seed
  int num_threads = 0;               ///< worker threads; 0 = std::thread::hardware_concurrency()
  bool render_third = true;          ///< render the rig's third camera if it has one

  /// False (with a message) unless every field is in range.
  bool IsValid(std::string* error) const;
  /// Throws InputError naming `what` unless IsValid.
  void Check(const std::string& what = "render options") const;
};

/// Ground truth of the printed grid intersections, one row per intersection (i,j) in the order
/// k = i + num_u·j. Pixel coordinates follow OpenCV (pixel centres at integers) and include lens
/// distortion (ProjectPoint / cv::projectPoints). "visible" = the intersection lies on the cloth,
/// projects inside the image ([−0.5, W−0.5) × [−0.5, H−0.5)) and the ray to it hits no other
/// part of the cloth first (1 mm tolerance along the ray).
struct CornerTruth {
  MatrixX2i ij;             ///< N×2 grid index (i, j)
  MatrixX2d uv;             ///< N×2 rest (u, v), m
  MatrixX3d xyz;            ///< N×3 position in the left camera frame, m (NaN off the cloth)
  MatrixX2d px_left;        ///< N×2 pixels in the left image (NaN when behind the camera)
  VectorXu8 visible_left;   ///< N, 1 = visible in the left image
  MatrixX2d px_right;       ///< N×2 pixels in the right image
  VectorXu8 visible_right;  ///< N
  MatrixX2d px_third;       ///< N×2 pixels in the third image (empty without a third camera)
  VectorXu8 visible_third;  ///< N (empty without a third camera)
  /// N×2 foreshortening at each intersection: image width, in pixels per metre of cloth, across
  /// the grid line of constant u (column 0) and of constant v (column 1), from the Jacobian of
  /// the rest-uv → pixel map on the rendered triangle the intersection lies on. Times the printed
  /// line width it is the line's width in the image; near 0 where the cloth is seen edge-on.
  /// NaN off the cloth. truth.h5: /truth/corners/across_px_per_m_{left,right,third}.
  MatrixX2d across_px_per_m_left;
  MatrixX2d across_px_per_m_right;
  MatrixX2d across_px_per_m_third;  ///< empty without a third camera

  int size() const { return static_cast<int>(ij.rows()); }
};

/// Images and truth of one stereo render.
struct StereoRender {
  cv::Mat left;         ///< H×W CV_8UC3, BGR
  cv::Mat right;        ///< H×W CV_8UC3, BGR
  cv::Mat third;        ///< H×W CV_8UC3, BGR (empty without a third camera)
  cv::Mat depth_left;   ///< H×W CV_32FC1, Z in the left camera frame at each pixel centre, m, NaN
                        ///< off the cloth
  cv::Mat mask_left;    ///< H×W CV_8UC1, 1 where the pixel centre's ray hits the cloth
  cv::Mat depth_right;  ///< H×W CV_32FC1, Z in the right camera frame, m, NaN off the cloth
  cv::Mat mask_right;   ///< H×W CV_8UC1
  CornerTruth corners;  ///< the pattern's grid intersections
  ClothMesh mesh_in_left;         ///< the rendered mesh with xyz in the left camera frame, m
  StereoCalibration calibration;  ///< left/right calibration of the rig (calib.yaml contents)
};

/// Renders `mesh` (xyz in the world frame of `rig.left_from_world`, uv the rest coordinates
/// the pattern is printed in; invalid vertices' triangles are skipped) with `pattern` through
/// every camera of `rig`. Both sides of the cloth show the pattern. Throws InputError for an
/// invalid mesh, pattern, rig or options.
StereoRender RenderStereo(const ClothMesh& mesh, const Pattern& pattern, const StereoRig& rig,
                          const RenderOptions& options = RenderOptions());

/// Grid-intersection truth alone (no images): positions on `mesh` (found from the rest uv),
/// projections and visibility in every camera of `rig`.
CornerTruth ComputeCornerTruth(const ClothMesh& mesh, const GridSpec& grid, const StereoRig& rig);

}  // namespace drapelab::datasets
