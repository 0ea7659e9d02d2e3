// Cycle closure: a chain of fields with a drift returns home once the drift
// is spread over the cycle; a field that already closes is left as it is.
#include "CycleClosure.h"

#include <gtest/gtest.h>

#include <cmath>

using namespace motiontf;

namespace {

MotionField4D field(std::size_t phases) {
  CineGeometry g;
  g.size = {24, 20, 6, phases};
  g.spacingMm = {1.5, 1.5, 8};
  // Rotated axes, so the correction must go through the geometry.
  const double c = std::cos(0.4), s = std::sin(0.4);
  g.direction = {c, -s, 0, s, c, 0, 0, 0, 1};
  return MotionField4D(g);
}

// Chains voxel (x, y, z) once round the cycle on the grid's index axes; returns the end minus the start in mm.
std::array<double, 3> drift(const MotionField4D& f, double x, double y, double z) {
  const auto& g = f.geometry;
  const auto& D = g.direction;
  double p[3] = {x, y, z};
  for (std::size_t t = 0; t < g.size[3]; ++t) {
    const auto u = f.at(std::size_t(std::lround(p[0])), std::size_t(std::lround(p[1])), std::size_t(std::lround(p[2])), t);
    for (int a = 0; a < 3; ++a) p[a] += (D[size_t(a)] * u[0] + D[3 + size_t(a)] * u[1] + D[6 + size_t(a)] * u[2]) / g.spacingMm[size_t(a)];
  }
  return {(p[0] - x) * g.spacingMm[0], (p[1] - y) * g.spacingMm[1], (p[2] - z) * g.spacingMm[2]};
}

} // namespace

TEST(CycleClosure, UniformDriftIsSpreadOverTheCycle) {
  auto f = field(10);
  // Every phase moves everything 0.3 mm along LPS x: 3 mm of drift round the cycle.
  for (std::size_t t = 0; t < 10; ++t)
    for (std::size_t i = 0; i < f.geometry.voxelsPerPhase(); ++i) f.phase(t)[3 * i] = 0.3f;
  const auto before = drift(f, 8, 8, 3);
  EXPECT_NEAR(std::hypot(before[0], before[1], before[2]), 3.0, 1e-4);
  flow::closeCycle(f);
  // Each step now moves by 0, so the chain closes exactly.
  for (std::size_t t = 0; t < 10; ++t) EXPECT_NEAR(f.at(8, 8, 3, t)[0], 0.0f, 1e-5f);
  const auto after = drift(f, 8, 8, 3);
  EXPECT_LT(std::hypot(after[0], after[1], after[2]), 1e-4);
}

TEST(CycleClosure, ACycleThatClosesIsUnchanged) {
  auto f = field(8);
  // Out and back: +0.5 mm for four phases, -0.5 mm for four.
  for (std::size_t t = 0; t < 8; ++t)
    for (std::size_t i = 0; i < f.geometry.voxelsPerPhase(); ++i) f.phase(t)[3 * i + 1] = t < 4 ? 0.5f : -0.5f;
  const auto copy = f.data;
  flow::closeCycle(f);
  double largest = 0;
  for (std::size_t i = 0; i < f.data.size(); ++i) largest = std::max(largest, double(std::abs(f.data[i] - copy[i])));
  EXPECT_LT(largest, 1e-5);
}
