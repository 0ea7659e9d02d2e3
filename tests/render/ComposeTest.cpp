#include "Compose.h"
#include "ComposeDetail.h"
#include "OpenCLContext.h"
#include "TestData.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <random>

using namespace motiontf::render;

namespace {

bool haveCL() { return motiontf::ocl::Context::shared() && detail::openCLComposeAvailable(); }

using Reverser = std::function<ReverseBuffer(const std::vector<float>&, int, int, double, std::span<const float>)>;

// Both implementations; called with no opacity, every vector counts once.
std::vector<std::pair<const char*, std::function<ReverseBuffer(const std::vector<float>&, int, int, double)>>> reversers() {
  std::vector<std::pair<const char*, std::function<ReverseBuffer(const std::vector<float>&, int, int, double)>>> r{
      {"reference", [](const std::vector<float>& m, int w, int h, double R) { return reverseMotionReference(m, w, h, R); }}};
  if (haveCL()) r.push_back({"OpenCL", [](const std::vector<float>& m, int w, int h, double R) { return reverseMotionOpenCL(m, w, h, R); }});
  else motiontf::test::openCLHalfSkipped("no OpenCL device with 64-bit atomics");
  return r;
}

std::vector<std::pair<const char*, Reverser>> weightedReversers() {
  std::vector<std::pair<const char*, Reverser>> r{{"reference", reverseMotionReference}};
  if (haveCL()) r.push_back({"OpenCL", reverseMotionOpenCL});
  else motiontf::test::openCLHalfSkipped("no OpenCL device with 64-bit atomics");
  return r;
}

std::vector<float> filledMotion(int w, int h, float vx, float vy) {
  std::vector<float> m(size_t(w) * size_t(h) * 2);
  for (size_t i = 0; i < m.size(); i += 2) m[i] = vx, m[i + 1] = vy;
  return m;
}

void expectFinite(const std::vector<float>& v) {
  for (float x : v) ASSERT_TRUE(std::isfinite(x));
}

FrameBuffers frame(int w, int h, const std::function<float(int, int, int)>& colour, float vx, float vy) {
  FrameBuffers f;
  f.width = w, f.height = h;
  f.colour.resize(size_t(w) * size_t(h) * 4);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 4; ++c) f.colour[4 * size_t(y * w + x) + size_t(c)] = colour(x, y, c);
  f.motion = filledMotion(w, h, vx, vy);
  return f;
}

} // namespace

TEST(ReverseBuffer, UniformMotionIsExactlyNegatedAwayFromBorders) {
  const int w = 64, h = 48;
  for (auto [vx, vy] : {std::pair{2.5f, -1.25f}, std::pair{-3.0f, 4.0f}, std::pair{0.375f, 0.0f}})
    for (auto [name, rev] : reversers()) {
      const ReverseBuffer r = rev(filledMotion(w, h, vx, vy), w, h, 0);
      for (int y = 8; y < h - 8; ++y)
        for (int x = 8; x < w - 8; ++x) {
          const size_t i = size_t(y * w + x);
          ASSERT_EQ(r.r[2 * i], -vx) << name << " at " << x << "," << y;
          ASSERT_EQ(r.r[2 * i + 1], -vy) << name;
          ASSERT_TRUE(r.filled[i]);
        }
      EXPECT_EQ(r.radiusPx, std::ceil(std::hypot(vx, vy))) << "window from the largest vector";
    }
}

