// The OpenCL flow against its double-precision reference, and the hard
// cases: singular systems, noise, aperture, scale, NaN input, thin volumes,
// large and sub-voxel motion, rotation, determinism.
#include "LucasKanade3D.h"
#include "MotionEstimation.h"
#include "OpenCLContext.h"
#include "PhantomSimulator.h"
#include "TestData.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <random>

using namespace motiontf;
using namespace motiontf::flow;

namespace {

using Fn = std::function<double(double, double, double)>;

Volume makeVolume(std::array<size_t, 3> size, std::array<double, 3> spacing, const Fn& f) {
  Volume v;
  v.size = size;
  v.spacingMm = spacing;
  for (size_t z = 0; z < size[2]; ++z)
    for (size_t y = 0; y < size[1]; ++y)
      for (size_t x = 0; x < size[0]; ++x) v.data.push_back(float(f(double(x) * spacing[0], double(y) * spacing[1], double(z) * spacing[2])));
  return v;
}

// Smooth texture with structure along every axis at the window's scale
// (wavelengths 6-9 mm: a 7-voxel window sees curvature, not a ramp).
double texture(double x, double y, double z) {
  return 0.5 + 0.15 * std::sin(x * 0.9 + 0.3 * y) + 0.15 * std::cos(y * 0.8 - 0.5 * z) + 0.15 * std::sin(z * 1.1 + 0.4 * x) +
         0.1 * std::sin(x * 0.7) * std::cos(y * 1.0 + 0.2 * z);
}

// Gaussian blobs at fixed pseudo-random places: texture at every pyramid scale.
double blobs(double x, double y, double z) {
  static const auto centres = [] {
    std::vector<std::array<double, 4>> c;
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> u(0, 1);
    for (int i = 0; i < 120; ++i) c.push_back({u(rng) * 64, u(rng) * 64, u(rng) * 32, 2.0 + 3.0 * u(rng)});
    return c;
  }();
  double v = 0;
  for (const auto& c : centres) {
    const double d2 = (x - c[0]) * (x - c[0]) + (y - c[1]) * (y - c[1]) + (z - c[2]) * (z - c[2]);
    v += std::exp(-d2 / (2 * c[3] * c[3]));
  }
  return v;
}

bool haveOpenCL() { return ocl::Context::shared() != nullptr; }

std::vector<Backend> backends() {
  std::vector<Backend> b{Backend::Reference};
  if (haveOpenCL()) b.push_back(Backend::OpenCL);
  else test::openCLHalfSkipped(ocl::Context::unavailableReason());
  return b;
}

const char* name(Backend b) { return b == Backend::OpenCL ? "OpenCL" : "reference"; }

void expectFinite(const PairFlow& f) {
  for (float x : f.displacementMm) ASSERT_TRUE(std::isfinite(x));
  for (float c : f.confidence) ASSERT_TRUE(std::isfinite(c) && c >= 0 && c <= 1);
}

// Median end-point error over an interior box (borders clamp), in mm.
double medianError(const PairFlow& f, const Volume& v, const std::function<std::array<double, 3>(double, double, double)>& truth, size_t margin) {
  std::vector<double> e;
  const size_t mz = std::min(margin, v.size[2] / 4);
  for (size_t z = mz; z < v.size[2] - mz; ++z)
    for (size_t y = margin; y < v.size[1] - margin; ++y)
      for (size_t x = margin; x < v.size[0] - margin; ++x) {
        const size_t i = (z * v.size[1] + y) * v.size[0] + x;
        const auto t = truth(double(x) * v.spacingMm[0], double(y) * v.spacingMm[1], double(z) * v.spacingMm[2]);
        e.push_back(std::hypot(f.displacementMm[3 * i] - t[0], f.displacementMm[3 * i + 1] - t[1], f.displacementMm[3 * i + 2] - t[2]));
      }
  if (e.empty()) ADD_FAILURE() << "empty interior";
  if (e.empty()) return 1e9;
  std::nth_element(e.begin(), e.begin() + long(e.size() / 2), e.end());
  return e[e.size() / 2];
}

FlowParams small() {
  FlowParams p;
  p.windowVoxels = {7, 7, 7};
  return p;
}

} // namespace

TEST(LucasKanade3D, PyramidKeepsThinAxes) {
  auto L = pyramidLevels({256, 256, 12}, {1.4, 1.4, 8.0}, 3);
  ASSERT_EQ(L.size(), 3u);
  EXPECT_EQ(L[2].size, (std::array<size_t, 3>{64, 64, 12}));  // z is never halved: 8 mm is already coarse
  EXPECT_DOUBLE_EQ(L[2].spacingMm[0], 5.6);
  auto iso = pyramidLevels({40, 40, 40}, {1, 1, 1}, 3);
  EXPECT_EQ(iso[2].size, (std::array<size_t, 3>{10, 10, 10}));
  auto thin = pyramidLevels({64, 64, 6}, {1, 1, 1}, 3);
  EXPECT_EQ(thin[1].size[2], 6u);  // halving would leave fewer than 4 slices
}

TEST(LucasKanade3D, SubVoxelTranslationIsRecovered) {
  const double dx = 0.3, dy = -0.2, dz = 0.1;  // voxels (spacing 1 mm)
  auto I = makeVolume({32, 32, 24}, {1, 1, 1}, texture);
  auto J = makeVolume({32, 32, 24}, {1, 1, 1}, [&](double x, double y, double z) { return texture(x - dx, y - dy, z - dz); });
  for (Backend b : backends()) {
    auto f = lucasKanade3D(I, J, small(), b);
    expectFinite(f);
    EXPECT_LT(medianError(f, I, [&](double, double, double) { return std::array<double, 3>{dx, dy, dz}; }, 6), 0.05) << name(b);
  }
}

