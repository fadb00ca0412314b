#include "fit/drape_coefficient_fit.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>
#include <vector>

#include <Eigen/Dense>

#include "core/error.h"
#include "sim/drape_coefficient.h"
#include "sim/static_solver.h"

namespace drapelab::fit {

void BendingFromDcOptions::Check() const {
  DRAPELAB_CHECK_INPUT(
      min_factor > 0 && min_factor < 1 && max_factor > 1 && std::isfinite(max_factor),
      "bending from DC: the factor's bounds must satisfy 0 < min_factor < 1 < "
      "max_factor, got "
          << min_factor << " and " << max_factor);
  DRAPELAB_CHECK_INPUT(max_solves >= 1, "bending from DC: max_solves must be at least 1");
  DRAPELAB_CHECK_INPUT(
      samples_per_bracket >= 3 && samples_per_bracket <= 50,
      "bending from DC: samples_per_bracket must be in [3, 50], got " << samples_per_bracket);
  DRAPELAB_CHECK_INPUT(specimens >= 1 && specimens <= 20,
                       "bending from DC: specimens must be in [1, 20], got " << specimens);
}

namespace {

// Mean DC of the scene's static drapes (options.specimens of them, consecutive imperfection
// seeds) with its bending rigidities times a factor, each factor solved once.
class DcOfFactor {
 public:
  struct Sample {
    double mean = 0;
    std::vector<std::pair<double, int>> specimens;  // DC and nodes per drape
  };
  DcOfFactor(const sim::Scene& scene, const sim::Obstacle& disk,
             const BendingFromDcOptions& options)
      : scene_(scene), disk_(disk), options_(options) {}

  double operator()(double factor) {
    const auto it = cache_.find(factor);
    if (it != cache_.end()) return it->second.mean;
    if (solves_ >= options_.max_solves) {
      std::ostringstream s;
      s << "bending from DC: " << solves_ << " factors solved (max_solves) were not enough";
      throw FailureError(s.str());
    }
    Sample sample;
    for (int k = 0; k < options_.specimens; ++k) {
      sim::Scene s = scene_;
      s.material.bend_u_Nm *= factor;
      s.material.bend_v_Nm *= factor;
      s.placement.imperfection_seed = scene_.placement.imperfection_seed + k;
      sim::DrapeResult r = sim::SolveDrape(s);
      if (!r.summary.IsSolutionUsable()) {
        s.solve.max_iterations *= 5;
        r = sim::SolveDrape(s);
      }
      ++drapes_;
      if (!r.summary.IsSolutionUsable()) {
        std::ostringstream m;
        m << "bending from DC: the static drape with bend_u " << s.material.bend_u_Nm
          << " N·m, bend_v " << s.material.bend_v_Nm << " N·m";
        if (options_.specimens > 1)
          m << " (imperfection seed " << s.placement.imperfection_seed << ")";
        m << " did not converge: " << r.summary.BriefReport();
        throw FailureError(m.str());
      }
      const sim::DrapeCoefficient dc = sim::CusickDrapeCoefficient(r.mesh, disk_);
      sample.specimens.push_back({dc.coefficient, dc.nodes});
      sample.mean += dc.coefficient / options_.specimens;
      if (options_.progress) options_.progress(drapes_, factor, dc.coefficient);
    }
    ++solves_;
    cache_[factor] = sample;
    return sample.mean;
  }
  const Sample& sample(double factor) const { return cache_.at(factor); }
  int solves() const { return solves_; }
  int drapes() const { return drapes_; }
  const std::map<double, Sample>& cache() const { return cache_; }
  // The SD of one drape's DC about its factor's mean, pooled over the factors; 0 with one
  // specimen.
  double PooledSpecimenSd() const {
    double ss = 0;
    int dof = 0;
    for (const auto& [f, s] : cache_) {
      for (const auto& [dc, nodes] : s.specimens) ss += (dc - s.mean) * (dc - s.mean);
      dof += static_cast<int>(s.specimens.size()) - 1;
    }
    return dof > 0 ? std::sqrt(ss / dof) : 0.0;
  }