TEST(ReverseBuffer, OneVectorScattersWhereItLandsAndFillsItsWindow) {
  const int w = 40, h = 30;
  std::vector<float> m(size_t(w * h * 2), NAN);  // non-finite: dropped
  const int x = 10, y = 12;
  m[2 * size_t(y * w + x)] = 6.4f, m[2 * size_t(y * w + x) + 1] = -2.6f;  // lands at (16, 9)
  for (auto [name, rev] : reversers()) {
    const ReverseBuffer r = rev(m, w, h, 4.0);
    size_t filled = 0;
    for (auto f : r.filled) filled += f;
    EXPECT_EQ(filled, 1u) << name;
    const size_t l = size_t(9 * w + 16);
    EXPECT_TRUE(r.filled[l]) << name;
    EXPECT_NEAR(r.r[2 * l], -6.4f, 1.0 / 512) << "fixed point: 1/256 px";
    EXPECT_NEAR(r.r[2 * l + 1], 2.6f, 1.0 / 512);
    // A hole 3 px away takes the one neighbour's vector; one 4 px away (u = 1) or beyond gets 0.
    EXPECT_EQ(r.r[2 * size_t(9 * w + 19)], r.r[2 * l]) << name;
    EXPECT_EQ(r.r[2 * size_t(9 * w + 20)], 0.0f) << name;
    EXPECT_EQ(r.r[2 * size_t(20 * w + 30)], 0.0f) << name;
    expectFinite(r.r);
  }
}

TEST(ReverseBuffer, CollisionsAverageAndHolesTakeTheEpanechnikovMean) {
  const int w = 32, h = 32;
  std::vector<float> m(size_t(w * h * 2), NAN);
  auto put = [&](int x, int y, float vx, float vy) { m[2 * size_t(y * w + x)] = vx, m[2 * size_t(y * w + x) + 1] = vy; };
  put(5, 5, 5, 5);    // lands (10, 10)
  put(12, 10, -2, 0); // lands (10, 10) as well
  put(10, 16, 4, -1); // lands (14, 15)
  const double R = 6;
  for (auto [name, rev] : reversers()) {
    const ReverseBuffer r = rev(m, w, h, R);
    const size_t a = size_t(10 * w + 10), b = size_t(15 * w + 14);
    EXPECT_FLOAT_EQ(r.r[2 * a], -(5.0f - 2.0f) / 2) << name;
    EXPECT_FLOAT_EQ(r.r[2 * a + 1], -(5.0f + 0.0f) / 2) << name;
    // The hole at (12, 13): distances to (10,10) and (14,15) are sqrt(13) and sqrt(8).
    const double ka = 0.75 * (1 - 13.0 / (R * R)), kb = 0.75 * (1 - 8.0 / (R * R));
    const size_t hole = size_t(13 * w + 12);
    EXPECT_FALSE(r.filled[hole]);
    EXPECT_NEAR(r.r[2 * hole], (ka * r.r[2 * a] + kb * r.r[2 * b]) / (ka + kb), 1e-6) << name;
    EXPECT_NEAR(r.r[2 * hole + 1], (ka * r.r[2 * a + 1] + kb * r.r[2 * b + 1]) / (ka + kb), 1e-6) << name;
  }
}

TEST(ReverseBuffer, HostileInputStaysFinite) {
  for (auto [name, rev] : reversers()) {
    EXPECT_TRUE(rev({}, 0, 0, 0).r.empty()) << name;
    EXPECT_TRUE(rev({}, 0, 5, 0).r.empty()) << name;
    std::vector<float> m = filledMotion(17, 9, 1e30f, -1e30f);
    m[0] = INFINITY, m[3] = NAN, m[10] = 70000.0f, m[20] = -5e4f;
    const ReverseBuffer r = rev(m, 17, 9, 0);
    expectFinite(r.r);
    EXPECT_THROW(rev(std::vector<float>(3), 2, 2, 0), std::invalid_argument);
  }
  // Zero-size frames and NaN motion through the whole queue.
  for (auto backend : {Composer::Backend::Reference, Composer::Backend::OpenCL}) {
    if (backend == Composer::Backend::OpenCL && !haveCL()) {
      motiontf::test::openCLHalfSkipped("no OpenCL device with 64-bit atomics");
      continue;
    }
    Composer empty({}, backend);
    for (size_t t = 0; t < 3; ++t) EXPECT_TRUE(empty.push(FrameBuffers{}, {"s", "d", "c", t, 25}).empty());
    Composer nan({}, backend);
    for (size_t t = 0; t < 5; ++t) {
      FrameBuffers f = frame(20, 10, [](int x, int, int) { return float(x) / 20; }, NAN, INFINITY);
      if (t % 2) std::fill(f.motion.begin(), f.motion.end(), 3e38f);
      expectFinite(nan.push(f, {"s", "d", "c", t, 25}));
    }
  }
}

