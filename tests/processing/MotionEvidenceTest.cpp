// What mu is made of: the noise floor of a magnitude study (against a
// phantom whose Rician sigma is known), no halo of motion round a moving
// structure in empty space (both flow implementations), and phase steps from
// the trigger times so that the pair across the gating gap is no spike.
#include "Attributes.h"
#include "MotionEstimation.h"
#include "MotionEvidence.h"
#include "OpenCLContext.h"
#include "HeartModel.h"
#include "PhantomSimulator.h"
#include "TestData.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

using namespace motiontf;
using namespace motiontf::flow;

namespace {

// A ring (annulus in every slice) of radius growing from phase to phase, in
// an empty (zero) background, 1.4 mm pixels and 8 mm slices like CMR.
Cine4D movingRing(std::size_t phases, double r0, double growthPx, double thicknessPx) {
  CineGeometry g;
  g.size = {64, 64, 6, phases};
  g.spacingMm = {1.4, 1.4, 8.0};
  Cine4D c(g);
  for (std::size_t t = 0; t < phases; ++t) {
    const double r = r0 + growthPx * double(t < phases / 2 ? t : phases - t);
    float* v = c.phase(t);
    for (std::size_t z = 0; z < 6; ++z)
      for (std::size_t y = 0; y < 64; ++y)
        for (std::size_t x = 0; x < 64; ++x) {
          const double d = std::hypot(double(x) - 31.5, double(y) - 31.5);
          // A soft-edged band with some texture along it, so that the flow is well posed.
          const double band = std::clamp(thicknessPx / 2 + 0.5 - std::abs(d - r), 0.0, 1.0);
          const double ang = std::atan2(double(y) - 31.5, double(x) - 31.5);
          v[(z * 64 + y) * 64 + x] = float(band * (600 + 150 * std::sin(5 * ang)));
        }
  }
  return c;
}

std::vector<Backend> backends() {
  std::vector<Backend> b{Backend::Reference};
  if (ocl::Context::shared()) b.push_back(Backend::OpenCL);
  else test::openCLHalfSkipped(ocl::Context::unavailableReason());
  return b;
}

} // namespace

TEST(MotionEvidence, NoiseScaleOfARicianPhantomIsItsSigma) {
  // Background Rayleigh with sigma 40: its mode is sigma.
  const auto s = phantom::parseScene(R"({"grid":{"size":[160,160,6],"phases":4},"effects":[{"type":"ricianNoise","sigma":40}]})", "noise.json");
  const auto ph = phantom::simulatePhantom(s);
  const NoiseEstimate e = estimateNoise(ph.image);
  EXPECT_NEAR(e.sigma, 40.0, 6.0);
  EXPECT_DOUBLE_EQ(e.tissueLow, 2 * e.sigma);
  EXPECT_DOUBLE_EQ(e.tissueHigh, 4 * e.sigma);
  // Twice the noise: twice the scale.
  const auto s10 = phantom::parseScene(R"({"grid":{"size":[160,160,6],"phases":4},"effects":[{"type":"ricianNoise","sigma":80}]})", "noise.json");
  EXPECT_NEAR(estimateNoise(phantom::simulatePhantom(s10).image).sigma, 80.0, 12.0);
}

TEST(MotionEvidence, NoiseScaleHoldsWhenTheScannerMasksTheBackground) {
  // The air outside the body set to zero, as scanners do: no Rayleigh mode is
  // left to find (the mode of what remains is tissue or its edges), but two
  // phases still differ by the noise alone wherever nothing moves.
  const auto s = phantom::parseScene(
      R"({"grid":{"size":[160,160,6],"phases":4},"anatomy":{"distractors":[{"kind":"chestWall"},{"kind":"liver"},{"kind":"spine"}]},"effects":[{"type":"ricianNoise","sigma":40}]})",
      "masked.json");
  auto ph = phantom::simulatePhantom(s);
  const auto& g = ph.image.geometry();
  for (std::size_t t = 0; t < g.size[3]; ++t) {
    const std::uint8_t* lab = ph.labelsOf(t);
    for (std::size_t i = 0; i < g.voxelsPerPhase(); ++i)
      if (lab[i] == phantom::Background) ph.image.phase(t)[i] = 0.0f;
  }
  const NoiseEstimate e = estimateNoise(ph.image);
  const NoiseEstimate modeOnly = estimateNoise(ph.image.voxels(), g.voxelsPerPhase() * g.size[3]);
  std::printf("masked background: sigma %.1f (the background's mode alone: %.1f; truth 40)\n", e.sigma, modeOnly.sigma);
  EXPECT_NEAR(e.sigma, 40.0, 10.0);
  EXPECT_GT(std::abs(modeOnly.sigma - 40.0), 10.0);  // what the mode alone gets wrong here
}