TEST(LucasKanade3D, MotionLargerThanTheWindowNeedsThePyramid) {
  const double d = 8.0;  // mm = voxels, far beyond a 5-voxel window's reach
  auto I = makeVolume({64, 64, 32}, {1, 1, 1}, blobs);
  auto J = makeVolume({64, 64, 32}, {1, 1, 1}, [&](double x, double y, double z) { return blobs(x - d, y, z); });
  auto truth = [&](double, double, double) { return std::array<double, 3>{d, 0, 0}; };
  FlowParams p = small();
  p.windowVoxels = {5, 5, 5};
  for (Backend b : backends()) {
    p.levels = 1;
    const double single = medianError(lucasKanade3D(I, J, p, b), I, truth, 12);
    p.levels = 4;
    p.iterations = 8;
    auto f = lucasKanade3D(I, J, p, b);
    expectFinite(f);
    const double pyramid = medianError(f, I, truth, 12);
    EXPECT_GT(single, 1.0) << name(b);
    EXPECT_LT(pyramid, 0.1) << name(b) << " (single level: " << single << ")";
  }
}

TEST(LucasKanade3D, RotationIsRecovered) {
  const double th = 3.0 * M_PI / 180, cx = 20, cy = 20;
  auto I = makeVolume({40, 40, 16}, {1, 1, 1}, texture);
  // Tissue at p in I is at R(p - c) + c in J: J(q) = I(R^-1 (q - c) + c).
  auto J = makeVolume({40, 40, 16}, {1, 1, 1}, [&](double x, double y, double z) {
    const double u = x - cx, v = y - cy;
    return texture(cx + std::cos(th) * u + std::sin(th) * v, cy - std::sin(th) * u + std::cos(th) * v, z);
  });
  auto truth = [&](double x, double y, double) {
    const double u = x - cx, v = y - cy;
    return std::array<double, 3>{std::cos(th) * u - std::sin(th) * v - u, std::sin(th) * u + std::cos(th) * v - v, 0};
  };
  for (Backend b : backends()) {
    auto f = lucasKanade3D(I, J, small(), b);
    expectFinite(f);
    EXPECT_LT(medianError(f, I, truth, 8), 0.1) << name(b);  // |v| up to ~0.6 mm at the box edge
  }
}

TEST(LucasKanade3D, FlatAndZeroImagesGiveZeroFlowAndNoConfidence) {
  for (double level : {0.0, 0.7}) {
    auto I = makeVolume({20, 18, 6}, {1.4, 1.4, 8}, [&](double, double, double) { return level; });
    for (Backend b : backends()) {
      auto f = lucasKanade3D(I, I, FlowParams{}, b);
      expectFinite(f);
      EXPECT_EQ(f.unsolved, I.count()) << name(b);
      for (float x : f.displacementMm) ASSERT_EQ(x, 0.0f);
      for (float c : f.confidence) ASSERT_EQ(c, 0.0f);
    }
  }
}

TEST(LucasKanade3D, PureNoiseStaysFiniteAndBounded) {
  std::mt19937 rng(5);
  std::normal_distribution<float> n(0.5f, 0.2f);
  Volume I, J;
  I.size = J.size = {33, 31, 7};
  I.spacingMm = J.spacingMm = {1.4, 1.4, 8};
  for (size_t i = 0; i < I.count(); ++i) I.data.push_back(n(rng)), J.data.push_back(n(rng));
  // Bounded by what the pyramid can reach on each axis (flowBounds: the
  // coarsest half-window plus the same at each finer level), not by the grid.
  const FlowParams P{};
  const auto reach = flowBounds(pyramidLevels(I.size, I.spacingMm, P.levels), 0, P).reachMm;
  ASSERT_LT(reach[0], 33 * 1.4);
  ASSERT_LT(reach[2], 7 * 8);
  for (Backend b : backends()) {
    auto f = lucasKanade3D(I, J, P, b);
    expectFinite(f);
    double largest[3] = {0, 0, 0};
    for (size_t i = 0; i < I.count(); ++i)
      for (int c = 0; c < 3; ++c) {
        ASSERT_LE(std::abs(f.displacementMm[3 * i + size_t(c)]), reach[size_t(c)] + 1e-3) << name(b) << " axis " << c;
        largest[c] = std::max(largest[c], double(std::abs(f.displacementMm[3 * i + size_t(c)])));
      }
    // And, with nothing coherent to follow, the flow of most voxels stays
    // far inside that reach: under a pixel (half a pixel here; a solver that
    // diverged on noise would stay within the reach but not within this).
    std::vector<double> speed(I.count());
    for (size_t i = 0; i < I.count(); ++i) speed[i] = std::hypot(f.displacementMm[3 * i], f.displacementMm[3 * i + 1], f.displacementMm[3 * i + 2]);
    std::nth_element(speed.begin(), speed.begin() + long(speed.size() / 2), speed.end());
    std::printf("%s: largest |v| on noise %.2f %.2f %.2f mm, reach %.2f %.2f %.2f mm; median |v| %.3f mm\n", name(b), largest[0], largest[1], largest[2], reach[0],
                reach[1], reach[2], speed[speed.size() / 2]);
    EXPECT_LT(speed[speed.size() / 2], 1.4) << name(b);
  }
}

