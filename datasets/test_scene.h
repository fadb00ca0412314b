#pragma once
/// MakeTestStereoScene: a rendered stereo pair with exact ground truth in one call, without the
/// simulator — for the capture, measure and end-to-end tests.
///
///   datasets::TestSceneOptions options;            // tea towel, 21×25 at 20 mm, ~1 m away
///   options.render.seed = 7;
///   const datasets::TestStereoScene scene = datasets::MakeTestStereoScene(options);
///   scene.render.left / .right                     // CV_8UC3 BGR, 1024×768
///   scene.render.calibration                       // StereoCalibration (calib.yaml contents)
///   scene.render.depth_left / .mask_left           // truth on the left image grid
///   scene.render.corners                           // ij, uv, xyz (left frame), px/visible per
///   view scene.render.mesh_in_left                      // the true surface, left camera frame
///
/// The sheet is a developable (isometric) surface, so grid distances along the cloth stay
/// exactly the printed pitch: a generalised cylinder about the vertical axis whose cross-section
/// has tangent angle θ(s) = −s/R + α sin(2π s/λ) (s = u − width/2, arc length), i.e. a gentle
/// bend of radius R (convex towards the cameras for R > 0) plus optional soft folds, then
/// rotated about its centre by yaw (vertical axis) and pitch (horizontal axis).
#include "core/cloth_mesh.h"
#include "datasets/pattern.h"
#include "datasets/render.h"
#include "datasets/rig.h"

namespace drapelab::datasets {

struct TestSceneOptions {
  double cloth_width_m = 0.42;      ///< rest width (u), m
  double cloth_height_m = 0.50;     ///< rest height (v), m
  double spacing_m = 0.005;         ///< mesh spacing, m
  double bend_radius_m = 0.8;       ///< R, m; 0 = no bend (flat unless folds are set)
  double fold_angle_deg = 0.0;      ///< α, amplitude of the tangent angle of the folds, degrees
  double fold_wavelength_m = 0.12;  ///< λ, m
  double yaw_deg = 0.0;             ///< rotation about the vertical (world y) axis, degrees
  double pitch_deg = 0.0;           ///< rotation about the horizontal (world x) axis, degrees
  /// Where the sheet's centre sits in the world (the default rig looks at it from 1 m), m.
  Vector3d center_m = Vector3d(0.21, 0.25, 0.0);
  Pattern pattern;  ///< default: the 21×25 tea towel at 20 mm
  RigOptions rig;   ///< default: 1024×768, 12 cm baseline, 1 m from the sheet
  RenderOptions render;

  /// Throws InputError naming the field unless sizes are positive and angles finite.
  void Validate(const std::string& what = "test scene") const;
};

struct TestStereoScene {
  StereoRender render;  ///< images and truth
  StereoRig rig;        ///< the cameras (left_from_world maps mesh_world into the left frame)
  Pattern pattern;
  ClothMesh mesh_world;  ///< the sheet in the world frame, m
};

/// The analytic sheet alone (world frame, metres; uv = rest coordinates).
ClothMesh MakeTestSheet(const TestSceneOptions& options);

/// Renders the analytic sheet (MakeTestSheet) with RenderStereo. Takes ≈ 1 s at 1024×768.
TestStereoScene MakeTestStereoScene(const TestSceneOptions& options = TestSceneOptions());

}  // namespace drapelab::datasets