TEST(MotionEvidence, NoiseFreeStudyStillHasAFloor) {
  const Cine4D c = movingRing(4, 14, 1, 5);
  const NoiseEstimate e = estimateNoise(c);
  EXPECT_GT(e.sigma, 0.0);
  EXPECT_LT(e.tissueHigh, 50.0);  // far below the ring's 450..750
}

TEST(MotionEvidence, MovingRingInEmptySpaceHasNoHalo) {
  const Cine4D c = movingRing(6, 13, 1.5, 5);
  for (Backend b : backends()) {
    SCOPED_TRACE(b == Backend::OpenCL ? "OpenCL" : "reference");
    for (bool evidence : {true, false}) {
      FlowParams p;
      p.motionEvidence = evidence;
      const auto r = estimateMotion(c, p, Progress::none(), b);
      Attributes a(c, [&]() -> const MotionField4D& { return r.field; });
      const auto muVolume = a.get(Attribute::mu, 1);
      const auto& mu = *muVolume;  // the ring grows from phase 1 to 2
      const double rIn = 13 + 1.5, half = 2.5;
      std::vector<double> ring, outside;
      for (std::size_t z = 1; z + 1 < 6; ++z)
        for (std::size_t y = 0; y < 64; ++y)
          for (std::size_t x = 0; x < 64; ++x) {
            const double d = std::hypot(double(x) - 31.5, double(y) - 31.5);
            const double m = mu[(z * 64 + y) * 64 + x];
            if (std::abs(d - rIn) < half) ring.push_back(m);
            // One voxel outside the band (either side), in empty space.
            if ((d > rIn + half + 0.5 && d < rIn + half + 1.5) || (d < rIn - half - 0.5 && d > rIn - half - 1.5)) outside.push_back(m);
          }
      ASSERT_GT(ring.size(), 100u);
      ASSERT_GT(outside.size(), 100u);
      // Motion is evident where the ring's own voxels change (its trailing
      // rim), not in its uniform middle: the 90th percentile of the band.
      std::sort(ring.begin(), ring.end());
      const double ringHigh = ring[ring.size() * 9 / 10];
      const double outsideMax = *std::max_element(outside.begin(), outside.end());
      double outsideMean = 0;
      for (double m : outside) outsideMean += m;
      outsideMean /= double(outside.size());
      if (evidence) {
        EXPECT_GT(ringHigh, 1.0) << "the ring moves about 1.5 px = 2.1 mm per phase";
        EXPECT_EQ(outsideMax, 0.0) << "mu must stop at the ring";
      } else {
        // Without the evidence the window's motion spreads into empty space: what the test guards against.
        EXPECT_GT(outsideMean, 0.3 * ringHigh);
      }
    }
  }
}

TEST(MotionEvidence, StaticTissueBesideMotionGetsNoMu) {
  // A static textured block beside the moving ring: flow windows reach it,
  // but its own voxels do not change, so its evidence stays ~0.
  Cine4D c = movingRing(6, 11, 1.5, 5);
  const auto& g = c.geometry();
  for (std::size_t t = 0; t < 6; ++t)
    for (std::size_t z = 0; z < 6; ++z)
      for (std::size_t y = 26; y < 38; ++y)
        for (std::size_t x = 50; x < 62; ++x) c.phase(t)[(z * 64 + y) * 64 + x] = float(500 + 120 * std::sin(0.9 * double(x)) * std::cos(0.7 * double(y)));
  const auto r = estimateMotion(c, FlowParams{}, Progress::none(), Backend::Reference);
  Attributes a(c, [&]() -> const MotionField4D& { return r.field; });
  const auto muVolume = a.get(Attribute::mu, 1);
  const auto& mu = *muVolume;
  double blockMax = 0;
  std::vector<double> ring;
  for (std::size_t z = 1; z + 1 < 6; ++z)
    for (std::size_t y = 0; y < 64; ++y)
      for (std::size_t x = 0; x < 64; ++x) {
        const double m = mu[(z * 64 + y) * 64 + x];
        if (x >= 52 && x < 60 && y >= 28 && y < 36) blockMax = std::max(blockMax, m);
        const double d = std::hypot(double(x) - 31.5, double(y) - 31.5);
        if (std::abs(d - 12.5) < 2.5) ring.push_back(m);
      }
  (void)g;
  std::sort(ring.begin(), ring.end());
  EXPECT_GT(ring[ring.size() * 9 / 10], 1.0);
  EXPECT_LT(blockMax, 0.1 * ring[ring.size() * 9 / 10]);
}

