#include "sim/elastica.h"

#include <cmath>

#include "core/error.h"

namespace drapelab::sim {
namespace {

/// Integrates y = (θ, θ', x, z) from σ = 0 to 1 with θ'(0) = p; returns the final state.
Eigen::Vector4d Shoot(double lambda, double p, int n) {
  auto f = [lambda](double sigma, const Eigen::Vector4d& y) {
    return Eigen::Vector4d(y[1], -lambda * (1.0 - sigma) * std::cos(y[0]), std::cos(y[0]),
                           std::sin(y[0]));
  };
  Eigen::Vector4d y(0.0, p, 0.0, 0.0);
  const double h = 1.0 / n;
  for (int k = 0; k < n; ++k) {
    const double s = k * h;
    const Eigen::Vector4d k1 = f(s, y), k2 = f(s + h / 2, y + h / 2 * k1),
                          k3 = f(s + h / 2, y + h / 2 * k2), k4 = f(s + h, y + h * k3);
    y += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
  }
  return y;
}

}  // namespace

ElasticaSolution SolveCantileverElastica(double lambda, int num_steps) {
  DRAPELAB_CHECK_INPUT(std::isfinite(lambda) && lambda >= 0,
                       "elastica: lambda must be ≥ 0, got " << lambda);
  DRAPELAB_CHECK_INPUT(num_steps >= 10, "elastica: num_steps must be ≥ 10");
  // θ'(1) = p − λ ∫(1−σ) cos θ is increasing in p on the physical branch; bracket [0, λ/2].
  double lo = 0.0, hi = std::max(lambda / 2, 1e-12);
  for (int it = 0; it < 200 && hi - lo > 1e-15 * std::max(1.0, hi); ++it) {
    const double mid = 0.5 * (lo + hi);
    (Shoot(lambda, mid, num_steps)[1] > 0 ? hi : lo) = mid;
  }
  ElasticaSolution s;
  s.lambda = lambda;
  s.slope_at_clamp = 0.5 * (lo + hi);
  const Eigen::Vector4d y = Shoot(lambda, s.slope_at_clamp, num_steps);
  s.tip_angle_rad = y[0];
  s.tip = Vector2d(y[2], y[3]);
  s.chord_angle_rad = std::atan2(y[3], y[2]);
  return s;
}

}  // namespace drapelab::sim
