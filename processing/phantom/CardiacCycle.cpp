#include "CardiacCycle.h"

#include <cmath>
#include <numbers>

namespace motiontf::phantom {
namespace {
// Cosine ease from a to b over u in [0,1]: zero slope at both ends.
double ease(double a, double b, double u) { return a + (b - a) * 0.5 * (1.0 - std::cos(std::numbers::pi * u)); }
} // namespace

double contraction(double tau, const CycleShape& s) {
  tau -= std::floor(tau);
  if (tau < s.endSystole) return ease(0.0, 1.0, tau / s.endSystole);
  if (tau < s.earlyFillingEnd) return ease(1.0, s.diastasisLevel, (tau - s.endSystole) / (s.earlyFillingEnd - s.endSystole));
  if (tau < s.atrialKickStart)
    return ease(s.diastasisLevel, s.preAtrialLevel, (tau - s.earlyFillingEnd) / (s.atrialKickStart - s.earlyFillingEnd));
  return ease(s.preAtrialLevel, 0.0, (tau - s.atrialKickStart) / (1.0 - s.atrialKickStart));
}

} // namespace motiontf::phantom