TEST(MotionEvidence, PhaseStepsComeFromTriggerTimesAndTheRRInterval) {
  Cine4D c = movingRing(10, 13, 0, 5);
  c.triggerTimesFromHeader = true;
  for (int t = 0; t < 10; ++t) c.triggerTimesMs.push_back(20 + 50.0 * t);  // 20 .. 470 ms
  c.rrIntervalMs = 700;                                                       // gating gap: 470 -> 720 ms
  const auto k = phaseStepScale(c);
  ASSERT_EQ(k.size(), 10u);
  for (int t = 0; t < 9; ++t) EXPECT_DOUBLE_EQ(k[size_t(t)], 1.0);
  EXPECT_DOUBLE_EQ(k[9], 50.0 / 250.0);
  // mu of the wrap pair is its displacement over 250 ms in mm per 50 ms:
  // 1 mm per pair, and 5 mm across the gap, give the same mu at every phase
  // (checked in the middle of the grid; the whole grid moves).
  MotionField4D f(c.geometry());
  const std::size_t n = c.geometry().voxelsPerPhase(), mid = (3 * 64 + 32) * 64 + 32;
  for (std::size_t t = 0; t < 10; ++t)
    for (std::size_t i = 0; i < n; ++i) f.phase(t)[3 * i] = t == 9 ? 5.0f : 1.0f;
  Attributes a(c, [&]() -> const MotionField4D& { return f; });
  EXPECT_FLOAT_EQ((*a.get(Attribute::mu, 3))[mid], 1.0f);
  EXPECT_FLOAT_EQ((*a.get(Attribute::mu, 9))[mid], 1.0f);
  EXPECT_FLOAT_EQ((*a.get(Attribute::mu, 0))[mid], 1.0f);  // the wrap pair behind phase 0, per its own 250 ms
  // Unknown or inconsistent timing: all steps count the same.
  c.rrIntervalMs = 0;
  for (double s : phaseStepScale(c)) EXPECT_EQ(s, 1.0);
  c.rrIntervalMs = 400;  // shorter than the last trigger time
  for (double s : phaseStepScale(c)) EXPECT_EQ(s, 1.0);
}

// mu at a phase is the tissue's speed on both sides of it: the speeds of
// the pair that leaves the phase and of the pair that arrives there, each
// per unit of its own phase step, weighted as a rate at the phase is
// estimated from two steps of unequal length (each by the other's
// duration), times the phase's evidence. A pair's motion shows at both
// phases it joins, at half its speed at each where the steps are equal;
// tissue that turns at a phase moves on both sides of it, so the
// magnitudes add where the vectors would cancel. The fields are uniform
// (the whole grid moves), read in the middle of the grid.
TEST(MotionEvidence, MuIsTheMeanSpeedOfThePairsThatMeetAtAPhase) {
  Cine4D c = movingRing(6, 13, 0, 0);
  c.triggerTimesFromHeader = true;
  c.triggerTimesMs = {0, 100, 200, 300, 400, 500};
  c.rrIntervalMs = 800;  // the last pair spans 300 ms: a third of the others' speed per step
  const auto& g = c.geometry();
  const std::size_t n = g.voxelsPerPhase(), i = (3 * 64 + 32) * 64 + 32;
  MotionField4D f(g);
  f.evidence.assign(n * 6, 1.0f);
  auto set = [&](std::size_t t, float x, float y, float z) {
    for (std::size_t v = 0; v < n; ++v) {
      float* u = f.phase(t) + 3 * v;
      u[0] = x, u[1] = y, u[2] = z;
    }
  };
  set(1, 3, 4, 0);   // 5 mm in pair 1 -> 2
  set(3, 0, 0, 2);   // 2 mm out in pair 3 -> 4 ...
  set(4, 0, 0, -4);  // ... and 4 mm back in pair 4 -> 5
  set(5, 0, 6, 0);   // 6 mm over the 300 ms across the gating gap: 2 mm per typical step
  f.evidence[2 * n + i] = 0.25f;
  Attributes a(c, [&]() -> const MotionField4D& { return f; });
  auto mu = [&](std::size_t t) { return (*a.get(Attribute::mu, t))[i]; };
  EXPECT_FLOAT_EQ(mu(0), 0.5f);          // 3/4 of 0 (100 ms ahead) + 1/4 of 2 (the 300 ms behind)
  EXPECT_FLOAT_EQ(mu(1), 2.5f);          // (5 + 0) / 2
  EXPECT_FLOAT_EQ(mu(2), 0.25f * 2.5f);  // (0 + 5) / 2, times its evidence
  EXPECT_FLOAT_EQ(mu(3), 1.0f);          // (2 + 0) / 2
  EXPECT_FLOAT_EQ(mu(4), 3.0f);          // turns at phase 4: (4 + 2) / 2, where the vectors would give 1
  EXPECT_FLOAT_EQ(mu(5), 3.5f);          // 1/4 of 2 (the 300 ms ahead) + 3/4 of 4
}