 private:
  const sim::Scene& scene_;
  const sim::Obstacle& disk_;
  const BendingFromDcOptions& options_;
  std::map<double, Sample> cache_;
  int solves_ = 0, drapes_ = 0;
};

// [lo, hi] with DC(lo) ≤ target ≤ DC(hi): from the factors solved so far, or grown by factors of
// 4 from the nearest. at_bound when the target lies beyond the search's bounds.
struct Bracket {
  double lo = 1, hi = 1;
  bool at_bound = false;
};

Bracket FindBracket(DcOfFactor& dc, double target, const BendingFromDcOptions& o) {
  if (dc.cache().empty()) dc(1.0);
  for (;;) {
    const auto& c = dc.cache();
    double lo = 0, hi = 0;  // the largest factor below the target, the next above it
    for (const auto& [f, v] : c)
      if (v.mean <= target) lo = f;
    if (lo == 0) {  // every DC so far above the target: a smaller factor
      const double f0 = c.begin()->first;
      if (f0 <= o.min_factor) return {o.min_factor, o.min_factor, true};
      dc(std::max(f0 / 4, o.min_factor));
      continue;
    }
    for (auto it = c.upper_bound(lo); it != c.end(); ++it)
      if (it->second.mean >= target) {
        hi = it->first;
        break;
      }
    if (hi == 0) {  // none above it: a larger factor
      const double f1 = c.rbegin()->first;
      if (f1 >= o.max_factor) return {o.max_factor, o.max_factor, true};
      dc(std::min(f1 * 4, o.max_factor));
      continue;
    }
    return {lo, hi, false};
  }
}

// DC ≈ c0 + c1 x + c2 x² in x = log(factor), by least squares over every sample within [x_lo,
// x_hi] (the quadratic only with at least 5 samples, else a line).
struct Trend {
  double c0 = 0, c1 = 0, c2 = 0;
  double rms = 0;  // the samples' scatter about it (with n − p degrees of freedom)
  int n = 0;
  double operator()(double x) const { return c0 + (c1 + c2 * x) * x; }
  double slope(double x) const { return c1 + 2 * c2 * x; }
};

Trend FitTrend(const DcOfFactor& dc, double x_lo, double x_hi) {
  std::vector<std::pair<double, double>> pts;
  for (const auto& [f, v] : dc.cache()) {
    const double x = std::log(f);
    if (x >= x_lo - 1e-12 && x <= x_hi + 1e-12) pts.push_back({x, v.mean});
  }
  Trend t;
  t.n = static_cast<int>(pts.size());
  const int p = t.n >= 5 ? 3 : 2;
  Eigen::MatrixXd A(t.n, p);
  Eigen::VectorXd y(t.n);
  for (int k = 0; k < t.n; ++k) {
    A(k, 0) = 1;
    A(k, 1) = pts[k].first;
    if (p == 3) A(k, 2) = pts[k].first * pts[k].first;
    y(k) = pts[k].second;
  }
  const Eigen::VectorXd c = A.colPivHouseholderQr().solve(y);
  t.c0 = c(0);
  t.c1 = c(1);
  t.c2 = p == 3 ? c(2) : 0;
  // A quadratic that turns over within the bracket is no trend of a rising DC: a line then.
  if (p == 3 && (t.slope(x_lo) <= 0 || t.slope(x_hi) <= 0)) {
    const Eigen::VectorXd l = A.leftCols(2).colPivHouseholderQr().solve(y);
    t.c0 = l(0);
    t.c1 = l(1);
    t.c2 = 0;
  }
  const int dof = std::max(1, t.n - (t.c2 != 0 ? 3 : 2));
  double s2 = 0;
  for (int k = 0; k < t.n; ++k) s2 += std::pow(y(k) - t(pts[k].first), 2);
  t.rms = std::sqrt(s2 / dof);
  return t;
}

// The factor where the trend through samples spread over the bracket reaches `target`.
struct Root {
  double factor = 1;
  bool at_bound = false;
  Trend trend;
};

Root FindFactor(DcOfFactor& dc, double target, const BendingFromDcOptions& o) {
  const Bracket b = FindBracket(dc, target, o);
  if (b.at_bound) return {b.lo, true, {}};
  // The trend's window: the bracket, at least a factor of 2 wide about its middle (a narrow one
  // between two drapes of different folds would give the scatter's slope, not the trend's).
  double x_lo = std::log(b.lo), x_hi = std::log(b.hi);
  if (x_hi - x_lo < std::log(2.0)) {
    const double mid = 0.5 * (x_lo + x_hi);
    x_lo = std::max(std::log(o.min_factor), mid - 0.5 * std::log(2.0));
    x_hi = std::min(std::log(o.max_factor), mid + 0.5 * std::log(2.0));
  }
  // Samples evenly in log(factor) across the bracket (those already there count).
  for (int k = 1; k + 1 < o.samples_per_bracket; ++k)
    dc(std::exp(x_lo + (x_hi - x_lo) * k / (o.samples_per_bracket - 1)));
  Root r;
  r.trend = FitTrend(dc, x_lo, x_hi);
  // The trend rises across the bracket: bisect it for the target (clamped to the bracket).
  double a = x_lo, c = x_hi;
  if (r.trend(a) >= target) {
    c = a;
  } else if (r.trend(c) <= target) {
    a = c;
  } else {
    for (int it = 0; it < 100 && c - a > 1e-12; ++it) {
      const double m = 0.5 * (a + c);
      (r.trend(m) < target ? a : c) = m;
    }
  }
  r.factor = std::exp(0.5 * (a + c));
  return r;
}

}  // namespace

BendingFromDc FitBendingToDrapeCoefficient(const sim::Scene& scene, double dc, double dc_lower,
                                           double dc_upper, const BendingFromDcOptions& options) {
  options.Check();
  int disks = 0;
  const sim::Obstacle* disk = sim::TesterDisk(scene, &disks);
  DRAPELAB_CHECK_INPUT(disk,
                       "bending from DC: the scene must hold exactly one disk "
                       "obstacle (a drape tester), it has "
                           << disks);
  DRAPELAB_CHECK_INPUT(std::isfinite(dc) && std::isfinite(dc_lower) && std::isfinite(dc_upper) &&
                           dc_lower <= dc && dc <= dc_upper,
                       "bending from DC: expected DC_lower ≤ DC ≤ DC_upper, got "
                           << dc_lower << ", " << dc << ", " << dc_upper);
  DRAPELAB_CHECK_INPUT(dc > -1 && dc < 1,
                       "bending from DC: a DC must lie in (−1, 1) to have a finite bending "
                       "rigidity, got "
                           << dc);
  DRAPELAB_CHECK_INPUT(scene.material.bend_u_Nm > 0 && scene.material.bend_v_Nm > 0,
                       "bending from DC: the scene's bending rigidities must be positive");
  DRAPELAB_CHECK_INPUT(options.specimens == 1 || scene.placement.imperfection_m > 0,
                       "bending from DC: " << options.specimens
                                           << " specimens per rigidity need an imperfect start "
                                              "(placement.imperfection_m > 0): from the flat "
                                              "start every specimen drapes the same");
  DcOfFactor of(scene, *disk, options);
  BendingFromDc out;
  const Root point = FindFactor(of, dc, options);
  if (point.at_bound) {
    std::ostringstream s;
    s << "bending from DC: no bending rigidity between " << options.min_factor << " and "
      << options.max_factor << " times the scene's gives DC " << dc;
    throw FailureError(s.str());
  }
  out.factor = point.factor;
  out.dc_scatter = point.trend.rms;
  out.trend_slope = point.trend.slope(std::log(point.factor));
  // The drapes that factor gives (solved once more: the estimate lies between samples).
  out.dc_at_factor = of(point.factor);
  out.specimens_at_factor = of.sample(point.factor).specimens;
  {
    std::map<int, int> count;
    for (const auto& [dc_k, nodes] : out.specimens_at_factor) ++count[nodes];
    out.nodes_at_factor = out.specimens_at_factor.front().second;
    for (const auto& [dc_k, nodes] : out.specimens_at_factor)
      if (count[nodes] > count[out.nodes_at_factor]) out.nodes_at_factor = nodes;
  }
  // The interval's ends, each widened by twice the drapes' scatter: one bending rigidity gives
  // drapes whose DCs differ (static equilibria with other folds), and the measured specimen is
  // one of them. With one specimen per factor the scatter about the trend holds both the
  // trend's own error and a specimen's; with several, the means' scatter about the trend is the
  // first and the specimens' pooled SD the second.
  out.dc_specimen_sd = of.PooledSpecimenSd();
  const double widen = 2 * std::hypot(out.dc_scatter, out.dc_specimen_sd);
  const Root lower = FindFactor(of, dc_lower - widen, options);
  const Root upper = FindFactor(of, dc_upper + widen, options);
  out.factor_lower = lower.factor;
  out.lower_at_bound = lower.at_bound;
  out.factor_upper = upper.factor;
  out.upper_at_bound = upper.at_bound;
  out.bend_u_Nm = scene.material.bend_u_Nm * out.factor;
  out.bend_v_Nm = scene.material.bend_v_Nm * out.factor;
  out.solves = of.solves();
  out.drapes = of.drapes();
  out.specimens = options.specimens;
  for (const auto& [f, v] : of.cache()) out.samples.push_back({f, v.mean});
  return out;
}

}  // namespace drapelab::fit
