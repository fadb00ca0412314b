#pragma once
/// Printed cloth patterns evaluated procedurally at rest (u,v): the seed report's tea towel
/// (white cloth, a blue grid of lines, a low-contrast yellow grid, thick solid blue stripes) and a
/// checkerboard, plus a fine deterministic "fluff" texture (fibres) that gives stereo matching
/// something to lock on to.
///
/// Colours are linear BGR reflectances in [0, 1] (the renderer's convention, OpenCV channel
/// order). Evaluation is exact and anti-aliased: the pattern is box-filtered analytically over a
/// square footprint [u ± h] × [v ± h] (every pattern element is a union/product of axis-aligned
/// intervals, so the box filter separates into 1-D interval overlaps).
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/grid_spec.h"
#include "core/types.h"

namespace drapelab::datasets {

/// At most this many grid intersections in a Pattern (a 2000 × 2000 grid: 0.25 mm squares on a
/// 0.5 m cloth, far finer than an image resolves). The rendered truth takes about 160 bytes per
/// intersection (measured: a 1000 × 1000 grid peaked 162 MB above a 21 × 25 one), and a scene's
/// [100000, 100000] overflowed num_u·num_v and ran out of memory.
inline constexpr long long kMaxPatternIntersections = 4'000'000;

enum class PatternType { kTeaTowel, kCheckerboard };
/// "tea_towel", "checkerboard".
std::string_view ToString(PatternType type);
/// Parses "tea_towel" / "checkerboard"; throws InputError naming `what` and the valid names.
PatternType PatternTypeFromString(std::string_view name, const std::string& what = "pattern.type");

/// A solid band of the tea towel, running the full length of the cloth along `direction`.
struct Stripe {
  double center_m = 0.0;   ///< centre of the band across the stripe direction (v for "u"), m
  double width_m = 0.006;  ///< full width of the band, m
};

/// Fine multiplicative texture: albedo · (1 + amplitude · n(u,v)), n ∈ [−1, 1] a sum of octaves
/// of value noise on square cells in (u,v) (cell sizes cell_m, cell_m/2, ...). Deterministic
/// from `seed`; octaves finer than the render footprint fade out (no aliasing).
struct FluffOptions {
  double amplitude = 0.18;  ///< relative albedo modulation, dimensionless (0 disables)
  double cell_m = 0.0016;   ///< coarsest noise cell, m (≈ 2 px at 1 m with f = 1250 px)
  int octaves = 2;          ///< number of octaves, each half the cell of the previous one
  uint64_t seed = 1;        ///< selects the noise field
};

/// A printed pattern in rest coordinates (u,v), metres. Grid intersection (i,j) lies at
/// grid.RestUv(i,j), exactly where the blue lines cross (tea towel) or where four checker
/// squares meet (checkerboard).
struct Pattern {
  PatternType type = PatternType::kTeaTowel;
  /// The printed grid: 21 × 25 intersections at 20 mm, origin 10 mm from the corner of the
  /// default 0.42 × 0.50 m cloth (margin to the cloth edge 10 mm).
  GridSpec grid = DefaultGrid();
  double line_width_m = 0.002;                      ///< blue grid line width, m
  Vector3d cloth_bgr = Vector3d(0.90, 0.92, 0.93);  ///< white cloth
  Vector3d line_bgr = Vector3d(0.55, 0.22, 0.08);   ///< blue lines and stripes
  bool yellow_grid = true;              ///< low-contrast yellow lines half-way between blue ones
  double yellow_line_width_m = 0.0015;  ///< m
  Vector3d yellow_bgr = Vector3d(0.62, 0.84, 0.90);
  /// Thick solid stripes (blue). "u": bands of constant v running along u (centre = v);
  /// "v": bands of constant u running along v (centre = u).
  char stripe_direction = 'u';
  /// Default: one 6 mm stripe in the bottom and one in the top margin of the default cloth
  /// (outside the grid, so that every grid square stays intact).
  std::vector<Stripe> stripes = {{0.004, 0.006}, {0.496, 0.006}};
  /// Checkerboard: the dark squares' colour (the light ones are cloth_bgr). Squares have the
  /// grid pitch, corners on the intersections, one ring of squares beyond the outermost
  /// intersections (so every intersection is an inner corner, as for OpenCV); the square whose
  /// lower-left corner is intersection (0,0) is dark.
  Vector3d dark_bgr = Vector3d(0.08, 0.08, 0.09);
  FluffOptions fluff;

  static GridSpec DefaultGrid();

  /// Printed albedo (no fluff) box-filtered over [u ± h_m] × [v ± h_m]; BGR in [0, 1].
  /// h_m > 0 (clamped to ≥ 1e-7 m).
  Vector3d Albedo(double u_m, double v_m, double h_m) const;
  /// Fluff factor 1 + amplitude · n(u,v) for a footprint half-width h_m, dimensionless.
  double FluffFactor(double u_m, double v_m, double h_m) const;
  /// Albedo · FluffFactor: the colour the renderer uses.
  Vector3d Color(double u_m, double v_m, double h_m) const {
    return Albedo(u_m, v_m, h_m) * FluffFactor(u_m, v_m, h_m);
  }
  /// Throws InputError naming `what` and the field unless the pattern is consistent (grid
  /// valid with at most kMaxPatternIntersections, widths positive and below the pitch, colours
  /// in [0, 1], fluff sane).
  void Validate(const std::string& what = "pattern") const;
};

/// Evaluates a Pattern quickly for the renderer: the same values as Pattern::Color (bit for
/// bit), with the fluff's lattice values of the last cell per octave cached. Holds a reference
/// to the pattern; not thread-safe — use one sampler per thread.
class PatternSampler {
 public:
  explicit PatternSampler(const Pattern& pattern) : pattern_(pattern) {}
  /// BGR in [0, 1], box-filtered over [u ± h_m] × [v ± h_m] (see Pattern::Color).
  Vector3d Color(double u_m, double v_m, double h_m) { return Color(u_m, v_m, h_m, h_m); }
  /// The same with separate footprints for the printed albedo and the fluff texture (the fluff
  /// is point-sampled; h_fluff_m only fades octaves finer than the sample spacing).
  Vector3d Color(double u_m, double v_m, double h_albedo_m, double h_fluff_m);

 private:
  struct CellCache {
    int64_t ix = INT64_MIN, iy = INT64_MIN;
    double v00 = 0, v10 = 0, v01 = 0, v11 = 0;
  };
  double Fluff(double u_m, double v_m, double h_m);
  const Pattern& pattern_;
  CellCache cache_[8];
};

/// A tea towel centred on a width × height cloth: num_u × num_v intersections at `pitch_m`,
/// margin (width − (num_u−1)·pitch)/2 etc., stripes in the two margins along u when the
/// margins are at least 4 mm. Throws InputError when the grid does not fit on the cloth.
Pattern MakeTeaTowel(double cloth_width_m, double cloth_height_m, int num_u, int num_v,
                     double pitch_m, double line_width_m = 0.002);
/// A checkerboard centred on the cloth with num_u × num_v inner corners at `pitch_m`.
Pattern MakeCheckerboard(double cloth_width_m, double cloth_height_m, int num_u, int num_v,
                         double pitch_m);

}  // namespace drapelab::datasets