// With two phases the pair behind a phase is the other pair, and with one
// the pair itself: each phase's mu is then the mean of both speeds, or the
// one speed.
TEST(MotionEvidence, MuOfOneOrTwoPhases) {
  for (std::size_t phases : {1u, 2u}) {
    Cine4D c = movingRing(phases, 13, 0, 0);
    const std::size_t n = c.geometry().voxelsPerPhase(), mid = (3 * 64 + 32) * 64 + 32;
    MotionField4D f(c.geometry());
    for (std::size_t t = 0; t < phases; ++t)
      for (std::size_t i = 0; i < n; ++i) f.phase(t)[3 * i + 1] = t == 0 ? 3.0f : 1.0f;  // along y: 3 mm, then 1 mm
    Attributes a(c, [&]() -> const MotionField4D& { return f; });
    for (std::size_t t = 0; t < phases; ++t) EXPECT_FLOAT_EQ((*a.get(Attribute::mu, t))[mid], phases == 1 ? 3.0f : 2.0f) << phases << " phases, phase " << t;
  }
}

// The speed of the pair arriving at a phase is taken where its tissue
// arrived, not where it was: a block moving by two voxels through static
// surroundings gives its speed to the voxels it moved into, and none to
// those it left (the field there, at the previous phase, is the block's).
// On the grid of the image axes (patient axes in, voxels out), with square
// pixels along the patient's axes and with oblong pixels on axes turned a
// quarter turn; displacements that are not finite, or land absurdly far,
// are dropped.
TEST(MotionEvidence, TheArrivingSpeedIsWhereTheTissueArrived) {
  for (bool turned : {false, true}) {
    CineGeometry g;
    g.size = {64, 64, 6, 4};
    g.spacingMm = {1.4, turned ? 1.0 : 1.4, 8.0};
    if (turned) g.direction = {0, -1, 0, 1, 0, 0, 0, 0, 1};  // columns: image x along patient y, image y along -x
    Cine4D c(g);
    const std::size_t n = g.voxelsPerPhase();
    MotionField4D f(g);
    auto at = [](std::size_t x, std::size_t y, std::size_t z) { return (z * 64 + y) * 64 + x; };
    // Two voxels along the image's x in pair 0 -> 1, in patient axes.
    const float step = 2 * 1.4f;
    for (std::size_t z = 0; z < 6; ++z)
      for (std::size_t y = 20; y < 40; ++y)
        for (std::size_t x = 20; x < 40; ++x) {
          float* u = f.phase(0) + 3 * at(x, y, z);
          u[turned ? 1 : 0] = step;
        }
    f.phase(0)[3 * at(5, 5, 2)] = std::nanf("");
    f.phase(0)[3 * at(6, 5, 2) + 1] = 1e20f;
    ASSERT_EQ(f.data.size(), 3 * n * 4);
    Attributes a(c, [&]() -> const MotionField4D& { return f; });
    // Pair 1 -> 2 is still: phase 1 has half of pair 0's speed where it
    // arrived (2.8 mm in float lands within 1e-7 of a voxel centre).
    const auto mu1 = a.get(Attribute::mu, 1);
    const char* grid = turned ? "turned axes, oblong pixels" : "patient axes";
    EXPECT_NEAR((*mu1)[at(30, 30, 3)], 1.4, 1e-5) << grid;  // inside the block, at phase 1
    EXPECT_NEAR((*mu1)[at(23, 30, 3)], 1.4, 1e-5) << grid;  // just inside its trailing edge at phase 1
    EXPECT_NEAR((*mu1)[at(41, 30, 3)], 0.7, 1e-5) << grid;  // moved into static voxels the field leaves in place: half from each
    EXPECT_NEAR((*mu1)[at(20, 30, 3)], 0.0, 1e-5) << grid;  // left by the block, nothing moved in
    EXPECT_NEAR((*mu1)[at(21, 30, 3)], 0.0, 1e-5) << grid;
    EXPECT_NEAR((*mu1)[at(10, 30, 3)], 0.0, 1e-5) << grid;  // far from it
    EXPECT_NEAR((*mu1)[at(30, 45, 3)], 0.0, 1e-5) << grid;
    EXPECT_NEAR((*mu1)[at(30, 18, 3)], 0.0, 1e-5) << grid;  // beside it across the motion
    for (float v : *mu1) ASSERT_TRUE(std::isfinite(v)) << grid;
  }
}