TEST(LucasKanade3D, SingleEdgeGivesNormalFlowOnly) {
  // A step along x moved by 0.4 mm: only the x component is observable.
  auto edge = [](double x) { return 0.5 + 0.5 * std::tanh((x - 16) / 1.5); };
  auto I = makeVolume({32, 24, 8}, {1, 1, 1}, [&](double x, double, double) { return edge(x); });
  auto J = makeVolume({32, 24, 8}, {1, 1, 1}, [&](double x, double, double) { return edge(x - 0.4); });
  for (Backend b : backends()) {
    FlowParams p = small();
    auto f = lucasKanade3D(I, J, p, b);
    expectFinite(f);
    const size_t i = (4 * 24 + 12) * 32 + 16;
    EXPECT_NEAR(f.displacementMm[3 * i], 0.4, 0.03) << name(b);
    EXPECT_NEAR(f.displacementMm[3 * i + 1], 0.0, 1e-6) << name(b);
    EXPECT_NEAR(f.displacementMm[3 * i + 2], 0.0, 1e-6) << name(b);
    EXPECT_GT(f.confidence[i], 0.0f);
    EXPECT_LT(f.confidence[i], 0.34f);  // one direction of three
    // Bouguet's rule instead: the whole window is singular, so no flow.
    p.apertureNormalFlow = false;
    auto z = lucasKanade3D(I, J, p, b);
    EXPECT_EQ(z.displacementMm[3 * i], 0.0f) << name(b);
    EXPECT_EQ(z.confidence[i], 0.0f);
  }
}

TEST(LucasKanade3D, SmoothnessCarriesThroughPlaneMotionIntoSlicesThatCannotSeeIt) {
  // As in a mid-ventricle: slices 4-7 do not change along z, so a window
  // there cannot observe the 2 mm through-plane shift that the slices
  // above and below show. Plain LK leaves z at 0 there; the combined
  // local-global term carries it in from the observable slices.
  auto along = [](double z) { return 0.03 * (std::min(z, 28.0) + std::max(z - 60.0, 0.0)); };
  auto f = [&](double x, double y, double z) { return 0.5 + 0.2 * std::sin(x * 0.5 + 0.2 * y) * std::cos(y * 0.45) + along(z); };
  const double dz = 2.0;
  auto I = makeVolume({48, 48, 12}, {1.4, 1.4, 8}, f);
  auto J = makeVolume({48, 48, 12}, {1.4, 1.4, 8}, [&](double x, double y, double z) { return f(x, y, z - dz); });
  auto midZError = [&](const PairFlow& r) {
    std::vector<double> e;
    for (size_t z = 4; z < 8; ++z)
      for (size_t y = 12; y < 36; ++y)
        for (size_t x = 12; x < 36; ++x) e.push_back(std::abs(r.displacementMm[3 * ((z * 48 + y) * 48 + x) + 2] - dz));
    std::nth_element(e.begin(), e.begin() + long(e.size() / 2), e.end());
    return e[e.size() / 2];
  };
  for (Backend b : backends()) {
    FlowParams local;
    local.smoothness = 0;
    const double plain = midZError(lucasKanade3D(I, J, local, b));
    // The term on every level, with 3-slice windows, as before real hearts
    // judged the defaults. (The defaults, chosen on
    // real hearts, smooth coarse levels only and look in-plane at the
    // finest: they carry less here; see docs/BENCHMARKS.md.)
    const FlowParams clg = FlowParams::previousDefault();
    auto r = lucasKanade3D(I, J, clg, b);
    expectFinite(r);
    const double regularised = midZError(r);
    EXPECT_GT(plain, 1.5) << name(b);           // unobservable: nearly the whole shift is missed
    EXPECT_LT(regularised, 0.25) << name(b);
    std::printf("%s: mid-slice z error plain %.3f mm, with smoothness %.3f mm\n", name(b), plain, regularised);
  }
}

TEST(LucasKanade3D, AThickSliceFinestLevelSolvesInPlaneAndKeepsTheCoarserThroughPlaneMotion) {
  // Thick slices: coarse anatomy that does not change along z, and a fine
  // in-plane pattern (wavelength 3 voxels: the coarse level's smoothing all
  // but removes it) whose strength varies along z and moves 2 mm through
  // the plane. Only the finest level sees that motion. Solving in-plane
  // (the default), it leaves z to the coarser level, which saw none.
  EXPECT_TRUE(solvesInPlane(FlowParams{}, 0, 2, {1.4, 1.4, 8}));
  EXPECT_FALSE(solvesInPlane(FlowParams{}, 1, 2, {1.4, 1.4, 8}));    // coarse levels look across three slices
  EXPECT_FALSE(solvesInPlane(FlowParams{}, 0, 1, {1.4, 1.4, 8}));    // with no coarser level z would never be solved
  EXPECT_FALSE(solvesInPlane(FlowParams{}, 0, 2, {1.4, 1.4, 2.0}));  // slices close enough for a 3-slice window
  FlowParams bouguet;
  bouguet.apertureNormalFlow = false;
  EXPECT_FALSE(solvesInPlane(bouguet, 0, 2, {1.4, 1.4, 8}));         // all three directions or none: z must be solvable
  EXPECT_EQ(gradientSpacingZ(FlowParams{}, 0, 2, {1.4, 1.4, 8}), 0.0);
  EXPECT_EQ(gradientSpacingZ(FlowParams{}, 1, 2, {2.8, 2.8, 8}), 8.0);
  const double k = 2 * M_PI / (3 * 1.4), dz = 2.0;
  auto f = [&](double x, double y, double z, double shift) {
    return 0.5 + 0.2 * std::sin(0.3 * x + 0.1 * y) * std::cos(0.25 * y) + 0.15 * std::sin(k * x) * std::sin(k * y) * (0.5 + 0.5 * std::cos(0.2 * (z - shift)));
  };
  auto I = makeVolume({48, 48, 12}, {1.4, 1.4, 8}, [&](double x, double y, double z) { return f(x, y, z, 0); });
  auto J = makeVolume({48, 48, 12}, {1.4, 1.4, 8}, [&](double x, double y, double z) { return f(x, y, z, dz); });
  auto medianAbsZ = [&](const PairFlow& r) {
    std::vector<double> e;
    for (size_t z = 3; z < 9; ++z)
      for (size_t y = 12; y < 36; ++y)
        for (size_t x = 12; x < 36; ++x) e.push_back(std::abs(r.displacementMm[3 * ((z * 48 + y) * 48 + x) + 2]));
    std::nth_element(e.begin(), e.begin() + long(e.size() / 2), e.end());
    return e[e.size() / 2];
  };
  for (Backend b : backends()) {
    FlowParams p;
    p.medianFilter = false;
    p.minEigenRatio = 1e-4;  // z varies slowly beside the fine in-plane pattern: let the finest level see it
    p.minEigenvalue = 1e-6;
    p.finestInPlane = false;
    const double solved = medianAbsZ(lucasKanade3D(I, J, p, b));
    p.finestInPlane = true;
    auto r = lucasKanade3D(I, J, p, b);
    expectFinite(r);
    const double kept = medianAbsZ(r);
    std::printf("%s: median |z| where only the finest level sees the %.1f mm shift: solving z %.3f mm, in-plane %.3f mm\n", name(b), dz, solved, kept);
    EXPECT_GT(solved, 0.5 * dz) << name(b);
    EXPECT_LT(kept, 0.1 * dz) << name(b);
    // Coarse anatomy that varies along z and moves with it: the coarser
    // level sees the shift, and the finest level keeps it.
    auto g = [&](double x, double y, double z) { return f(x, y, z, 0) + 0.15 * std::cos(0.15 * z + 0.2 * std::sin(0.1 * x)); };
    auto I2 = makeVolume({48, 48, 12}, {1.4, 1.4, 8}, g);
    auto J2 = makeVolume({48, 48, 12}, {1.4, 1.4, 8}, [&](double x, double y, double z) { return g(x, y, z - dz); });
    const double carried = medianAbsZ(lucasKanade3D(I2, J2, p, b));
    // Plain Lucas-Kanade: the finest level keeps only what it observes, and z as the coarser level found it.
    p.smoothness = 0;
    const double carriedPlain = medianAbsZ(lucasKanade3D(I2, J2, p, b));
    std::printf("%s: the whole anatomy shifted: median |z| %.3f mm (plain Lucas-Kanade %.3f mm)\n", name(b), carried, carriedPlain);
    EXPECT_GT(carried, 0.5 * dz) << name(b);
    EXPECT_GT(carriedPlain, 0.5 * dz) << name(b);
  }
}

