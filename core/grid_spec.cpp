#include "core/grid_spec.h"

#include <charconv>
#include <cmath>

#include "core/error.h"

namespace drapelab {

void GridSpec::Validate(const std::string& what) const {
  DRAPELAB_CHECK_INPUT(
      num_u >= 2 && num_v >= 2,
      what << ": grid needs at least 2×2 intersections, got " << num_u << "×" << num_v);
  DRAPELAB_CHECK_INPUT(
      std::isfinite(pitch_u_m) && std::isfinite(pitch_v_m) && pitch_u_m > 0 && pitch_v_m > 0,
      what << ": grid pitch must be positive, got " << pitch_u_m << " × " << pitch_v_m << " m");
  DRAPELAB_CHECK_INPUT(origin_uv_m.allFinite(), what << ": grid origin is not finite");
}

GridSpec GridSpec::Parse(std::string_view counts, double pitch_u_m, double pitch_v_m) {
  const auto x = counts.find_first_of("xX");
  GridSpec spec;
  auto parse_int = [&](std::string_view s, int& out) {
    const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
    return r.ec == std::errc() && r.ptr == s.data() + s.size();
  };
  DRAPELAB_CHECK_INPUT(x != std::string_view::npos && parse_int(counts.substr(0, x), spec.num_u) &&
                           parse_int(counts.substr(x + 1), spec.num_v),
                       "grid size '" << counts << "' is not of the form NUxNV (e.g. 21x25)");
  spec.pitch_u_m = pitch_u_m;
  spec.pitch_v_m = pitch_v_m;
  spec.Validate("--grid " + std::string(counts));
  return spec;
}

}  // namespace drapelab
