#include "core/units.h"

#include <cmath>

#include "core/error.h"

namespace drapelab::units {

double PeirceBendingLength(double overhang_m, double chord_angle_rad) {
  DRAPELAB_CHECK_INPUT(
      overhang_m > 0 && chord_angle_rad > 0 && chord_angle_rad < std::numbers::pi / 2,
      "Peirce bending length needs overhang > 0 and 0 < angle < 90°, got "
          << overhang_m << " m, " << RadiansToDegrees(chord_angle_rad) << "°");
  return overhang_m * std::cbrt(std::cos(chord_angle_rad / 2) / (8 * std::tan(chord_angle_rad)));
}

}  // namespace drapelab::units