TEST(LucasKanade3D, ALevelSolvingZOnThickSlicesTakesOneStep) {
  // A CMR grid of two levels: the coarse one (2.8 x 2.8 x 8 mm) solves z
  // across three slices and steps once; the finest solves in-plane and
  // iterates. Without the in-plane solve the finest level steps once too.
  const FlowParams p;
  EXPECT_EQ(p.iterations, 3);
  EXPECT_EQ(iterationsAt(p, 1, 2, {2.8, 2.8, 8}), 1);
  EXPECT_EQ(iterationsAt(p, 0, 2, {1.4, 1.4, 8}), 3);
  FlowParams solvesZ;
  solvesZ.finestInPlane = false;
  EXPECT_EQ(iterationsAt(solvesZ, 0, 2, {1.4, 1.4, 8}), 1);
  EXPECT_EQ(iterationsAt(p, 0, 2, {1.4, 1.4, 2.0}), 3);  // slices close enough: not thick
  EXPECT_EQ(iterationsAt(p, 1, 2, {2.0, 2.0, 2.0}), 3);  // isotropic
  FlowParams off;
  off.throughPlaneIterations = 0;
  EXPECT_EQ(iterationsAt(off, 1, 2, {2.8, 2.8, 8}), 3);
  FlowParams few;
  few.iterations = 1, few.throughPlaneIterations = 2;
  EXPECT_EQ(iterationsAt(few, 1, 2, {2.8, 2.8, 8}), 1);  // never more than iterations
  FlowParams bad;
  bad.throughPlaneIterations = -1;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  EXPECT_NE(FlowParams{}.key(), off.key());
}

TEST(LucasKanade3D, StaticTissueBesideMotionKeepsNoFlow) {
  // A textured disc moves 2.8 mm; a large block of uniform tissue (a liver)
  // sits still 4 mm from it, both in noise (sigma 0.05, an SNR of 12 in the block). The coarse level's
  // sweeps carry the disc's motion into the block, whose uniform interior
  // gives the finest level nothing to undo that with: without the static
  // test it keeps that motion. With it, windows that did not change beyond
  // noise keep none.
  const double sigma = 0.05, shift = 2.8;
  auto scene = [](double x, double y, double dx) {
    const double disc = std::hypot(x - 28 - dx, y - 45) < 14 ? 0.3 + 0.2 * std::sin(0.9 * (x - dx)) * std::cos(0.8 * y) : 0.0;
    const double block = (x > 46 && x < 130 && y > 6 && y < 84) ? 0.6 : 0.0;
    return 0.1 + disc + block;
  };
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, sigma);
  const std::array<size_t, 3> size{96, 64, 6};
  auto I = makeVolume(size, {1.4, 1.4, 8}, [&](double x, double y, double) { return scene(x, y, 0) + noise(rng); });
  auto J = makeVolume(size, {1.4, 1.4, 8}, [&](double x, double y, double) { return scene(x, y, shift) + noise(rng); });
  auto medianSpeed = [&](const PairFlow& f, bool inBlock) {
    std::vector<double> s;
    for (size_t z = 1; z < 5; ++z)
      for (size_t y = 0; y < size[1]; ++y)
        for (size_t x = 0; x < size[0]; ++x) {
          const double px = double(x) * 1.4, py = double(y) * 1.4;
          const bool block = px > 50 && px < 110 && py > 20 && py < 70;  // its interior, near and far from the disc
          const bool disc = std::hypot(px - 28, py - 45) < 11;
          if (inBlock ? !block : !disc) continue;
          const size_t i = (z * size[1] + y) * size[0] + x;
          s.push_back(inBlock ? std::hypot(f.displacementMm[3 * i], f.displacementMm[3 * i + 1], f.displacementMm[3 * i + 2])
                              : std::hypot(f.displacementMm[3 * i] - shift, f.displacementMm[3 * i + 1], f.displacementMm[3 * i + 2]));
        }
    std::nth_element(s.begin(), s.begin() + long(s.size() / 2), s.end());
    return s[s.size() / 2];
  };
  for (Backend b : backends()) {
    FlowParams p;
    p.noiseSigma = sigma;
    const auto with = lucasKanade3D(I, J, p, b);
    p.staticTest = -1;
    const auto without = lucasKanade3D(I, J, p, b);
    expectFinite(with);
    std::printf("%s: block median |v| %.3f mm with the static test, %.3f without; disc error %.3f / %.3f mm\n", name(b), medianSpeed(with, true),
                medianSpeed(without, true), medianSpeed(with, false), medianSpeed(without, false));
    EXPECT_GT(medianSpeed(without, true), 0.1) << name(b);  // the leak the test is for
    EXPECT_LT(medianSpeed(with, true), 0.02) << name(b);
    EXPECT_LT(medianSpeed(with, false), 0.3) << name(b);     // the moving disc keeps its motion
  }
}

