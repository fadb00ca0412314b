#pragma once
/// Reference solution of the large-deflection cantilever under its own weight (Peirce 1930;
/// the ASTM D1388 / FAST bending-length test): an inextensible strip of length L, flexural
/// rigidity B (N·m per unit width) and areal weight ρg, clamped horizontally at s = 0:
///   B θ''(s) + ρ g (L − s) cos θ(s) = 0,  θ(0) = 0,  θ'(L) = 0,
/// θ the downward slope angle. In σ = s/L with λ = ρ g L³ / B: θ'' = −λ (1 − σ) cos θ.
/// Solved by shooting on θ'(0) (bisection, RK4 with `num_steps` steps).
#include "core/types.h"

namespace drapelab::sim {

struct ElasticaSolution {
  double lambda = 0.0;              ///< ρ g L³ / B
  double slope_at_clamp = 0.0;      ///< θ'(0) · L (dimensionless)
  double tip_angle_rad = 0.0;       ///< θ(L)
  Vector2d tip = Vector2d::Zero();  ///< (horizontal, downward) tip position / L
  double chord_angle_rad =
      0.0;  ///< atan(tip.y / tip.x), the angle of the clamp–tip chord below horizontal
};

/// Throws InputError unless lambda ≥ 0 and num_steps ≥ 10.
ElasticaSolution SolveCantileverElastica(double lambda, int num_steps = 4000);

}  // namespace drapelab::sim
