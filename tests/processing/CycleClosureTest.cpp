// Cycle closure: a chain of fields with a drift returns home once the drift
// is spread over the cycle; a field that already closes is left as it is.
#include "CycleClosure.h"
#include "OpenCLContext.h"
#include "TestData.h"
#include "Trilinear.h"

#include <gtest/gtest.h>

#include <cmath>
#include <algorithm>
#include <cstring>
#include <vector>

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

// The closure's own sampler, its chains on the fields in patient axes and
// its skipping of voxels that never move give what the plain chain through
// the generic sampler on the fields in image axes gives; the voxels that
// never move are left as they were, bit for bit.
TEST(CycleClosure, MatchesThePlainChainThroughTheGenericSampler) {
 for (const Backend backend : {Backend::Reference, Backend::OpenCL}) {
  SCOPED_TRACE(backendName(backend));
  if (backend == Backend::OpenCL && !ocl::Context::shared()) {
    test::openCLHalfSkipped(ocl::Context::unavailableReason());
    continue;
  }
  auto f = field(7);
  const auto& g = f.geometry;
  const std::size_t n = g.voxelsPerPhase();
  // Smooth motion of up to ~2 voxels in a box; the rest stays still in
  // every phase, and one voxel moves in one phase only.
  for (std::size_t t = 0; t < 7; ++t)
    for (std::size_t i = 0; i < n; ++i) {
      const double x = double(i % 24), y = double((i / 24) % 20), z = double(i / (24 * 20));
      if (x < 4 || x > 18 || y < 3 || y > 16) continue;
      float* u = f.phase(t) + 3 * i;
      u[0] = float(2.1 * std::sin(0.3 * x + 0.9 * double(t)) + 0.05 * z);
      u[1] = float(1.7 * std::cos(0.25 * y - 0.7 * double(t)));
      u[2] = float(3.0 * std::sin(0.2 * (x + y) + double(t)));
    }
  f.phase(3)[3 * (2 * 24 + 1)] = 0.7f;
  const auto original = f.data;
  flow::closeCycle(f, Progress::none(), backend);

  const std::array<std::size_t, 3> size{g.size[0], g.size[1], g.size[2]};
  const auto& D = g.direction;
  std::vector<float> w;
  for (std::size_t t = 0; t < 7; ++t)
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t a = 0; a < 3; ++a) {
        const float* u = original.data() + 3 * (n * t + i);
        w.push_back(float(float(D[a] * u[0] + D[3 + a] * u[1] + D[6 + a] * u[2]) / g.spacingMm[a]));
      }
  std::vector<float> expected = original;
  std::size_t moved = 0;
  for (std::size_t t = 0; t < 7; ++t)
    for (std::size_t i = 0; i < n; ++i) {
      const double p0[3] = {double(i % 24), double((i / 24) % 20), double(i / (24 * 20))};
      double p[3] = {p0[0], p0[1], p0[2]};
      for (std::size_t k = 0; k < 7; ++k) {
        double v[3];
        flow::sampleTrilinear<3>(w.data() + 3 * n * ((t + k) % 7), size, p[0], p[1], p[2], v);
        for (int a = 0; a < 3; ++a) p[a] += v[a];
      }
      const double d[3] = {(p[0] - p0[0]) * g.spacingMm[0], (p[1] - p0[1]) * g.spacingMm[1], (p[2] - p0[2]) * g.spacingMm[2]};
      moved += d[0] != 0 || d[1] != 0 || d[2] != 0;
      for (std::size_t k = 0; k < 3; ++k)
        expected[3 * (n * t + i) + k] -= float((D[k * 3] * d[0] + D[k * 3 + 1] * d[1] + D[k * 3 + 2] * d[2]) / 7.0);
    }
  EXPECT_GT(moved, n);  // the chains do move
  ASSERT_EQ(f.data.size(), expected.size());
  double largest = 0, correction = 0;
  std::size_t stillChanged = 0;
  for (std::size_t t = 0; t < 7; ++t)
    for (std::size_t i = 0; i < n; ++i) {
      const float* u = original.data() + 3 * (n * t + i);
      bool still = true;
      for (std::size_t p = 0; p < 7; ++p) {
        const float* q = original.data() + 3 * (n * p + i);
        still = still && q[0] == 0 && q[1] == 0 && q[2] == 0;
      }
      for (std::size_t k = 0; k < 3; ++k) {
        const std::size_t j = 3 * (n * t + i) + k;
        largest = std::max(largest, double(std::abs(f.data[j] - expected[j])));
        correction = std::max(correction, double(std::abs(expected[j] - u[k])));
        stillChanged += still && std::memcmp(&f.data[j], &u[k], 4) != 0;
      }
    }
  EXPECT_GT(correction, 0.05);  // mm: the corrections are not small beside the tolerance
  EXPECT_LT(largest, backend == Backend::Reference ? 1e-4 : 1e-3);  // the kernel chains in float
  EXPECT_EQ(stillChanged, 0u);
 }
}