TEST(MotionChain, WeightsSumToOneInEveryQueueState) {
  for (int n : {1, 2, 4, 6, 16}) {
    ComposeSettings s;
    s.history = n;
    for (size_t k = 1; k <= size_t(n); ++k) {
      const auto w = chainWeights(s, k);
      ASSERT_EQ(w.size(), k);
      double sum = 0;
      for (size_t i = 0; i < k; ++i) {
        sum += w[i];
        if (i) EXPECT_LT(w[i], w[i - 1]) << "recent frames weigh more";
      }
      EXPECT_NEAR(sum, 1.0, 1e-15);
    }
  }
  ComposeSettings c;
  c.weights = {4, 3, 2, 1};
  const auto w = chainWeights(c, 2);
  EXPECT_DOUBLE_EQ(w[0], 4.0 / 7);
  EXPECT_DOUBLE_EQ(w[1], 3.0 / 7);
  c.weights = {0, 1, 1, 1};
  EXPECT_THROW(c.validate(), std::invalid_argument);
}

TEST(MotionChain, StaticSceneReturnsTheCurrentFrameUnchanged) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0, 1);
  std::vector<float> pattern(64 * 48 * 4);
  for (float& p : pattern) p = u(rng);
  for (auto backend : {Composer::Backend::Reference, Composer::Backend::OpenCL}) {
    if (backend == Composer::Backend::OpenCL && !haveCL()) {
      motiontf::test::openCLHalfSkipped("no OpenCL device with 64-bit atomics");
      continue;
    }
    Composer comp({}, backend);
    for (size_t t = 0; t < 6; ++t) {
      FrameBuffers f = frame(64, 48, [&](int x, int y, int c) { return pattern[4 * size_t(y * 64 + x) + size_t(c)]; }, 0, 0);
      const auto out = comp.push(f, {"study", "design", "camera", t, 25});
      ASSERT_EQ(std::memcmp(out.data(), f.colour.data(), out.size() * 4), 0) << "t=" << t;
    }
    EXPECT_EQ(comp.queued(), 4u);
  }
}

