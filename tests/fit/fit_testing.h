#pragma once
// Helpers of the fit tests: experiments made from a scene template with a known material.
#include <string>

#include "core/error.h"
#include "core/grid_spec.h"
#include "fit/drape_model.h"
#include "fit/synthetic_measurement.h"
#include "sim/scene.h"
#include "sim/static_solver.h"
#include "testing/test_utils.h"

namespace drapelab::fit::testing_helpers {

inline sim::Scene Template(const std::string& name) {
  return sim::LoadScene(
      (drapelab::testing::SourceDir() / "datasets" / "experiments" / (name + ".json")).string());
}

/// Simulates `scene` with `truth`, measures it on `grid` with the corruption of `options` (grid
/// taken from the argument), and returns the experiment whose scene holds `initial` instead.
inline FitExperiment MakeExperiment(sim::Scene scene, const Material& truth,
                                    const Material& initial, const GridSpec& grid,
                                    SyntheticMeasurementOptions options, const std::string& name) {
  scene.material = truth;
  const sim::DrapeResult drape = sim::SolveDrape(scene);
  if (!drape.summary.IsSolutionUsable())
    throw FailureError(name + ": truth drape did not converge: " + drape.summary.BriefReport());
  options.grid = grid;
  FitExperiment ex;
  ex.name = name;
  ex.scene = scene;
  ex.scene.material = initial;
  ex.measured = MakeSyntheticMeasurement(drape.mesh, options);
  return ex;
}

inline SyntheticMeasurementOptions Clean() {
  SyntheticMeasurementOptions o;
  o.noise_m = 0.0;
  o.drop_fraction = 0.0;
  o.num_outliers = 0;
  return o;
}

inline SyntheticMeasurementOptions Corrupted(uint64_t seed) {
  SyntheticMeasurementOptions o;  // 1 mm noise, 3 % dropped, 3 outliers of 3 cm
  o.noise_m = 1e-3;
  o.drop_fraction = 0.03;
  o.num_outliers = 3;
  o.outlier_offset_m = 0.03;
  o.seed = seed;
  return o;
}

inline GridSpec Grid(int nu, int nv, double pitch_m) {
  GridSpec g;
  g.num_u = nu;
  g.num_v = nv;
  g.pitch_u_m = g.pitch_v_m = pitch_m;
  return g;
}

}  // namespace drapelab::fit::testing_helpers
