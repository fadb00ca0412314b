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
  int samples_per_bracket = 7;  ///< factors solved across a bracket, its two ends included
  int max_solves = 60;          ///< factors solved in all (shared by the three targets)
  /// Static drapes per factor: the scene's own start, then placement.imperfection_seed + 1, + 2,
  /// … (so the scene must start imperfect, placement.imperfection_m > 0, for more than one). A
  /// factor's DC is their mean, as a test reports the mean of its specimens (ISO 9073-9: three).
  /// Each drape settles into its own folds (the simulated DCs of one rigidity scatter by about
  /// 0.016 on the bundled experiment), so the trend then runs through means.
  int specimens = 1;
  /// Called after every static drape: its number (from 1), the factor and the DC it gave.
  std::function<void(int, double, double)> progress;
  /// Throws InputError naming the field unless 0 < min_factor < 1 < max_factor,
  /// samples_per_bracket in [3, 50], max_solves ≥ 1 and specimens in [1, 20].
  void Check() const;
};

struct BendingFromDc {
  double factor = 1;                    ///< multiplies the scene's bend_u and bend_v
  double bend_u_Nm = 0, bend_v_Nm = 0;  ///< the scene's rigidities times factor, N·m
  /// The factors of the DC interval's two ends, each widened by 2 × dc_scatter.
  double factor_lower = 1, factor_upper = 1;
  bool lower_at_bound = false, upper_at_bound = false;  ///< an end beyond the search's bounds
  /// RMS of the sampled DCs (each the mean of `specimens` drapes) about their trend near the
  /// estimate.
  double dc_scatter = 0;
  /// With more than one specimen: the SD of one drape's DC about its factor's mean, pooled over
  /// every factor solved (n − 1 degrees of freedom per factor); 0 with one.
  double dc_specimen_sd = 0;
  double trend_slope = 0;   ///< d DC / d log(factor) of the trend at the estimate
  double dc_at_factor = 0;  ///< the simulated DC at `factor` (the specimens' mean)
  int nodes_at_factor = 0;  ///< the nodes most of its specimens have (the first's on a tie)
  /// Every specimen at `factor`: its DC and nodes, in the order of their seeds.
  std::vector<std::pair<double, int>> specimens_at_factor;
  int solves = 0;     ///< factors solved
  int drapes = 0;     ///< static drapes made (solves × specimens)
  int specimens = 1;  ///< drapes per factor (BendingFromDcOptions::specimens)
  std::vector<std::pair<double, double>> samples;  ///< every (factor, DC) solved, by factor
};

/// `scene` must hold exactly one disk obstacle; dc_lower ≤ dc ≤ dc_upper, all in (−1, 1]
/// (a DC at or above 1 has no finite rigidity: lower_at_bound / upper_at_bound say where the
/// search stopped). The interval's ends are widened by 2 × √(dc_scatter² + dc_specimen_sd²): a
/// measured specimen's DC differs from its material's mean by a specimen's scatter. Throws
/// InputError for a scene without one disk, a bad interval or specimens > 1 from a flat start, and
/// FailureError when a static solve does not converge (with 5 × the scene's iterations) or the
/// solves run out before the point estimate is found.
BendingFromDc FitBendingToDrapeCoefficient(const sim::Scene& scene, double dc, double dc_lower,
                                           double dc_upper,
                                           const BendingFromDcOptions& options = {});

}  // namespace drapelab::fit
