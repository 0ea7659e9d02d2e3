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
#include <cstdint>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>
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

// The chains' step is built for each instruction set (AVX-512, AVX2, the
// baseline) and the widest the processor runs is used: every variant this
// processor runs gives the baseline's bits, for positions inside, on and
// outside the grid, on its last voxels, and not finite; over a count that
// no vector width divides.
TEST(CycleClosure, EveryInstructionSetGivesTheSameBits) {
  const std::array<std::size_t, 3> size{23, 19, 5};
  const std::size_t n = size[0] * size[1] * size[2];
  std::vector<float> f(3 * n);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t a = 0; a < 3; ++a) f[3 * i + a] = float(1.3 * std::sin(0.37 * double(i) + 1.1 * double(a)) + 0.2 * double(a));
  const float toVoxels[9] = {0.61f, -0.27f, 0.013f, 0.29f, 0.58f, -0.04f, 0.002f, 0.031f, 0.121f};
  std::vector<float> X, Y, Z;
  std::uint32_t state = 12345;
  auto uniform = [&](float lo, float hi) {
    state = state * 1664525u + 1013904223u;
    return lo + (hi - lo) * float(state >> 8) / float(1u << 24);
  };
  for (int j = 0; j < 4093; ++j) {
    X.push_back(uniform(-2, 25)), Y.push_back(uniform(-2, 21)), Z.push_back(uniform(-1, 6));
    if (j % 7 == 0) X.back() = std::round(X.back());  // on grid planes
    if (j % 11 == 0) Y.back() = float(size[1] - 1);     // on the last row
    if (j % 13 == 0) Z.back() = float(size[2] - 1);
  }
  X[0] = std::numeric_limits<float>::quiet_NaN(), Y[1] = std::numeric_limits<float>::infinity(), Z[2] = -std::numeric_limits<float>::infinity();
  X[3] = -0.0f, Y[3] = -0.0f, Z[3] = -0.0f;
  X[4] = 1e30f, Y[4] = -1e30f;
  const auto variants = flow::detail::closureStepVariants();
  ASSERT_EQ(variants.back(), "baseline");
  std::vector<float> bx = X, by = Y, bz = Z;
  for (int k = 0; k < 3; ++k) flow::detail::closureStep("baseline", f.data(), size, toVoxels, bx, by, bz);
  // The baseline moves the points as the generic sampler does.
  {
    double largest = 0;
    for (std::size_t j = 5; j < X.size(); ++j) {
      double p[3] = {X[j], Y[j], Z[j]};
      for (int k = 0; k < 3; ++k) {
        double v[3];
        flow::sampleTrilinear<3>(f.data(), size, p[0], p[1], p[2], v);
        for (int a = 0; a < 3; ++a) p[a] += toVoxels[3 * a] * v[0] + toVoxels[3 * a + 1] * v[1] + toVoxels[3 * a + 2] * v[2];
      }
      largest = std::max({largest, std::abs(p[0] - bx[j]), std::abs(p[1] - by[j]), std::abs(p[2] - bz[j])});
    }
    EXPECT_LT(largest, 1e-4);
  }
  for (const auto& v : variants) {
    SCOPED_TRACE(v);
    std::vector<float> x = X, y = Y, z = Z;
    for (int k = 0; k < 3; ++k) flow::detail::closureStep(v, f.data(), size, toVoxels, x, y, z);
    EXPECT_EQ(std::memcmp(x.data(), bx.data(), 4 * x.size()), 0);
    EXPECT_EQ(std::memcmp(y.data(), by.data(), 4 * y.size()), 0);
    EXPECT_EQ(std::memcmp(z.data(), bz.data(), 4 * z.size()), 0);
  }
  std::printf("closure step variants run here: %zu (the widest: %s)\n", variants.size(), variants.front().c_str());
  EXPECT_THROW(flow::detail::closureStep("no-such-isa", f.data(), size, toVoxels, X, Y, Z), std::invalid_argument);
}
