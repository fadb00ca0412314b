#include "datasets/test_scene.h"

#include <cmath>
#include <vector>

#include <Eigen/Geometry>

#include "core/error.h"
#include "core/units.h"

namespace drapelab::datasets {

void TestSceneOptions::Validate(const std::string& what) const {
  DRAPELAB_CHECK_INPUT(std::isfinite(cloth_width_m) && std::isfinite(cloth_height_m) &&
                           cloth_width_m > 0 && cloth_height_m > 0,
                       what << ": cloth size must be positive");
  DRAPELAB_CHECK_INPUT(std::isfinite(spacing_m) && spacing_m > 0 && spacing_m < cloth_width_m,
                       what << ": spacing_m must be positive and below the cloth width");
  DRAPELAB_CHECK_INPUT(
      std::isfinite(bend_radius_m) && std::isfinite(fold_angle_deg) &&
          std::isfinite(fold_wavelength_m) && fold_wavelength_m > 0 && std::isfinite(yaw_deg) &&
          std::isfinite(pitch_deg) && center_m.allFinite(),
      what << ": bend, fold and rotation parameters must be finite (wavelength > 0)");
}

ClothMesh MakeTestSheet(const TestSceneOptions& o) {
  o.Validate();
  ClothMesh mesh = ClothMesh::FromRectangle(o.cloth_width_m, o.cloth_height_m, o.spacing_m);
  // Cross-section by arc length: x(s) = ∫cos θ, z(s) = ∫sin θ (trapezoid rule, 0.05 mm steps).
  const double half = 0.5 * o.cloth_width_m, ds = 5e-5;
  const int steps = static_cast<int>(std::ceil(half / ds));
  const double alpha = units::DegreesToRadians(o.fold_angle_deg);
  auto theta = [&](double s) {
    double t = alpha * std::sin(2 * M_PI * s / o.fold_wavelength_m);
    if (o.bend_radius_m != 0) t -= s / o.bend_radius_m;
    return t;
  };
  // Tables for s ≥ 0 and s ≤ 0, from the centre outwards.
  std::vector<double> xp(steps + 1, 0.0), zp(steps + 1, 0.0), xn(steps + 1, 0.0),
      zn(steps + 1, 0.0);
  for (int k = 1; k <= steps; ++k) {
    const double s0 = (k - 1) * ds, s1 = k * ds;
    xp[k] = xp[k - 1] + 0.5 * ds * (std::cos(theta(s0)) + std::cos(theta(s1)));
    zp[k] = zp[k - 1] + 0.5 * ds * (std::sin(theta(s0)) + std::sin(theta(s1)));
    xn[k] = xn[k - 1] - 0.5 * ds * (std::cos(theta(-s0)) + std::cos(theta(-s1)));
    zn[k] = zn[k - 1] - 0.5 * ds * (std::sin(theta(-s0)) + std::sin(theta(-s1)));
  }
  auto lookup = [&](double s, double* x, double* z) {
    const std::vector<double>& X = s >= 0 ? xp : xn;
    const std::vector<double>& Z = s >= 0 ? zp : zn;
    const double g = std::min(std::abs(s) / ds, static_cast<double>(steps) - 1e-9);
    const int k = static_cast<int>(g);
    const double t = g - k;
    *x = X[k] + t * (X[k + 1] - X[k]);
    *z = Z[k] + t * (Z[k + 1] - Z[k]);
  };
  const Matrix3d R = (Eigen::AngleAxisd(units::DegreesToRadians(o.yaw_deg), Vector3d::UnitY()) *
                      Eigen::AngleAxisd(units::DegreesToRadians(o.pitch_deg), Vector3d::UnitX()))
                         .toRotationMatrix();
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    double x, z;
    lookup(mesh.uv(i, 0) - half, &x, &z);
    const Vector3d local(x, mesh.uv(i, 1) - 0.5 * o.cloth_height_m, z);
    mesh.xyz.row(i) = (R * local + o.center_m).transpose();
  }
  return mesh;
}

TestStereoScene MakeTestStereoScene(const TestSceneOptions& options) {
  TestStereoScene scene;
  scene.mesh_world = MakeTestSheet(options);
  scene.rig = MakeStereoRig(options.rig);
  scene.pattern = options.pattern;
  scene.render = RenderStereo(scene.mesh_world, scene.pattern, scene.rig, options.render);
  return scene;
}

}  // namespace drapelab::datasets