TEST(LucasKanade3D, NonFiniteInputIsSanitisedWithAWarning) {
  auto I = makeVolume({24, 24, 6}, {1, 1, 2}, texture);
  auto J = makeVolume({24, 24, 6}, {1, 1, 2}, [](double x, double y, double z) { return texture(x - 0.3, y, z); });
  I.data[100] = NAN;
  J.data[200] = INFINITY;
  J.data[201] = -INFINITY;
  for (Backend b : backends()) {
    auto f = lucasKanade3D(I, J, small(), b);
    expectFinite(f);
    ASSERT_EQ(f.warnings.size(), 1u);
    EXPECT_NE(f.warnings[0].find("3 non-finite input voxels"), std::string::npos) << f.warnings[0];
  }
}

TEST(LucasKanade3D, ThinOddAndTinyVolumes) {
  for (auto size : {std::array<size_t, 3>{37, 23, 1}, std::array<size_t, 3>{37, 23, 2}, std::array<size_t, 3>{13, 7, 5},
                    std::array<size_t, 3>{1, 1, 1}, std::array<size_t, 3>{3, 1, 2}}) {
    auto I = makeVolume(size, {1, 1, 1}, texture);
    auto J = makeVolume(size, {1, 1, 1}, [](double x, double y, double z) { return texture(x - 0.25, y + 0.15, z); });
    for (Backend b : backends()) {
      auto f = lucasKanade3D(I, J, FlowParams{}, b);
      expectFinite(f);
      if (size[2] == 1) {
        for (size_t i = 0; i < I.count(); ++i) ASSERT_EQ(f.displacementMm[3 * i + 2], 0.0f);  // nothing to see along z
      }
      if (size[0] == 37) {  // a real in-plane image: the translation comes back in-plane
        const size_t i = (0 * 23 + 11) * 37 + 18;
        EXPECT_NEAR(f.displacementMm[3 * i], 0.25, 0.05) << name(b) << " nz=" << size[2];
        EXPECT_NEAR(f.displacementMm[3 * i + 1], -0.15, 0.05) << name(b) << " nz=" << size[2];
      }
    }
  }
}

TEST(LucasKanade3D, RunsAreBitIdentical) {
  auto I = makeVolume({40, 36, 10}, {1.4, 1.4, 8}, texture);
  auto J = makeVolume({40, 36, 10}, {1.4, 1.4, 8}, [](double x, double y, double z) { return texture(x - 0.7, y + 0.3, z - 0.5); });
  for (Backend b : backends()) {
    auto a = lucasKanade3D(I, J, FlowParams{}, b), c = lucasKanade3D(I, J, FlowParams{}, b);
    EXPECT_EQ(std::memcmp(a.displacementMm.data(), c.displacementMm.data(), a.displacementMm.size() * 4), 0) << name(b);
    EXPECT_EQ(std::memcmp(a.confidence.data(), c.confidence.data(), a.confidence.size() * 4), 0) << name(b);
  }
}

TEST(LucasKanade3D, IntensityScaleDoesNotChangeStudyMotion) {
  phantom::Scene s = phantom::parseScene(R"({"grid":{"size":[64,64,6],"spacingMm":[2.8,2.8,8],"phases":3},"effects":[{"type":"ricianNoise","snr":30}]})", "s.json");
  const auto ph = phantom::simulatePhantom(s);
  const auto base = estimateMotion(ph.image, FlowParams{});
  for (float k : {1e-6f, 1e6f}) {
    Cine4D scaled = ph.image;
    const size_t n = scaled.geometry().voxelsPerPhase() * 3;
    for (size_t i = 0; i < n; ++i) scaled.voxels()[i] *= k;
    const auto m = estimateMotion(scaled, FlowParams{});
    double worst = 0;
    for (size_t i = 0; i < m.field.data.size(); ++i) worst = std::max(worst, double(std::abs(m.field.data[i] - base.field.data[i])));
    EXPECT_LT(worst, 1e-3) << "scale " << k;  // float rounding of the normalisation only
  }
}