TEST(MotionChain, FollowsMotionAndAveragesNoiseAway) {
  // A texture moving with a known screen motion (random directions and
  // speeds of 0.5-2 px per frame) with per-frame noise: the chain brings the
  // past frames into register, so the composed frame is closer to the clean
  // texture than the raw one, and much closer than blending without
  // following the motion (by a quarter from 1 px per frame, a tenth below).
  const int w = 96, h = 64;
  auto clean = [](double x, double y) { return 0.5 + 0.3 * std::sin(0.35 * x) * std::cos(0.28 * y); };
  std::mt19937 rng(9);
  std::normal_distribution<float> noise(0, 0.08f);
  std::uniform_real_distribution<double> u(0, 1);
  for (int run = 0; run < 4; ++run) {
    const double speed = run == 0 ? 1.5 : 0.5 + 1.5 * u(rng), angle = run == 0 ? 0.0 : 2 * M_PI * u(rng);
    const double vx = speed * std::cos(angle), vy = speed * std::sin(angle);
    for (auto backend : {Composer::Backend::Reference, Composer::Backend::OpenCL}) {
      if (backend == Composer::Backend::OpenCL && !haveCL()) {
        motiontf::test::openCLHalfSkipped("no OpenCL device with 64-bit atomics");
        continue;
      }
      Composer chain({}, backend), still({}, backend);
      double rawErr = 0, chainErr = 0, stillErr = 0;
      int n = 0;
      for (size_t t = 0; t < 8; ++t) {
        FrameBuffers f = frame(w, h, [&](int x, int y, int c) { return c == 3 ? 1.0f : float(clean(x - vx * double(t), y - vy * double(t))) + noise(rng); }, float(vx), float(vy));
        FrameBuffers g = f;
        std::fill(g.motion.begin(), g.motion.end(), 0.0f);  // the same frames, motion ignored
        const auto a = chain.push(f, {"s", "d", "c", t, 25}), b = still.push(g, {"s", "d", "c", t, 25});
        if (t < 4) continue;
        // Away from the borders the history has to come in from (8 px per 4 frames at most).
        for (int y = 12; y < h - 12; ++y)
          for (int x = 12; x < w - 12; ++x) {
            const size_t i = 4 * size_t(y * w + x);
            const double truth = clean(x - vx * double(t), y - vy * double(t));
            rawErr += std::abs(f.colour[i] - truth), chainErr += std::abs(a[i] - truth), stillErr += std::abs(b[i] - truth);
            ++n;
          }
      }
      const char* name = backend == Composer::Backend::OpenCL ? "OpenCL" : "reference";
      EXPECT_LT(chainErr, 0.75 * rawErr) << name << " v = (" << vx << ", " << vy << "): chain " << chainErr << " raw " << rawErr;
      // The blend's ghosting grows with the speed: under 1 px per frame it is mild, and the chain's gain over it too.
      const double margin = speed < 1 ? 0.9 : 0.75;
      EXPECT_LT(chainErr, margin * stillErr) << name << " v = (" << vx << ", " << vy << "): chain " << chainErr << " without motion " << stillErr;
      std::printf("%s, v = (%.2f, %.2f) px/frame: mean |error| raw %.4f, chain %.4f, blend without motion %.4f\n", name, vx, vy, rawErr / n, chainErr / n, stillErr / n);
    }
  }
}

TEST(MotionChain, QueueResetsWhenTheSequenceBreaks) {
  Composer c({}, Composer::Backend::Reference);
  auto f = frame(8, 8, [](int, int, int) { return 0.5f; }, 0, 0);
  c.push(f, {"s", "d", "cam", 3, 25});
  c.push(f, {"s", "d", "cam", 4, 25});
  EXPECT_EQ(c.queued(), 2u);
  c.push(f, {"s", "d", "cam2", 5, 25});  // camera moved
  EXPECT_EQ(c.queued(), 1u);
  c.push(f, {"s", "d2", "cam2", 6, 25});  // design changed
  EXPECT_EQ(c.queued(), 1u);
  c.push(f, {"s", "d2", "cam2", 9, 25});  // playback jumped
  EXPECT_EQ(c.queued(), 1u);
  c.push(f, {"s2", "d2", "cam2", 10, 25});  // another study
  EXPECT_EQ(c.queued(), 1u);
  for (size_t t = 11; t < 30; ++t) c.push(f, {"s2", "d2", "cam2", t % 25, 25});  // wraps 24 -> 0
  EXPECT_EQ(c.queued(), 4u);
  EXPECT_EQ(c.resets(), 4u);
  ComposeSettings off;
  off.chain = false;
  Composer raw(off, Composer::Backend::Reference);
  auto g = frame(8, 8, [](int x, int, int) { return float(x) / 8; }, 1, 0);
  raw.push(g, {"s", "d", "c", 0, 25});
  const auto out = raw.push(g, {"s", "d", "c", 1, 25});
  EXPECT_EQ(std::memcmp(out.data(), g.colour.data(), out.size() * 4), 0) << "chain off shows the raw colour buffer";
}

