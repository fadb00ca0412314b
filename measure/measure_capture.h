#pragma once
/// From a capture to a measured cloth: grid detection on the left (and right) image, 3D corners,
/// the uv-xyz ClothMesh, the dense (u,v) image, and the files of `drapelab measure`
/// (corners.csv, overlay PNG, the textured heightfield of the depth map).
#include <filesystem>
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

struct MeasureOptions {
  GridDetectionOptions detection;  ///< left image (and right image, with its own pitch)
  Corner3dOptions corners_3d;
  std::optional<LabelOverrides> overrides;  ///< applied to the left corners
  /// Occlusion edges in the depth map: a left corner is dropped when more than
  /// `max_occluded_fraction` of the valid depths within `occlusion_window_radius_px` deviate by
  /// more than `occlusion_depth_step_m` from the plane fitted to them (another part of the cloth
  /// in front of or behind it; a fold's tip poking through). ≤ 0 disables the check.
  double occlusion_depth_step_m = 0.004;
  double max_occluded_fraction = 0.05;
  int occlusion_window_radius_px = 5;
  void Check() const;
};

struct MeasureResult {
  GridDetection left;
  std::optional<GridDetection> right;  ///< when a right image was given and a grid found in it
  std::string right_failure;           ///< why the right image gave no grid (empty otherwise)
  std::vector<Corner3d> corners;       ///< one per left corner, sorted by (j, i)
  Corner3dSummary corners_3d_summary;
  ClothMesh mesh;  ///< num_u × num_v vertices, invalid where not measured
  cv::Mat uv;      ///< CV_32FC2 H×W dense (u,v), metres, NaN off the grid
  std::string BriefReport() const;
};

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
/// (stereo, else depth lookup), mesh and dense uv. Throws FailureError (with what was found)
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