TEST(LucasKanade3D, StudyMotionIsCyclicAndCancellable) {
  phantom::Scene s = phantom::parseScene(R"({"grid":{"size":[96,96,8],"spacingMm":[2.0,2.0,8],"phases":10}})", "s.json");
  const auto ph = phantom::simulatePhantom(s);
  std::vector<std::string> seen;
  Progress p([&](double, const std::string& what) { seen.push_back(what); });
  const auto m = estimateMotion(ph.image, FlowParams{}, p);
  EXPECT_EQ(m.field.geometry.size[3], 10u);
  EXPECT_EQ(m.unsolved.size(), 10u);
  EXPECT_NE(std::find(seen.begin(), seen.end(), "motion: phase 10 of 10"), seen.end());
  // Per pair: mean myocardial end-point error against the truth, and the
  // error of a zero field. The last field carries phase 9 onto phase 0 (the
  // cycle is periodic) and must be as good as the others.
  std::vector<double> err, zero;
  const size_t n = ph.image.geometry().voxelsPerPhase();
  for (size_t t = 0; t < 10; ++t) {
    double e = 0, z = 0;
    size_t k = 0;
    for (size_t i = 0; i < n; ++i)
      if (ph.labelsOf(t)[i] == 2) {
        const float* u = ph.displacement.phase(t) + 3 * i;
        const float* v = m.field.phase(t) + 3 * i;
        e += std::hypot(u[0] - v[0], u[1] - v[1], u[2] - v[2]);
        z += std::hypot(u[0], u[1], u[2]);
        ++k;
      }
    err.push_back(e / double(k));
    zero.push_back(z / double(k));
  }
  double others = 0;
  for (size_t t = 0; t < 9; ++t) others += err[t] / 9;
  double all = 0, none = 0;
  for (size_t t = 0; t < 10; ++t) {
    std::printf("pair %zu: error %.3f mm, zero field %.3f mm\n", t, err[t], zero[t]);
    all += err[t], none += zero[t];
  }
  // Over the cycle the flow beats no motion by far (0.38 of its error here);
  // pairs with well under a voxel of motion (2 mm voxels here) may not, but
  // the wrap pair must (0.64 here), and be no worse than the rest.
  EXPECT_LT(all, 0.5 * none);
  EXPECT_LT(err[9], 0.8 * zero[9]) << "wrap-around pair vs no motion";
  EXPECT_LT(err[9], 1.5 * others) << "wrap-around pair vs the rest";
  // Before the cycle is closed, it is exactly the flow of phase 9 onto phase 0.
  FlowParams open;
  open.cycleClosure = false;
  const auto raw = estimateMotion(ph.image, open);
  const auto scale = robustScale(ph.image);
  const auto wrap = lucasKanade3D(phaseVolume(ph.image, 9, scale), phaseVolume(ph.image, 0, scale), open);
  EXPECT_EQ(std::memcmp(wrap.displacementMm.data(), raw.field.phase(9), n * 12), 0);
  Progress cancel;
  cancel.cancel();
  EXPECT_THROW(estimateMotion(ph.image, FlowParams{}, cancel), Cancelled);
}

class OpenCLMatchesReference : public ::testing::TestWithParam<std::string> {};

TEST_P(OpenCLMatchesReference, OnPhantomScene) {
  if (!haveOpenCL()) GTEST_SKIP() << "no OpenCL device: " << ocl::Context::unavailableReason();
  const auto ph = phantom::simulatePhantom(phantom::loadScene(GetParam()));
  const auto scale = robustScale(ph.image);
  const auto I = phaseVolume(ph.image, 4, scale), J = phaseVolume(ph.image, 5, scale);
  const auto a = lucasKanade3D(I, J, FlowParams{}, Backend::OpenCL);
  const auto b = lucasKanade3D(I, J, FlowParams{}, Backend::Reference);
  std::vector<double> d;
  for (size_t i = 0; i < I.count(); ++i)
    d.push_back(std::hypot(a.displacementMm[3 * i] - b.displacementMm[3 * i], a.displacementMm[3 * i + 1] - b.displacementMm[3 * i + 1],
                           a.displacementMm[3 * i + 2] - b.displacementMm[3 * i + 2]));
  std::sort(d.begin(), d.end());
  const double p999 = d[size_t(0.999 * double(d.size() - 1))];
  // Float kernels against double loops: the same steps, rounding apart. A
  // voxel whose eigenvalue sits at the threshold may flip, hence the 99.9th
  // percentile rather than the maximum.
  EXPECT_LT(p999, 1e-3) << GetParam() << ": max " << d.back();
  EXPECT_LT(double(std::max(a.unsolved, b.unsolved) - std::min(a.unsolved, b.unsolved)), 1e-3 * double(I.count()));
  std::printf("%s: OpenCL vs reference |dv| median %.2e, 99.9%% %.2e, max %.2e mm\n", GetParam().c_str(), d[d.size() / 2], p999, d.back());
}

INSTANTIATE_TEST_SUITE_P(Scenes, OpenCLMatchesReference,
                         ::testing::Values("clean", "noisy", "strain-intensity", "distractors", "through-plane", "hard"),
                         [](const auto& info) {
                           std::string s = info.param;
                           for (auto& c : s)
                             if (c == '-') c = '_';
                           return s;
                         });

