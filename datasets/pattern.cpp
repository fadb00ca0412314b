#include "datasets/pattern.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace drapelab::datasets {

namespace {

/// Average over [x−h, x+h] of the indicator of [a, b].
inline double IntervalCoverage(double x, double h, double a, double b) {
  const double overlap = std::min(x + h, b) - std::max(x - h, a);
  return overlap > 0 ? overlap / (2 * h) : 0.0;
}

/// Average over [x−h, x+h] of the indicator of ⋃_k [c0 + k·p − w/2, c0 + k·p + w/2], k ∈ [0, n).
inline double LineSetCoverage(double x, double h, double c0, double p, int n, double w) {
  const double lo = x - h, hi = x + h, half = 0.5 * w;
  const int k_min = std::max(0, static_cast<int>(std::ceil((lo - half - c0) / p)));
  const int k_max = std::min(n - 1, static_cast<int>(std::floor((hi + half - c0) / p)));
  double sum = 0.0;
  for (int k = k_min; k <= k_max; ++k) {
    const double c = c0 + k * p;
    const double overlap = std::min(hi, c + half) - std::max(lo, c - half);
    if (overlap > 0) sum += overlap;
  }
  return sum / (2 * h);
}

/// ∫_a^{clamp(x,a,b)} s(t) dt for the square wave s = +1 on [a + 2kp, a + (2k+1)p), −1 elsewhere.
inline double SquareWaveIntegral(double x, double a, double b, double p) {
  const double t = std::clamp(x, a, b) - a;
  const double r = std::fmod(t, 2 * p);
  return r <= p ? r : 2 * p - r;
}

inline double SquareWaveAverage(double x, double h, double a, double b, double p) {
  return (SquareWaveIntegral(x + h, a, b, p) - SquareWaveIntegral(x - h, a, b, p)) / (2 * h);
}

/// MurmurHash3's finaliser over the lattice point and seed → uniform in [−1, 1].
inline double LatticeValue(int64_t ix, int64_t iy, uint64_t seed) {
  uint64_t h = seed * 0x9E3779B97F4A7C15ull;
  h ^= static_cast<uint64_t>(ix) * 0xC2B2AE3D27D4EB4Full;
  h = (h ^ (h >> 31)) * 0x94D049BB133111EBull;
  h ^= static_cast<uint64_t>(iy) * 0x165667B19E3779F9ull;
  h ^= h >> 33;
  h *= 0xFF51AFD7ED558CCDull;
  h ^= h >> 33;
  h *= 0xC4CEB9FE1A85EC53ull;
  h ^= h >> 33;
  return static_cast<double>(h >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

inline double Smooth(double t) {
  return t * t * (3 - 2 * t);
}

/// Value noise with smoothstep interpolation, in [−1, 1]; x, y in cells.
inline double ValueNoise(double x, double y, uint64_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
  const double tx = Smooth(x - fx), ty = Smooth(y - fy);
  const double v00 = LatticeValue(ix, iy, seed), v10 = LatticeValue(ix + 1, iy, seed);
  const double v01 = LatticeValue(ix, iy + 1, seed), v11 = LatticeValue(ix + 1, iy + 1, seed);
  const double a = v00 + (v10 - v00) * tx, b = v01 + (v11 - v01) * tx;
  return a + (b - a) * ty;
}

bool IsColor(const Vector3d& c) {
  return c.allFinite() && c.minCoeff() >= 0 && c.maxCoeff() <= 1;
}

}  // namespace

std::string_view ToString(PatternType type) {
  return type == PatternType::kTeaTowel ? "tea_towel" : "checkerboard";
}

PatternType PatternTypeFromString(std::string_view name, const std::string& what) {
  if (name == "tea_towel") return PatternType::kTeaTowel;
  if (name == "checkerboard") return PatternType::kCheckerboard;
  throw InputError(what + ": unknown pattern type '" + std::string(name) +
                   "' (expected \"tea_towel\" or \"checkerboard\")");
}

GridSpec Pattern::DefaultGrid() {
  GridSpec g;
  g.num_u = 21;
  g.num_v = 25;
  g.pitch_u_m = g.pitch_v_m = 0.02;
  g.origin_uv_m = Vector2d(0.01, 0.01);
  return g;
}

Vector3d Pattern::Albedo(double u, double v, double h) const {
  h = std::max(h, 1e-7);
  const GridSpec& g = grid;
  const double u0 = g.origin_uv_m.x(), v0 = g.origin_uv_m.y();
  const double pu = g.pitch_u_m, pv = g.pitch_v_m;
  const double u_last = u0 + (g.num_u - 1) * pu, v_last = v0 + (g.num_v - 1) * pv;
  if (type == PatternType::kCheckerboard) {
    const double a_u = u0 - pu, b_u = u_last + pu, a_v = v0 - pv, b_v = v_last + pv;
    const double in = IntervalCoverage(u, h, a_u, b_u) * IntervalCoverage(v, h, a_v, b_v);
    const double s = SquareWaveAverage(u, h, a_u, b_u, pu) * SquareWaveAverage(v, h, a_v, b_v, pv);
    const double dark = std::clamp(0.5 * (in + s), 0.0, 1.0);
    return cloth_bgr + dark * (dark_bgr - cloth_bgr);
  }
  // Tea towel. Blue lines: constant-u lines spanning the grid frame in v, and vice versa. For a
  // box footprint the union's coverage is Lu·Fv + Lv·Fu − Lu·Lv exactly (Lu ⊂ Fu, Lv ⊂ Fv).
  const double w = line_width_m, half = 0.5 * w;
  const double fu = IntervalCoverage(u, h, u0 - half, u_last + half);
  const double fv = IntervalCoverage(v, h, v0 - half, v_last + half);
  double blue = 0.0;
  if (fu > 0 && fv > 0) {
    const double lu = LineSetCoverage(u, h, u0, pu, g.num_u, w);
    const double lv = LineSetCoverage(v, h, v0, pv, g.num_v, w);
    blue = lu * fv + lv * fu - lu * lv;
  }
  double stripe = 0.0;
  const double across = stripe_direction == 'u' ? v : u;
  for (const Stripe& s : stripes) {
    stripe +=
        IntervalCoverage(across, h, s.center_m - 0.5 * s.width_m, s.center_m + 0.5 * s.width_m);
  }
  stripe = std::min(stripe, 1.0);
  blue = 1.0 - (1.0 - std::clamp(blue, 0.0, 1.0)) * (1.0 - stripe);
  double yellow = 0.0;
  if (yellow_grid && fu > 0 && fv > 0) {
    const double wy = yellow_line_width_m;
    const double yu = LineSetCoverage(u, h, u0 + 0.5 * pu, pu, g.num_u - 1, wy);
    const double yv = LineSetCoverage(v, h, v0 + 0.5 * pv, pv, g.num_v - 1, wy);
    yellow = std::clamp(yu * fv + yv * fu - yu * yv, 0.0, 1.0) * (1.0 - blue);
  }
  return cloth_bgr + yellow * (yellow_bgr - cloth_bgr) + blue * (line_bgr - cloth_bgr);
}

double Pattern::FluffFactor(double u, double v, double h) const {
  h = std::max(h, 1e-7);
  if (fluff.amplitude == 0) return 1.0;
  double sum = 0.0, weight_sum = 0.0, weight = 1.0, cell = fluff.cell_m;
  for (int o = 0; o < fluff.octaves; ++o) {
    // Fade octaves whose cells approach the footprint: full at cell ≥ 3h, none at cell ≤ h.
    const double fade = std::clamp(cell / (2 * h) - 0.5, 0.0, 1.0);
    if (fade > 0) sum += weight * fade * ValueNoise(u / cell, v / cell, fluff.seed * 131 + o);
    weight_sum += weight;
    weight *= 0.6;
    cell *= 0.5;
  }
  return 1.0 + fluff.amplitude * sum / weight_sum;
}

double PatternSampler::Fluff(double u, double v, double h) {
  const FluffOptions& fluff = pattern_.fluff;
  if (fluff.amplitude == 0) return 1.0;
  double sum = 0.0, weight_sum = 0.0, weight = 1.0, cell = fluff.cell_m;
  for (int o = 0; o < fluff.octaves; ++o) {
    const double fade = std::clamp(cell / (2 * h) - 0.5, 0.0, 1.0);
    if (fade > 0) {
      const uint64_t seed = fluff.seed * 131 + o;
      const double x = u / cell, y = v / cell;
      const double fx = std::floor(x), fy = std::floor(y);
      const auto ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
      CellCache& c = cache_[o];
      if (c.ix != ix || c.iy != iy) {
        c.ix = ix;
        c.iy = iy;
        c.v00 = LatticeValue(ix, iy, seed);
        c.v10 = LatticeValue(ix + 1, iy, seed);
        c.v01 = LatticeValue(ix, iy + 1, seed);
        c.v11 = LatticeValue(ix + 1, iy + 1, seed);
      }
      const double tx = Smooth(x - fx), ty = Smooth(y - fy);
      const double a = c.v00 + (c.v10 - c.v00) * tx, b = c.v01 + (c.v11 - c.v01) * tx;
      sum += weight * fade * (a + (b - a) * ty);
    }
    weight_sum += weight;
    weight *= 0.6;
    cell *= 0.5;
  }
  return 1.0 + fluff.amplitude * sum / weight_sum;
}

Vector3d PatternSampler::Color(double u, double v, double h_albedo, double h_fluff) {
  return pattern_.Albedo(u, v, std::max(h_albedo, 1e-7)) * Fluff(u, v, std::max(h_fluff, 1e-7));
}

void Pattern::Validate(const std::string& what) const {
  grid.Validate(what + ".grid");
  const long long intersections = static_cast<long long>(grid.num_u) * grid.num_v;
  DRAPELAB_CHECK_INPUT(intersections <= kMaxPatternIntersections,
                       what << ".grid: " << grid.num_u << " × " << grid.num_v << " = "
                            << intersections << " intersections, more than "
                            << kMaxPatternIntersections);
  DRAPELAB_CHECK_INPUT(grid.origin_uv_m.allFinite(), what << ": grid origin must be finite");
  const double pitch = std::min(grid.pitch_u_m, grid.pitch_v_m);
  DRAPELAB_CHECK_INPUT(std::isfinite(line_width_m) && line_width_m > 0 && line_width_m < pitch,
                       what << ": line_width_m must be in (0, pitch), got " << line_width_m);
  DRAPELAB_CHECK_INPUT(
      std::isfinite(yellow_line_width_m) && yellow_line_width_m > 0 && yellow_line_width_m < pitch,
      what << ": yellow_line_width_m must be in (0, pitch), got " << yellow_line_width_m);
  DRAPELAB_CHECK_INPUT(
      IsColor(cloth_bgr) && IsColor(line_bgr) && IsColor(yellow_bgr) && IsColor(dark_bgr),
      what << ": colours must be BGR triples in [0, 1]");
  DRAPELAB_CHECK_INPUT(stripe_direction == 'u' || stripe_direction == 'v',
                       what << ": stripe_direction must be \"u\" or \"v\"");
  for (size_t k = 0; k < stripes.size(); ++k) {
    DRAPELAB_CHECK_INPUT(std::isfinite(stripes[k].center_m) && std::isfinite(stripes[k].width_m) &&
                             stripes[k].width_m > 0,
                         what << ": stripe " << k << " needs a finite centre and positive width");
  }
  DRAPELAB_CHECK_INPUT(
      std::isfinite(fluff.amplitude) && fluff.amplitude >= 0 && fluff.amplitude < 1,
      what << ": fluff_amplitude must be in [0, 1), got " << fluff.amplitude);
  DRAPELAB_CHECK_INPUT(std::isfinite(fluff.cell_m) && fluff.cell_m > 0,
                       what << ": fluff_cell_m must be positive, got " << fluff.cell_m);
  DRAPELAB_CHECK_INPUT(fluff.octaves >= 1 && fluff.octaves <= 8,
                       what << ": fluff_octaves must be in [1, 8], got " << fluff.octaves);
}

Pattern MakeTeaTowel(double cloth_width_m, double cloth_height_m, int num_u, int num_v,
                     double pitch_m, double line_width_m) {
  Pattern p;
  p.type = PatternType::kTeaTowel;
  p.grid.num_u = num_u;
  p.grid.num_v = num_v;
  p.grid.pitch_u_m = p.grid.pitch_v_m = pitch_m;
  p.grid.Validate("tea towel grid");
  const double margin_u = 0.5 * (cloth_width_m - (num_u - 1) * pitch_m);
  const double margin_v = 0.5 * (cloth_height_m - (num_v - 1) * pitch_m);
  DRAPELAB_CHECK_INPUT(margin_u >= 0.5 * line_width_m && margin_v >= 0.5 * line_width_m,
                       "tea towel: a " << num_u << "×" << num_v << " grid at " << pitch_m
                                       << " m does not fit on a " << cloth_width_m << " × "
                                       << cloth_height_m << " m cloth");
  p.grid.origin_uv_m = Vector2d(margin_u, margin_v);
  p.line_width_m = line_width_m;
  p.stripes.clear();
  const double free_v = margin_v - 0.5 * line_width_m;  // white margin outside the frame
  if (free_v >= 0.004) {
    const double width = 0.6 * free_v;
    p.stripes.push_back({0.4 * free_v, width});
    p.stripes.push_back({cloth_height_m - 0.4 * free_v, width});
  }
  p.Validate("tea towel");
  return p;
}

Pattern MakeCheckerboard(double cloth_width_m, double cloth_height_m, int num_u, int num_v,
                         double pitch_m) {
  Pattern p = MakeTeaTowel(cloth_width_m, cloth_height_m, num_u, num_v, pitch_m,
                           std::min(0.002, 0.5 * pitch_m));
  p.type = PatternType::kCheckerboard;
  p.stripes.clear();
  p.yellow_grid = false;
  return p;
}

}  // namespace drapelab::datasets
