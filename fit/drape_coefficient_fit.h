#pragma once
/// The bending rigidity a Cusick drape coefficient implies: the factor by which a drape tester
/// scene's bending rigidities (bend_u, bend_v, scaled together) must be multiplied for its static
/// drape to have a given DC (sim::CusickDrapeCoefficient), and the factors of the two ends of the
/// DC's interval (a measured DC's, measure/drape_shadow.h). DC rises with the bending rigidity
/// (0.293 / 0.561 / 0.869 for 5e-6 / 2e-5 / 8e-5 N·m on the bundled experiment), but not
/// smoothly: the static drape from the flat placement settles into one of several equilibria
/// whose folds differ, and a change of the rigidity by 0.05 % can move DC by 0.016 (measured on
/// the bundled experiment near 1.7 × its rigidity). So each target is bracketed by factors of 4,
/// the bracket sampled evenly in log(factor), and the target read off the least-squares trend
/// through the samples (quadratic in log(factor)); the samples' scatter about it is reported, and
/// widens the interval. The other parameters (shear, stretch, density) stay the scene's: a DC
/// alone determines one parameter.
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "sim/scene.h"

namespace drapelab::fit {

struct BendingFromDcOptions {
  double min_factor = 1e-3;  ///< the search's bounds on the factor (of the scene's rigidities)
  double max_factor = 1e3;
  int samples_per_bracket = 7;  ///< static solves across a bracket, its two ends included
  int max_solves = 60;          ///< static solves in all (shared by the three targets)
  /// Called after every static solve: its number (from 1), the factor and the DC it gave.
  std::function<void(int, double, double)> progress;
  /// Throws InputError naming the field unless 0 < min_factor < 1 < max_factor,
  /// samples_per_bracket in [3, 50] and max_solves ≥ 1.
  void Check() const;
};

struct BendingFromDc {
  double factor = 1;                    ///< multiplies the scene's bend_u and bend_v
  double bend_u_Nm = 0, bend_v_Nm = 0;  ///< the scene's rigidities times factor, N·m
  /// The factors of the DC interval's two ends, each widened by 2 × dc_scatter.
  double factor_lower = 1, factor_upper = 1;
  bool lower_at_bound = false, upper_at_bound = false;  ///< an end beyond the search's bounds
  double dc_scatter = 0;    ///< RMS of the sampled DCs about their trend near the estimate
  double trend_slope = 0;   ///< d DC / d log(factor) of the trend at the estimate
  double dc_at_factor = 0;  ///< the simulated DC at `factor` (one drape: the trend ± scatter)
  int nodes_at_factor = 0;  ///< and its nodes
  int solves = 0;           ///< static solves made
  std::vector<std::pair<double, double>> samples;  ///< every (factor, DC) solved, by factor
};

/// `scene` must hold exactly one disk obstacle; dc_lower ≤ dc ≤ dc_upper, all in (−1, 1]
/// (a DC at or above 1 has no finite rigidity: lower_at_bound / upper_at_bound say where the
/// search stopped). Throws InputError for a scene without one disk or a bad interval, and
/// FailureError when a static solve does not converge (with 5 × the scene's iterations) or the
/// solves run out before the point estimate is found.
BendingFromDc FitBendingToDrapeCoefficient(const sim::Scene& scene, double dc, double dc_lower,
                                           double dc_upper,
                                           const BendingFromDcOptions& options = {});

}  // namespace drapelab::fit