// The solve takes four voxels per work item: grids whose levels are not
// multiples of four (61 x 45 x 7, coarse 31 x 23 x 7) exercise the last,
// partial group; the grad-I form (no symmetric gradient) solves its tensor
// once per level on another path. Both agree with the reference as the
// phantom scenes do. A voxel whose last update sits at the stopping
// threshold (epsilonMm) may take one step more in one implementation than
// in the other, so a single voxel may differ by up to that step; with the
// threshold at 1e-6 mm every voxel agrees to rounding.
TEST(OpenCLMatchesReference, OnOddGridsAndWithoutTheSymmetricGradient) {
  if (!haveOpenCL()) GTEST_SKIP() << "no OpenCL device: " << ocl::Context::unavailableReason();
  const auto ph = phantom::simulatePhantom(phantom::loadScene("noisy"));
  const auto scale = robustScale(ph.image);
  const auto A = phaseVolume(ph.image, 4, scale), B = phaseVolume(ph.image, 5, scale);
  // A block round the heart, odd in every axis.
  auto crop = [](const Volume& v) {
    Volume c;
    c.size = {61, 45, 7};
    c.spacingMm = v.spacingMm;
    const size_t x0 = v.size[0] / 2 - 30, y0 = v.size[1] / 2 - 22, z0 = 2;
    for (size_t z = 0; z < c.size[2]; ++z)
      for (size_t y = 0; y < c.size[1]; ++y)
        for (size_t x = 0; x < c.size[0]; ++x) c.data.push_back(v.data[((z0 + z) * v.size[1] + y0 + y) * v.size[0] + x0 + x]);
    return c;
  };
  const Volume I = crop(A), J = crop(B);
  ASSERT_EQ(I.count() % 4, 3u);
  FlowParams grad;
  grad.symmetricGradient = false;
  FlowParams toConvergence, gradToConvergence = grad;
  toConvergence.epsilonMm = gradToConvergence.epsilonMm = 1e-6;
  for (const FlowParams& p : {FlowParams{}, grad, toConvergence, gradToConvergence}) {
    const auto a = lucasKanade3D(I, J, p, Backend::OpenCL), b = lucasKanade3D(I, J, p, Backend::Reference);
    std::vector<double> d;
    for (size_t i = 0; i < I.count(); ++i)
      d.push_back(std::hypot(a.displacementMm[3 * i] - b.displacementMm[3 * i], a.displacementMm[3 * i + 1] - b.displacementMm[3 * i + 1],
                             a.displacementMm[3 * i + 2] - b.displacementMm[3 * i + 2]));
    double maxConf = 0;
    for (size_t i = 0; i < I.count(); ++i) maxConf = std::max(maxConf, double(std::abs(a.confidence[i] - b.confidence[i])));
    std::sort(d.begin(), d.end());
    const double p999 = d[size_t(0.999 * double(d.size() - 1))];
    std::printf("%s gradient, 61 x 45 x 7: |dv| 99.9%% %.2e, max %.2e mm; confidence max difference %.2e; moving voxels %.0f%%\n",
                p.symmetricGradient ? "symmetric" : "grad I", p999, d.back(), maxConf,
                100.0 * double(std::count_if(b.displacementMm.begin(), b.displacementMm.end(), [](float v) { return std::abs(v) > 0.05f; })) / double(3 * I.count()));
    EXPECT_LT(p999, 1e-3);
    EXPECT_LT(maxConf, 1e-3);
    EXPECT_LE(std::max(a.unsolved, b.unsolved) - std::min(a.unsolved, b.unsolved), I.count() / 1000 + 1);
    // Every voxel, those of the partial groups included (on this block no
    // eigenvalue sits at a threshold: beyond the stopping step, the largest
    // difference is rounding).
    EXPECT_LT(d.back(), std::max(1e-3, p.epsilonMm));
    if (p.epsilonMm < 1e-3) {
      EXPECT_LT(d.back(), 1e-4);
    }
    for (size_t i = I.count() - 3; i < I.count(); ++i) EXPECT_NEAR(a.confidence[i], b.confidence[i], 1e-4) << "voxel " << i;
  }
}

// The median of the finished field: an outlier goes, a motion edge stays
// where it is, a voxel with no confidence keeps its value, and the windows
// are clipped at the image's edges (an even count takes the upper middle value).
TEST(MedianFilter, RemovesAnOutlierKeepsAMotionEdgeAndClipsAtTheBorder) {
  const std::array<size_t, 3> size{12, 10, 2};
  const size_t n = size[0] * size[1] * size[2];
  std::vector<float> v(3 * n, 0.0f), conf(n, 1.0f);
  auto at = [&](size_t x, size_t y, size_t z) { return (z * size[1] + y) * size[0] + x; };
  for (size_t z = 0; z < 2; ++z)
    for (size_t y = 0; y < 10; ++y)
      for (size_t x = 0; x < 6; ++x) v[3 * at(x, y, z)] = 1.0f;  // x < 6 moves 1 mm along x, the rest is still
  v[3 * at(3, 4, 0)] = 9.0f, v[3 * at(3, 4, 0) + 1] = -9.0f;   // an outlier
  v[3 * at(9, 8, 1) + 2] = 5.0f, conf[at(9, 8, 1)] = 0.0f;       // no confidence: kept, but counts for its neighbours
  std::vector<std::vector<float>> results;
  results.push_back(v);
  medianFilterReference(results.back(), conf, size);
  if (haveOpenCL()) {
    results.push_back(v);
    medianFilterOpenCL(results.back(), conf, size);
  } else {
    test::openCLHalfSkipped(ocl::Context::unavailableReason());
  }
  for (const auto& r : results) {
    EXPECT_EQ(r[3 * at(3, 4, 0)], 1.0f);
    EXPECT_EQ(r[3 * at(3, 4, 0) + 1], 0.0f);
    for (size_t z = 0; z < 2; ++z)
      for (size_t y = 0; y < 10; ++y)
        for (size_t x = 0; x < 12; ++x) ASSERT_EQ(r[3 * at(x, y, z)], x < 6 ? 1.0f : 0.0f) << x << "," << y << "," << z;
    EXPECT_EQ(r[3 * at(9, 8, 1) + 2], 5.0f);
  }
  if (results.size() == 2) {
    EXPECT_EQ(results[0], results[1]);
  }
  // 2 x 2 x 1, x-components {0, 1} over {2, 3}: along x the upper middles are 1 and 3, then along y 3.
  std::vector<float> tiny{0, 0, 0, 1, 0, 0, 2, 0, 0, 3, 0, 0}, tinyConf(4, 1.0f);
  auto tinyRef = tiny;
  medianFilterReference(tinyRef, tinyConf, {2, 2, 1});
  for (size_t i = 0; i < 4; ++i) EXPECT_EQ(tinyRef[3 * i], 3.0f);
  if (haveOpenCL()) {
    auto tinyCl = tiny;
    medianFilterOpenCL(tinyCl, tinyConf, {2, 2, 1});
    EXPECT_EQ(tinyCl, tinyRef);
  }
}