// The evidence's residuals run across voxels in vector lanes when J is
// finite everywhere, and voxel by voxel (reading only corners of non-zero
// weight) when it is not: both give the same evidence, bit for bit, over a
// field that moves voxels by up to two voxels in every direction, on and
// off the grid's planes and past its edges.
TEST(MotionEvidence, TheVectorPathGivesThePlainPathsBits) {
  CineGeometry g;
  g.size = {37, 29, 7, 2};
  g.spacingMm = {1.4, 1.3, 6.0};
  const double c = std::cos(0.3), s = std::sin(0.3);
  g.direction = {c, -s, 0, s, c, 0, 0, 0, 1};
  const std::size_t n = g.voxelsPerPhase();
  Volume I, J;
  I.size = J.size = {g.size[0], g.size[1], g.size[2]};
  I.spacingMm = J.spacingMm = g.spacingMm;
  I.data.resize(n), J.data.resize(n);
  MotionField4D field(g);
  for (std::size_t i = 0; i < n; ++i) {
    const double x = double(i % g.size[0]), y = double((i / g.size[0]) % g.size[1]), z = double(i / (g.size[0] * g.size[1]));
    I.data[i] = float(0.5 + 0.4 * std::sin(0.31 * x + 0.2 * z) * std::cos(0.23 * y));
    J.data[i] = float(0.5 + 0.4 * std::sin(0.31 * x + 0.5 + 0.2 * z) * std::cos(0.23 * y - 0.3));
    float* u = field.phase(0) + 3 * i;
    if (i % 5 == 0) continue;  // some voxels do not move
    u[0] = float(2.8 * std::sin(0.7 * x + 1.3 * y));
    u[1] = i % 7 == 0 ? 0.0f : float(2.6 * std::cos(0.5 * y - 0.9 * z));
    u[2] = float(12.0 * std::sin(0.4 * x * y + z));  // up to two slices, past the first and last
  }
  NoiseEstimate noise;
  noise.sigma = 0.01, noise.tissueLow = 0.02, noise.tissueHigh = 0.04;
  const std::vector<float> vectorPath = motionEvidence(I, J, field, 0, 1, noise);
  // One value that is not finite, far from the compared voxels, sends the
  // whole call down the plain path.
  Volume Jnan = J;
  Jnan.data[0] = std::numeric_limits<float>::quiet_NaN();
  const std::vector<float> plainPath = motionEvidence(I, Jnan, field, 0, 1, noise);
  std::size_t compared = 0, nonZero = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t x = i % g.size[0], y = (i / g.size[0]) % g.size[1];
    if (x < 6 && y < 6) continue;  // what can read voxel 0
    ASSERT_EQ(std::memcmp(&vectorPath[i], &plainPath[i], 4), 0) << "voxel " << i << ": " << vectorPath[i] << " against " << plainPath[i];
    ++compared;
    nonZero += vectorPath[i] > 0;
  }
  EXPECT_GT(compared, n / 2);
  EXPECT_GT(nonZero, compared / 10) << "the evidence must not be all zero";
}