TEST(MotionChain, OpenCLMatchesReferenceAndRunsAreBitIdentical) {
  if (!haveCL()) GTEST_SKIP() << "no OpenCL device with 64-bit atomics";
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> u(0, 1), v(-4, 4);
  const int w = 120, h = 90;
  std::vector<FrameBuffers> frames;
  for (int t = 0; t < 5; ++t) {
    FrameBuffers f = frame(w, h, [&](int, int, int) { return u(rng); }, 0, 0);
    for (size_t i = 0; i < f.motion.size(); ++i) f.motion[i] = (i % 7 == 0) ? NAN : v(rng);  // noisy, with holes and NaN
    frames.push_back(f);
  }
  std::vector<ReverseBuffer> ra, rb, rc;
  for (const auto& f : frames) {
    ra.push_back(reverseMotionReference(f.motion, w, h, 0));
    rb.push_back(reverseMotionOpenCL(f.motion, w, h, 0));
    rc.push_back(reverseMotionOpenCL(f.motion, w, h, 0));
  }
  double maxDiff = 0;
  for (size_t t = 0; t < frames.size(); ++t) {
    ASSERT_EQ(std::memcmp(rb[t].r.data(), rc[t].r.data(), rb[t].r.size() * 4), 0) << "two runs";
    ASSERT_EQ(ra[t].filled, rb[t].filled);
    for (size_t i = 0; i < ra[t].r.size(); ++i) maxDiff = std::max(maxDiff, double(std::abs(ra[t].r[i] - rb[t].r[i])));
  }
  EXPECT_LT(maxDiff, 1e-5) << "reverse buffers";
  std::vector<const FrameBuffers*> fp;
  std::vector<const ReverseBuffer*> pa, pb;
  for (size_t t = 0; t < frames.size(); ++t) fp.push_back(&frames[t]), pa.push_back(&ra[t]), pb.push_back(&rb[t]);
  ComposeSettings s;
  s.history = 5;
  const auto w5 = chainWeights(s, 5);
  const auto a = motionChainReference(fp, pa, w5), b = motionChainOpenCL(fp, pb, w5), c = motionChainOpenCL(fp, pb, w5);
  ASSERT_EQ(std::memcmp(b.data(), c.data(), b.size() * 4), 0) << "two runs";
  double chainDiff = 0;
  for (size_t i = 0; i < a.size(); ++i) chainDiff = std::max(chainDiff, double(std::abs(a[i] - b[i])));
  EXPECT_LT(chainDiff, 1e-4);
  expectFinite(b);
  std::printf("OpenCL vs reference: reverse buffers within %.2e px, composed colour within %.2e\n", maxDiff, chainDiff);
}

TEST(MotionChain, AStepFromAPixelThatShowsNothingDoesNotMove) {
  // A square moves 2 px right between the older frame and the current one,
  // but its motion buffer says 4 px: in the current frame, vectors land two
  // columns past its right edge, on background. Followed from there, they
  // would bring the square's past colour into pixels that show nothing.
  const int w = 24, h = 16;
  auto square = [](int x0) { return [x0](int x, int y, int) { return x >= x0 && x < x0 + 6 && y >= 5 && y < 11 ? 1.0f : 0.0f; }; };
  FrameBuffers older = frame(w, h, square(6), 0, 0), current = frame(w, h, square(8), 0, 0);
  older.opacity.assign(std::size_t(w * h), 0.0f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const std::size_t p = std::size_t(y * w + x);
      older.opacity[p] = older.colour[4 * p + 3];
      if (older.opacity[p] > 0) older.motion[2 * p] = 4;
    }
  const std::vector<double> weights{0.5, 0.5};
  std::vector<std::pair<const char*, std::function<std::vector<float>(bool)>>> impls;
  const ReverseBuffer ref = reverseMotionReference(older.motion, w, h, 3, older.opacity);
  const std::vector<const FrameBuffers*> frames{&current, &older};
  impls.push_back({"reference", [&](bool hold) { return motionChainReference(frames, {&ref, &ref}, weights, hold); }});
  if (haveCL()) {
    impls.push_back({"OpenCL", [&](bool hold) {
                       const ReverseBuffer r = reverseMotionOpenCL(older.motion, w, h, 3, older.opacity);
                       return motionChainOpenCL(frames, {&r, &r}, weights, hold);
                     }});
  } else {
    motiontf::test::openCLHalfSkipped("no OpenCL device with 64-bit atomics");
  }
  for (const auto& [name, chain] : impls) {
    SCOPED_TRACE(name);
    const auto held = chain(true), followed = chain(false);
    for (int y = 5; y < 11; ++y) {
      // Columns 14 and 15: background now, where the vectors landed. Held, the
      // step reads the older frame in place (background there too): nothing.
      for (int x : {14, 15}) {
        const std::size_t p = std::size_t(y * w + x);
        EXPECT_EQ(held[4 * p + 3], 0.0f) << x << "," << y;
        EXPECT_GT(followed[4 * p + 3], 0.4f) << x << "," << y << ": followed, the vector reaches the older square";
      }
      // Inside the square both follow the same vectors.
      for (int x = 8; x < 14; ++x) {
        const std::size_t p = std::size_t(y * w + x);
        for (int c = 0; c < 4; ++c) EXPECT_EQ(held[4 * p + std::size_t(c)], followed[4 * p + std::size_t(c)]) << x << "," << y;
      }
    }
  }
}