// The kernel and its twin select the same values on a random field, borders and all.
TEST(MedianFilter, OpenCLSelectsWhatTheReferenceSelects) {
  if (!haveOpenCL()) GTEST_SKIP() << "no OpenCL device: " << ocl::Context::unavailableReason();
  const std::array<size_t, 3> size{31, 17, 3};
  const size_t n = size[0] * size[1] * size[2];
  std::mt19937 rng(7);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<float> v(3 * n), conf(n);
  for (auto& x : v) x = std::round(g(rng) * 4) / 4;  // ties on purpose
  for (auto& c : conf) c = rng() % 5 == 0 ? 0.0f : 1.0f;
  auto ref = v, cl = v;
  medianFilterReference(ref, conf, size);
  medianFilterOpenCL(cl, conf, size);
  EXPECT_EQ(ref, cl);
  EXPECT_NE(ref, v);
}

// A pair's second volume keeps its pyramid for the next pair: reused where
// that pair's first volume is the same, built afresh where it differs, even
// by one voxel; either way the flow is the flow of a first pair, bit for bit.
TEST(LucasKanade3D, ThePyramidKeptFromTheLastPairIsUsedOnlyForTheSameVolume) {
  if (!haveOpenCL()) GTEST_SKIP() << ocl::Context::unavailableReason();
  auto shifted = [](double dx) {
    return makeVolume({32, 32, 12}, {1, 1, 2}, [dx](double x, double y, double z) { return blobs(x - dx, y + 0.5 * dx, z); });
  };
  const Volume A = shifted(0), B = shifted(0.6), C = shifted(1.1), other = shifted(2.0);
  Volume nearlyB = B;
  nearlyB.data[nearlyB.data.size() / 2] += 0.25f;
  auto same = [](const PairFlow& a, const PairFlow& b) {
    return a.displacementMm.size() == b.displacementMm.size() &&
           std::memcmp(a.displacementMm.data(), b.displacementMm.data(), a.displacementMm.size() * sizeof(float)) == 0 &&
           std::memcmp(a.confidence.data(), b.confidence.data(), a.confidence.size() * sizeof(float)) == 0 && a.unsolved == b.unsolved;
  };
  const FlowParams p;
  (void)lucasKanade3D(A, other, p, Backend::OpenCL);  // keeps the pyramid of `other`
  const PairFlow first = lucasKanade3D(B, C, p, Backend::OpenCL);
  (void)lucasKanade3D(A, B, p, Backend::OpenCL);  // keeps B's
  EXPECT_TRUE(same(lucasKanade3D(B, C, p, Backend::OpenCL), first));  // B's pyramid reused
  (void)lucasKanade3D(A, B, p, Backend::OpenCL);
  const PairFlow changed = lucasKanade3D(nearlyB, C, p, Backend::OpenCL);  // not B: built afresh
  (void)lucasKanade3D(A, other, p, Backend::OpenCL);
  EXPECT_TRUE(same(changed, lucasKanade3D(nearlyB, C, p, Backend::OpenCL)));
  EXPECT_FALSE(same(changed, first));  // the voxel that differs does change the flow
}

TEST(LucasKanade3D, TheInPlaneWindowIsAWidthInMillimetres) {
  FlowParams p;
  // 17.5 mm: 13 pixels at the 1.29-1.4 mm of the shared series and the phantom, 7 at twice that.
  for (double h : {1.289, 1.367, 1.4}) EXPECT_EQ(p.windowVoxelsFor({h, h, 8.0}), (std::array<int, 3>{13, 13, 3})) << h;
  EXPECT_EQ(p.windowVoxelsFor({2.578, 2.734, 8.0}), (std::array<int, 3>{7, 7, 3}));
  EXPECT_EQ(p.windowVoxelsFor({0.1, 20.0, 8.0}), (std::array<int, 3>{31, 3, 3}));  // clamped, and odd
  FlowParams explicitVoxels = p;
  explicitVoxels.windowVoxels = {13, 13, 3};
  EXPECT_EQ(explicitVoxels.windowVoxelsFor({2.7, 2.7, 8.0}), explicitVoxels.windowVoxels);  // given in voxels: kept
  EXPECT_EQ(p.resolvedFor({1.4, 1.4, 8.0}).windowVoxels, explicitVoxels.windowVoxels);
  for (double mm : {0.0, -5.0, std::nan(""), 1e9}) {
    FlowParams bad = p;
    bad.windowMm = mm;
    EXPECT_THROW(bad.validate(), std::invalid_argument) << mm;
  }
  EXPECT_NE(p.key(), explicitVoxels.key());
  // Flow runs with the resolved window: on a 1.4 mm grid the same bits as 13 x 13 named in voxels, on a
  // 2.8 mm grid the bits of 7 x 7 (6.25 pixels), not those of 13 x 13.
  auto I = makeVolume({48, 48, 6}, {1.4, 1.4, 8.0}, texture);
  auto J = makeVolume({48, 48, 6}, {1.4, 1.4, 8.0}, [](double x, double y, double z) { return texture(x - 0.4, y + 0.3, z); });
  for (Backend b : backends()) {
    EXPECT_EQ(lucasKanade3D(I, J, p, b).displacementMm, lucasKanade3D(I, J, explicitVoxels, b).displacementMm) << name(b);
    Volume I2 = I, J2 = J;
    I2.spacingMm = J2.spacingMm = {2.8, 2.8, 8.0};
    FlowParams seven = explicitVoxels;
    seven.windowVoxels = {7, 7, 3};
    const auto coarse = lucasKanade3D(I2, J2, p, b).displacementMm;
    EXPECT_EQ(coarse, lucasKanade3D(I2, J2, seven, b).displacementMm) << name(b);
    EXPECT_NE(coarse, lucasKanade3D(I2, J2, explicitVoxels, b).displacementMm) << name(b);
  }
}
