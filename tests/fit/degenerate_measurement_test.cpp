// Measured meshes that are no surface (every xyz zero, one position repeated, all on one line)
// are refused by name before the fit, and a singular drape's non-finite Jacobian never reaches
// Ceres' linear algebra or the covariance (before: Ceres reported a NaN Jacobian, then the fit
// crashed in the eigensolver of the covariance, exit 139).
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "core/error.h"
#include "fit/drape_model.h"
#include "fit/material_fit.h"
#include "fit/residuals.h"
#include "fit_testing.h"

namespace drapelab::fit {
namespace {

using namespace testing_helpers;

/// The bundled cantilever measured on its 30×5 grid at 5 mm, without noise.
FitExperiment Cantilever() {
  const sim::Scene scene = Template("cantilever");
  return MakeExperiment(scene, scene.material, scene.material, Grid(30, 5, 0.005), Clean(),
                        "bad.h5");
}

std::string FitError(const FitExperiment& ex) {
  FitOptions options;
  options.parameters = {MaterialParameter::kBendU};
  try {
    FitMaterial({ex}, options);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(DegenerateMeasurement, EveryXyzZeroIsRefusedNamingTheFile) {
  FitExperiment ex = Cantilever();
  ex.measured.xyz.setZero();
  const std::string error = FitError(ex);
  EXPECT_NE(error.find("bad.h5"), std::string::npos) << error;
  EXPECT_NE(error.find("at one point"), std::string::npos) << error;
}

TEST(DegenerateMeasurement, OnePositionRepeatedIsRefused) {
  FitExperiment ex = Cantilever();
  ex.measured.xyz.rowwise() = Eigen::RowVector3d(0.1, -0.2, 0.3);
  const std::string error = FitError(ex);
  EXPECT_NE(error.find("bad.h5"), std::string::npos) << error;
  EXPECT_NE(error.find("at one point"), std::string::npos) << error;
}

TEST(DegenerateMeasurement, PointsOnOneLineAreRefused) {
  FitExperiment ex = Cantilever();
  // x = u, y = z = 0: the audit's xyz_line.h5; and the same line tilted, with 0.1 µm of noise.
  for (int v = 0; v < ex.measured.num_vertices(); ++v)
    ex.measured.xyz.row(v) << ex.measured.uv(v, 0), 0.0, 0.0;
  std::string error = FitError(ex);
  EXPECT_NE(error.find("bad.h5"), std::string::npos) << error;
  EXPECT_NE(error.find("on one line"), std::string::npos) << error;
  const Vector3d direction = Vector3d(1, 2, -2) / 3;
  for (int v = 0; v < ex.measured.num_vertices(); ++v)
    ex.measured.xyz.row(v) =
        (ex.measured.uv(v, 0) * direction + 1e-7 * Vector3d(std::sin(v), std::cos(3.0 * v), 0.0))
            .transpose();
  error = FitError(ex);
  EXPECT_NE(error.find("on one line"), std::string::npos) << error;
}

TEST(DegenerateMeasurement, ARealDrapeAndAFlatSheetPass) {
  const FitExperiment ex = Cantilever();
  EXPECT_NO_THROW(CheckMeasuredSpread(ex.measured, "drape"));
  ClothMesh flat = ex.measured;  // the flat rest sheet, in a plane: a surface, not degenerate
  for (int v = 0; v < flat.num_vertices(); ++v) flat.xyz.row(v) << flat.uv(v, 0), flat.uv(v, 1), 0;
  EXPECT_NO_THROW(CheckMeasuredSpread(flat, "flat"));
  ClothMesh none = ex.measured;  // no valid vertex: left to the model's own message
  none.valid.setZero();
  EXPECT_NO_THROW(CheckMeasuredSpread(none, "none"));
  ClothMesh two = none;  // two valid vertices are a line at best
  two.valid[0] = two.valid[40] = 1;
  EXPECT_THROW(CheckMeasuredSpread(two, "two"), InputError);
}

TEST(DegenerateMeasurement, ANonFiniteJacobianIsRefusedNotPassedOn) {
  // The drape started from an all-zero measurement collapses; its derivatives are NaN. The
  // evaluator must report the point as not evaluable (Ceres then stops or shrinks its step)
  // instead of handing NaN to Ceres and to the covariance.
  FitExperiment ex = Cantilever();
  ex.measured.xyz.setZero();
  std::vector<DrapeModel> models;
  models.emplace_back(ex);
  const std::vector<MaterialParameter> parameters = {MaterialParameter::kBendU};
  ResidualEvaluator evaluator(&models, parameters, ex.scene.material, false);
  const double log_bend = std::log(ex.scene.material.bend_u_Nm);
  const bool ok = evaluator.Ensure(0, &log_bend, nullptr, true);
  if (ok) {
    EXPECT_TRUE(evaluator.residuals(0).allFinite());
    EXPECT_TRUE(evaluator.jacobian(0).allFinite()) << "Ensure returned a non-finite Jacobian";
  }
  // This start is singular (measured: NaN derivatives, finite residuals): refused as such.
  EXPECT_FALSE(ok);
  EXPECT_EQ(evaluator.num_nonfinite_evaluations(), 1);
  EXPECT_EQ(evaluator.num_failed_solves(), 0);
}

}  // namespace
}  // namespace drapelab::fit