TEST(ReverseBuffer, KdeWindowFromTheFlowWindowScalesWithTheView) {
  VolumeGrid g;
  g.size = {256, 256, 12};
  g.spacingMm = {1.4, 1.4, 8};
  // Parallel view straight down z: the 13-voxel window (18.2 mm) across a
  // field of view of 1.05 x the grid's 357 mm side.
  const Camera a = orbitCamera(g, 256, 256, 0, 90, false), b = orbitCamera(g, 512, 512, 0, 90, false);
  const double ra = kdeRadiusForFlowWindow(a, g, {13, 13, 3}), rb = kdeRadiusForFlowWindow(b, g, {13, 13, 3});
  const double pxPerMm = 256.0 / (1.05 * 255 * 1.4);
  EXPECT_NEAR(ra, 0.5 * 13 * 1.4 * pxPerMm, 0.05);
  EXPECT_NEAR(rb, 2 * ra, 1e-9);
}

TEST(ReverseBuffer, EachVectorCountsByItsPixelsOpacity) {
  // Two tissue pixels land on (12, 10): A from (10, 10) moving +2 px with
  // alpha 1, B from (11, 10) moving +1 px with alpha 0.5; the empty pixel
  // (12, 10) itself (alpha 0, motion 0) lands there too.
  const int w = 32, h = 24;
  std::vector<float> m(size_t(w * h * 2), 0.0f), alpha(size_t(w * h), 0.0f);
  const size_t a = 10 * w + 10, b = 10 * w + 11, target = 10 * w + 12;
  m[2 * a] = 2.0f, alpha[a] = 1.0f;
  m[2 * b] = 1.0f, alpha[b] = 0.5f;
  for (auto [name, rev] : weightedReversers()) {
    const ReverseBuffer weighted = rev(m, w, h, 3.0, alpha), plain = rev(m, w, h, 3.0, {});
    // Weights in 1/256 steps: (256 * -2 + 128 * -1) / 384.
    EXPECT_FLOAT_EQ(weighted.r[2 * target], float((256.0 * -2 + 128.0 * -1) / 384.0)) << name;
    EXPECT_FLOAT_EQ(plain.r[2 * target], float((-2.0 - 1.0 + 0.0) / 3.0)) << name << ": unweighted, the empty pixel dilutes";
    EXPECT_EQ(weighted.r[2 * target + 1], 0.0f) << name;
    // Where only transparent pixels landed, nothing is filled: the hole is interpolated from the tissue's vectors.
    const size_t empty = 5 * w + 5;
    EXPECT_FALSE(weighted.filled[empty]) << name;
    EXPECT_TRUE(plain.filled[empty]) << name;
    EXPECT_LT(weighted.r[2 * a], 0.0f) << name << ": the hole next to the tissue takes its vector";
    EXPECT_THROW(rev(m, w, h, 3.0, std::vector<float>(5)), std::invalid_argument) << name;
  }
}
