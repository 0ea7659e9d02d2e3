#include "OpenCLContext.h"
#include "PhantomSimulator.h"
#include "RayCaster.h"
#include "RayCasterOpenCL.h"
#include "RaySetup.h"
#include "RenderTestSupport.h"
#include "Scene.h"
#include "TestData.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <thread>
#include <chrono>
#include <cstring>
#include <limits>

using namespace motiontf;
using namespace motiontf::render;
using motiontf::test::FrameVolumes;

namespace {

bool haveOpenCL() { return ocl::Context::shared() != nullptr; }

tf::TfDesign design(const std::string& colour, const std::string& opacity, const std::string& map = "rainbow",
                    std::vector<std::pair<double, double>> curve = {{0, 0}, {0.1, 0}, {1, 0.6}}) {
  tf::TfDesign d;
  d.name = opacity;
  d.colour = tf::Expression::parse(colour);
  d.opacity = tf::Expression::parse(opacity);
  d.colourMap = tf::colourMap(map);
  d.curve = tf::OpacityCurve(curve);
  return d;
}

void expectFinite(const FrameBuffers& f) {
  for (float v : f.colour) ASSERT_TRUE(std::isfinite(v) && v >= 0.0f && v <= 1.0001f);
  for (float v : f.motion) ASSERT_TRUE(std::isfinite(v));
}

const FrameVolumes& phantomFrame() {
  static const FrameVolumes f = [] {
    FrameVolumes g = motiontf::test::phantomFrameVolumes(
        R"({"grid":{"size":[96,96,10],"spacingMm":[2.8,2.8,8],"phases":6},"anatomy":{"leftVentricle":{},"distractors":[{"kind":"chestWall","intensity":780},{"kind":"liver","intensity":260}]}})", 1);
    // The phantom's true motion carries no evidence, so ev is 1 everywhere:
    // a smooth pattern in [0, 1] instead, for the casters to disagree on if
    // they read it differently.
    auto& ev = g.attributes[std::size_t(Attribute::ev)];
    const auto& s = g.grid.size;
    for (std::size_t i = 0; i < ev.size(); ++i) {
      const double x = double(i % s[0]), y = double((i / s[0]) % s[1]), z = double(i / (s[0] * s[1]));
      ev[i] = float(0.5 + 0.5 * std::sin(0.21 * x + 0.4 * z) * std::cos(0.17 * y));
    }
    return g;
  }();
  return f;
}

} // namespace

// A frame that holds NaN is no picture: its PSNR against anything is the
// worst, so that every comparison built on it fails rather than reads 99 dB.
TEST(RayCaster, PsnrOfAFrameWithNaNIsZero) {
  const std::vector<float> busy = {0.2f, 0.4f, 0.6f, 1, 0.9f, 0.1f, 0.5f, 1}, blank(8, 0.0f);
  EXPECT_EQ(psnrRgb(busy, busy), 99.0);
  EXPECT_LT(psnrRgb(busy, blank), 20.0);
  std::vector<float> one = busy;
  one[5] = std::nanf("");
  EXPECT_EQ(psnrRgb(one, busy), 0.0);
  EXPECT_EQ(psnrRgb(busy, one), 0.0);
  std::vector<float> inf = busy;
  inf[0] = std::numeric_limits<float>::infinity();
  EXPECT_EQ(psnrRgb(inf, inf), 0.0);
}

TEST(RayCaster, OpenCLMatchesTheReference) {
  if (!haveOpenCL()) GTEST_SKIP() << ocl::Context::unavailableReason();
  const FrameVolumes& f = phantomFrame();
  struct Case {
    const char* colour;
    const char* opacity;
    Classification cls;
    bool shading, perspective;
    double az, el;
  };
  const Case cases[] = {{"lut(I)", "I", Classification::Post, false, true, 30, 20},     {"lut(I)", "mu*I", Classification::Post, false, true, 120, -10},
                        {"mu*lut(I)", "gmu", Classification::Post, true, false, 200, 40}, {"lut(mu)", "mu", Classification::Pre, false, true, 300, 15},
                        {"lut(I)", "gI", Classification::Pre, true, true, 10, 70},        {"lut(ev)", "ev*I", Classification::Post, false, true, 75, 25},
                        {"ev*lut(I)", "ev", Classification::Pre, false, false, 160, 10}};
  for (const Case& c : cases) {
    const auto d = design(c.colour, c.opacity);
    RenderSettings s;
    s.classification = c.cls;
    s.shading = c.shading;
    const Camera cam = orbitCamera(f.grid, 96, 80, c.az, c.el, c.perspective);
    const FrameBuffers a = raycastReference(d, f.inputs(), cam, s), b = raycastOpenCL(d, f.inputs(), cam, s);
    expectFinite(b);
    if (const char* dump = std::getenv("MOTIONTF_TEST_DUMP")) {
      motiontf::test::writePpm(std::string(dump) + "/ref-" + c.opacity + ".ppm", a);
      motiontf::test::writePpm(std::string(dump) + "/ocl-" + c.opacity + ".ppm", b);
    }
    double covered = 0;
    for (float o : a.opacity) covered += o > 0.01f;
    EXPECT_GT(covered, 0.01 * 96 * 80) << c.opacity << ": the image must show something";
    const double p = psnrRgb(a.colour, b.colour);
    EXPECT_GE(p, 45.0) << c.colour << " / " << c.opacity;
    double md = 0;
    for (size_t i = 0; i < a.motion.size(); ++i) md = std::max(md, double(std::abs(a.motion[i] - b.motion[i])));
    EXPECT_LT(md, 0.05) << c.opacity << ": motion buffers differ by " << md << " px";
    std::printf("%s / %s: OpenCL vs reference PSNR %.1f dB, max motion difference %.2e px\n", c.colour, c.opacity, p, md);
  }
}

TEST(RayCaster, TheInterpreterRendersAsTheDesignsOwnKernelDoes) {
  // A design no run of this process has built renders through the
  // interpreter at once; once its own kernel is built in the background the
  // caster switches to it. Both images, and the double reference, agree.
  if (!haveOpenCL()) GTEST_SKIP() << ocl::Context::unavailableReason();
  const FrameVolumes& f = phantomFrame();
  struct Case {
    const char *colour, *opacity;
    Classification cls;
    bool shading;
  };
  const Case cases[] = {{"mu*lut(I)", "clamp(I*1.3 - 0.2, 0, 1)*min(mu + 0.1, 1)", Classification::Post, false},
                        {"lut(-I + 1)", "pow(gI, 0.7) + 0.2*max(I, gmu)", Classification::Post, true},
                        {"lut(mu)*0.5 + lut(I)*0.5", "I/(1 + mu) - 0.05", Classification::Pre, false},
                        {"max(mu, gI)", "I*0.8", Classification::Post, false},  // a scalar colour: through the map
                        {"ev*lut(I)", "min(ev*1.2, 1)*I + 0.1*gmu", Classification::Post, false},
                        {"lut(ev)", "ev*0.9 + 0.05*I", Classification::Pre, false}};  // classify through the interpreter
  for (const Case& c : cases) {
    const auto d = design(c.colour, c.opacity);
    RenderSettings s;
    s.classification = c.cls;
    s.shading = c.shading;
    const Camera cam = orbitCamera(f.grid, 96, 80, 40, 20);
    OpenCLRayCaster rc;
    rc.setInterpretWhileBuilding(true);
    rc.setInputs(d, f.inputs(), s);
    ASSERT_TRUE(rc.interpreting()) << c.opacity << ": a design never built in this process starts in the interpreter";
    const FrameBuffers a = rc.render(cam);
    FrameBuffers b;
    for (int k = 0; k < 600 && rc.interpreting(); ++k) {
      b = rc.render(cam);
      if (rc.interpreting()) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ASSERT_FALSE(rc.interpreting()) << c.opacity << ": the design's own kernel was never adopted";
    b = rc.render(cam);
    const FrameBuffers ref = raycastReference(d, f.inputs(), cam, s);
    expectFinite(a);
    double covered = 0;
    for (float o : ref.opacity) covered += o > 0.01f;
    EXPECT_GT(covered, 0.01 * 96 * 80) << c.opacity << ": the image must show something";
    double md = 0;
    for (size_t i = 0; i < a.motion.size(); ++i) md = std::max(md, double(std::abs(a.motion[i] - b.motion[i])));
    EXPECT_GE(psnrRgb(a.colour, b.colour), 80.0) << c.opacity << ": interpreter vs the design's kernel";
    EXPECT_LT(md, 1e-3) << c.opacity;
    EXPECT_GE(psnrRgb(a.colour, ref.colour), 45.0) << c.opacity << ": interpreter vs reference";
    EXPECT_GE(psnrRgb(b.colour, ref.colour), 45.0) << c.opacity << ": kernel vs reference";
    std::printf("%s / %s: interpreter vs kernel %.1f dB, vs reference %.1f dB\n", c.colour, c.opacity, psnrRgb(a.colour, b.colour), psnrRgb(a.colour, ref.colour));
  }
}

TEST(RayCaster, EveryWorkGroupLayoutCastsEveryPixelAndTheSameImage) {
  // Work-groups cast blocks of tiles, their rows visited out of order; the
  // block's size must change nothing, whatever the image's size (partial
  // tiles and blocks at the edges, one or two block rows). Each caster
  // first renders another pose, so that an output buffer handed back by
  // the runtime holds another image where a pixel would be left uncast;
  // and a view where the volume fills the frame must be opaque at every
  // pixel.
  if (!haveOpenCL()) GTEST_SKIP() << ocl::Context::unavailableReason();
  const FrameVolumes& f = phantomFrame();
  const auto d = design("lut(I)", "mu*I");
  const auto opaque = design("lut(I)", "I", "rainbow", {{0, 0.5}, {1, 0.5}});
  for (auto [w, h] : {std::pair{97, 61}, std::pair{64, 64}, std::pair{20, 20}, std::pair{8, 8}, std::pair{1, 1}, std::pair{13, 130}}) {
    const Camera cam = orbitCamera(f.grid, w, h, 40, 25), other = orbitCamera(f.grid, w, h, 200, -30);
    // Parallel rays down the slices, zoomed on the middle 1/20 of the fitted view: every ray crosses the stack.
    Camera inside = orbitCamera(f.grid, w, h, 0, 90, false);
    inside.projection[0] *= 20, inside.projection[5] *= 20;
    const FrameBuffers ref = raycastReference(d, f.inputs(), cam, RenderSettings{});
    std::vector<FrameBuffers> frames;
    for (int side : {1, 2, 3}) {
      OpenCLRayCaster rc;
      rc.setTilesPerGroupSide(side);
      rc.setInputs(d, f.inputs(), RenderSettings{});
      (void)rc.render(other);
      frames.push_back(rc.render(cam));
      expectFinite(frames.back());
      EXPECT_GE(psnrRgb(frames.back().colour, ref.colour), 45.0) << w << " x " << h << ", " << side << " x " << side << " tiles per group";
      OpenCLRayCaster full;
      full.setTilesPerGroupSide(side);
      full.setInputs(opaque, f.inputs(), RenderSettings{});
      const FrameBuffers o = full.render(inside);
      int dark = 0;
      for (float a : o.opacity) dark += !(a > 0.5f);
      EXPECT_EQ(dark, 0) << w << " x " << h << ", " << side << " x " << side << " tiles per group: pixels left uncast";
    }
    for (std::size_t k = 1; k < frames.size(); ++k) {
      EXPECT_EQ(std::memcmp(frames[0].colour.data(), frames[k].colour.data(), frames[0].colour.size() * 4), 0) << w << " x " << h;
      EXPECT_EQ(std::memcmp(frames[0].motion.data(), frames[k].motion.data(), frames[0].motion.size() * 4), 0) << w << " x " << h;
    }
  }
  OpenCLRayCaster rc;
  EXPECT_THROW(rc.setTilesPerGroupSide(-1), std::invalid_argument);
}

TEST(RayCaster, EmptySpaceSkippingDoesNotChangeTheImage) {
  const FrameVolumes& f = phantomFrame();
  const auto d = design("lut(I)", "mu*I");
  RenderSettings on, off;
  off.emptySpaceSkipping = false;
  const Camera cam = orbitCamera(f.grid, 64, 64, 40, 25);
  auto a = raycastReference(d, f.inputs(), cam, on), b = raycastReference(d, f.inputs(), cam, off);
  EXPECT_EQ(std::memcmp(a.colour.data(), b.colour.data(), a.colour.size() * 4), 0);
  if (!haveOpenCL()) GTEST_SKIP() << "the OpenCL half did not run: " << ocl::Context::unavailableReason();
  auto c = raycastOpenCL(d, f.inputs(), cam, on), e = raycastOpenCL(d, f.inputs(), cam, off), c2 = raycastOpenCL(d, f.inputs(), cam, on);
  EXPECT_EQ(std::memcmp(c.colour.data(), e.colour.data(), c.colour.size() * 4), 0);
  // With skipping the motion buffer's gather is also skipped in blocks without motion: the same bytes.
  EXPECT_EQ(std::memcmp(c.motion.data(), e.motion.data(), c.motion.size() * 4), 0);
  const auto moves = detail::blockMotion(f.inputs(), detail::blockCounts(f.grid));
  const auto still = std::count(moves.begin(), moves.end(), std::uint8_t(0));
  EXPECT_GT(still, std::ptrdiff_t(moves.size() / 4)) << "the phantom's static tissue and background have blocks without motion";
  EXPECT_LT(still, std::ptrdiff_t(moves.size())) << "the heart's blocks move";
  EXPECT_EQ(std::memcmp(c.colour.data(), c2.colour.data(), c.colour.size() * 4), 0) << "two runs must give identical bytes";
  EXPECT_EQ(std::memcmp(c.motion.data(), c2.motion.data(), c.motion.size() * 4), 0);
}

TEST(RayCaster, TileRangesHoldEverySampleOfAnOccupiedBlock) {
  // Each 8 x 8 pixel tile's ray interval (detail::tileRanges) must contain
  // every point of every ray through one of its pixel centres that lies in
  // an occupied block, as the kernel assigns points to blocks; and it must
  // cut: some tiles meet nothing, and the others' intervals are short.
  // Then the OpenCL caster gives the same bytes with skipping on and off.
  // Cameras: perspective and parallel orbits, a parallel view zoomed down
  // the slices, a perspective eye inside the volume (blocks behind it and
  // beside it), and one close above the stack.
  const FrameVolumes& f = phantomFrame();
  const auto d = design("lut(I)", "mu*I");
  const int W = 150, H = 122;  // a block spans several pixels: a tile is not covered by its neighbours alone
  // A perspective camera moved along its axis until the grid's centre is
  // `depth` mm in front of the eye, its planes at `nearMm` and `farMm`.
  auto moved = [&](Camera cam, double depth, double nearMm, double farMm) {
    const auto& g = f.grid;
    double c[3];
    for (int r = 0; r < 3; ++r) {
      c[r] = g.originMm[size_t(r)];
      for (int a = 0; a < 3; ++a) c[r] += g.direction[size_t(3 * r + a)] * g.spacingMm[size_t(a)] * 0.5 * double(g.size[size_t(a)] - 1);
    }
    const double ze = cam.view[8] * c[0] + cam.view[9] * c[1] + cam.view[10] * c[2] + cam.view[11];
    cam.view[11] -= ze + depth;
    cam.projection[10] = -(farMm + nearMm) / (farMm - nearMm), cam.projection[11] = -2 * farMm * nearMm / (farMm - nearMm);
    return cam;
  };
  // The eye just short of the volume's centre.
  const Camera inside = moved(orbitCamera(f.grid, W, H, 70, 30), 30, 1, 1000);
  Camera zoomed = orbitCamera(f.grid, W, H, 0, 90, false);
  zoomed.projection[0] *= 6, zoomed.projection[5] *= 6;
  // Down the slices from 12 mm above the stack, the far plane 1000 times the
  // near one's distance (as VTK's clipping range puts them close up): the
  // blocks' faces at single depths, and the kernel's float rays furthest
  // from the host's double ones.
  const Camera close = moved(orbitCamera(f.grid, W, H, 0, 90), 0.5 * double(f.grid.size[2] - 1) * f.grid.spacingMm[2] + 12, 0.1, 100);
  const Camera cameras[] = {orbitCamera(f.grid, W, H, 40, 25), orbitCamera(f.grid, W, H, 200, -30, false), zoomed, inside, close};
  for (std::size_t k = 0; k < std::size(cameras); ++k) {
    const Camera& cam = cameras[k];
    const detail::RaySetup R = detail::makeRaySetup(d, f.inputs(), cam, RenderSettings{});
    const std::vector<float> tiles = detail::tileRanges(R, W, H);
    const int tilesX = (W + detail::kTileSide - 1) / detail::kTileSide;
    ASSERT_EQ(tiles.size(), 2u * std::size_t(tilesX) * std::size_t((H + detail::kTileSide - 1) / detail::kTileSide));
    const auto& M = R.invPV;
    const auto& X = R.worldToIndex;
    std::size_t inOccupied = 0;
    for (int py = 0; py < H; ++py)
      for (int px = 0; px < W; ++px) {
        const double ndx = 2.0 * (px + 0.5) / W - 1.0, ndy = 2.0 * (py + 0.5) / H - 1.0;
        double wp[2][3];
        for (int e = 0; e < 2; ++e) {
          const double q[4] = {ndx, ndy, e ? 1.0 : -1.0, 1.0};
          double h[4] = {0, 0, 0, 0};
          for (int i = 0; i < 4; ++i)
            for (int j = 0; j < 4; ++j) h[i] += M[size_t(4 * i + j)] * q[j];
          for (int i = 0; i < 3; ++i) wp[e][i] = h[i] / h[3];
        }
        const float* range = &tiles[2 * (std::size_t(py / detail::kTileSide) * std::size_t(tilesX) + std::size_t(px / detail::kTileSide))];
        for (int s = 0; s <= 1500; ++s) {
          const double t = s / 1500.0;
          double p[3], world[3];
          for (int i = 0; i < 3; ++i) world[i] = wp[0][i] + t * (wp[1][i] - wp[0][i]);
          bool inBox = true;
          int b[3];
          for (int i = 0; i < 3; ++i) {
            p[i] = X[size_t(4 * i)] * world[0] + X[size_t(4 * i + 1)] * world[1] + X[size_t(4 * i + 2)] * world[2] + X[size_t(4 * i + 3)];
            inBox = inBox && p[i] >= R.boxLo[size_t(i)] && p[i] <= R.boxHi[size_t(i)];
            const int n = int(f.grid.size[size_t(i)]);
            b[i] = std::min(int(std::clamp(p[i], 0.0, double(n - 1))) / detail::kBlock[size_t(i)], R.blocks[size_t(i)] - 1);
          }
          if (!inBox || !R.occupied[size_t((b[2] * R.blocks[1] + b[1]) * R.blocks[0] + b[0])]) continue;
          ++inOccupied;
          ASSERT_TRUE(t >= double(range[0]) - 1e-6 && t <= double(range[1]) + 1e-6)
              << "camera " << k << ", pixel " << px << ", " << py << ": t " << t << " outside [" << range[0] << ", " << range[1] << "]";
        }
      }
    EXPECT_GT(inOccupied, 1000u) << "camera " << k << ": the rays must cross occupied blocks";
    if (k < 2) {  // the orbits see the volume whole, beside empty space
      int none = 0;
      double width = 0, met = 0;
      for (std::size_t i = 0; i < tiles.size(); i += 2)
        if (tiles[i] > tiles[i + 1]) ++none;
        else width += tiles[i + 1] - tiles[i], ++met;
      EXPECT_GT(none, 0) << "camera " << k << ": tiles beside the volume meet no block";
      EXPECT_LT(width / met, 0.5) << "camera " << k << ": a tile's interval is a fraction of the ray";
    }
    if (!haveOpenCL()) {
      test::openCLHalfSkipped(ocl::Context::unavailableReason());
      continue;
    }
    RenderSettings off;
    off.emptySpaceSkipping = false;
    const FrameBuffers a = raycastOpenCL(d, f.inputs(), cam, RenderSettings{}), c = raycastOpenCL(d, f.inputs(), cam, off);
    EXPECT_EQ(std::memcmp(a.colour.data(), c.colour.data(), a.colour.size() * 4), 0) << "camera " << k;
    EXPECT_EQ(std::memcmp(a.motion.data(), c.motion.data(), a.motion.size() * 4), 0) << "camera " << k;
    double opacity = 0;
    for (float v : a.opacity) opacity += v;
    EXPECT_GT(opacity, 1.0) << "camera " << k << ": the view shows something";
  }
}

TEST(RayCaster, SkippingNeverChangesTheImageOfRandomDesignsAndPoses) {
  // Property: for random designs (expressions and curves that zero their low
  // end at a random threshold) from random poses, skipping on and off give
  // identical bytes in both backends; and the skipper does skip: most of
  // these designs leave blocks empty, so a skipper that skipped nothing
  // would be caught by the count below.
  const FrameVolumes& f = phantomFrame();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  const char* opacities[] = {"I", "mu*I", "gI", "mu", "max(I - 0.3, 0)", "min(mu, gI)", "clamp(I*2 - 0.5, 0, 1)", "gmu*I", "I*gI + 0.1*mu"};
  const char* colours[] = {"lut(I)", "lut(mu)", "mu*lut(I)"};
  RenderSettings on, off;
  off.emptySpaceSkipping = false;
  if (!haveOpenCL()) test::openCLHalfSkipped(ocl::Context::unavailableReason());
  int withEmptyBlocks = 0;
  const int cases = 12;
  for (int k = 0; k < cases; ++k) {
    const double t = 0.05 + 0.5 * u(rng);
    const auto d = design(colours[int(u(rng) * 3) % 3], opacities[int(u(rng) * 9) % 9], "rainbow", {{0, 0}, {t, 0}, {std::min(1.0, t + 0.2), 0.7}, {1, 0.7}});
    const Camera cam = orbitCamera(f.grid, 48, 40, 360 * u(rng), 170 * u(rng) - 85, u(rng) < 0.7);
    const auto setup = detail::makeRaySetup(d, f.inputs(), cam, on);
    withEmptyBlocks += std::count(setup.occupied.begin(), setup.occupied.end(), 0) > 0;
    const auto a = raycastReference(d, f.inputs(), cam, on), b = raycastReference(d, f.inputs(), cam, off);
    ASSERT_EQ(std::memcmp(a.colour.data(), b.colour.data(), a.colour.size() * 4), 0) << d.opacity.text() << " threshold " << t;
    ASSERT_EQ(std::memcmp(a.motion.data(), b.motion.data(), a.motion.size() * 4), 0) << d.opacity.text();
    if (haveOpenCL()) {
      const auto c = raycastOpenCL(d, f.inputs(), cam, on), e = raycastOpenCL(d, f.inputs(), cam, off);
      ASSERT_EQ(std::memcmp(c.colour.data(), e.colour.data(), c.colour.size() * 4), 0) << "OpenCL: " << d.opacity.text() << " threshold " << t;
      ASSERT_EQ(std::memcmp(c.motion.data(), e.motion.data(), c.motion.size() * 4), 0) << "OpenCL: " << d.opacity.text();
    }
  }
  EXPECT_GE(withEmptyBlocks, cases / 2) << "the block table marks almost nothing empty";
  // The evidence's block ranges, every time: designs over ev, skipping on and off.
  for (const char* o : {"ev*I", "min(ev, mu)"}) {
    const auto d = design("lut(ev)", o, "rainbow", {{0, 0}, {0.2, 0}, {0.4, 0.7}, {1, 0.7}});
    const Camera cam = orbitCamera(f.grid, 48, 40, 70, 25);
    const auto setup = detail::makeRaySetup(d, f.inputs(), cam, on);
    EXPECT_GT(std::count(setup.occupied.begin(), setup.occupied.end(), 0), 0) << o << ": no block skipped";
    const auto a = raycastReference(d, f.inputs(), cam, on), b = raycastReference(d, f.inputs(), cam, off);
    ASSERT_EQ(std::memcmp(a.colour.data(), b.colour.data(), a.colour.size() * 4), 0) << o;
    if (haveOpenCL()) {
      const auto c = raycastOpenCL(d, f.inputs(), cam, on), e = raycastOpenCL(d, f.inputs(), cam, off);
      ASSERT_EQ(std::memcmp(c.colour.data(), e.colour.data(), c.colour.size() * 4), 0) << "OpenCL: " << o;
    }
  }
}

TEST(RayCaster, BlocksWithMotionAreThoseWhoseSamplesReadIt) {
  // One voxel moves, on the lower x face of a block (x = 8): its block and
  // the one before along x read it (a sample in [7, 8) interpolates from
  // x = 8); nothing else moves. A non-finite displacement, which the casters
  // count as 0, is no motion.
  VolumeGrid g;
  g.size = {24, 16, 4};
  g.spacingMm = {1, 1, 4};
  std::vector<float> d(3 * g.count(), 0.0f);
  const auto at = [&](std::size_t x, std::size_t y, std::size_t z) { return 3 * ((z * g.size[1] + y) * g.size[0] + x); };
  d[at(8, 3, 1) + 1] = 0.5f;
  d[at(20, 12, 3)] = std::numeric_limits<float>::quiet_NaN();
  RenderInputs in;
  in.grid = g;
  in.displacementMm = d;
  const auto blocks = detail::blockCounts(g);
  ASSERT_EQ(blocks, (std::array<int, 3>{3, 2, 2}));
  const auto moves = detail::blockMotion(in, blocks);
  for (int bz = 0; bz < 2; ++bz)
    for (int by = 0; by < 2; ++by)
      for (int bx = 0; bx < 3; ++bx) {
        const bool expected = bz == 0 && by == 0 && (bx == 0 || bx == 1);
        EXPECT_EQ(moves[size_t((bz * 2 + by) * 3 + bx)], expected ? 1 : 0) << bx << "," << by << "," << bz;
      }
  in.displacementMm = {};
  const auto none = detail::blockMotion(in, blocks);
  EXPECT_EQ(std::count(none.begin(), none.end(), std::uint8_t(1)), 0);
}

TEST(RayCaster, EmptyCubesHoldNoOccupiedBlock) {
  // The leap radius of each empty block against a brute-force search of the
  // chessboard distance to the nearest occupied block, on random sparse grids
  // of uneven sizes (blocks outside the grid count as empty).
  std::mt19937 rng(11);
  for (int trial = 0; trial < 6; ++trial) {
    const std::array<int, 3> n{3 + int(rng() % 14), 2 + int(rng() % 11), 1 + int(rng() % 7)};
    std::vector<std::uint8_t> occ(std::size_t(n[0] * n[1] * n[2]), 0);
    for (auto& o : occ) o = (rng() % 23) == 0;
    if (trial == 0) std::fill(occ.begin(), occ.end(), 0);
    occ[rng() % occ.size()] = trial > 0;
    const auto r = detail::emptyRadii(occ, n);
    int maxR = 0;
    for (int z = 0; z < n[2]; ++z)
      for (int y = 0; y < n[1]; ++y)
        for (int x = 0; x < n[0]; ++x) {
          int best = 255;
          for (int cz = 0; cz < n[2]; ++cz)
            for (int cy = 0; cy < n[1]; ++cy)
              for (int cx = 0; cx < n[0]; ++cx)
                if (occ[std::size_t((cz * n[1] + cy) * n[0] + cx)]) best = std::min(best, std::max({std::abs(cx - x), std::abs(cy - y), std::abs(cz - z)}));
          const std::size_t i = std::size_t((z * n[1] + y) * n[0] + x);
          ASSERT_EQ(int(r[i]), best) << "block " << x << "," << y << "," << z << " of " << n[0] << "x" << n[1] << "x" << n[2];
          maxR = std::max(maxR, int(r[i]));
        }
    if (trial > 0) {
      EXPECT_GE(maxR, 2) << "a sparse grid has empty cubes larger than one block";
    }
  }
}

TEST(RayCaster, MotionBufferProjectsAKnownTranslation) {
  // A blob moving by a known vector: the motion buffer must say where it
  // goes on screen, checked against the blob's own displacement in the two
  // rendered frames (opacity centroids) for several camera poses.
  const std::array<double, 3> v{2.4, -1.6, 3.0};  // mm per frame
  const auto frame0 = motiontf::test::blobVolumes({0, 0, 0}, v);
  const auto frame1 = motiontf::test::blobVolumes(v, v);
  const auto d = design("lut(I)", "I", "greyscale", {{0, 0}, {0.2, 0}, {1, 0.9}});
  RenderSettings s;
  s.stepFraction = 0.25;
  for (const auto& pose : std::vector<std::array<double, 3>>{{0, 0, 1}, {35, 20, 1}, {110, -30, 1}, {250, 60, 0}, {180, 5, 0}}) {
    const Camera cam = orbitCamera(frame0.grid, 160, 120, pose[0], pose[1], pose[2] > 0);
    if (!haveOpenCL()) test::openCLHalfSkipped(ocl::Context::unavailableReason());
    for (int backend = 0; backend < (haveOpenCL() ? 2 : 1); ++backend) {
      auto run = [&](const FrameVolumes& f) { return backend ? raycastOpenCL(d, f.inputs(), cam, s) : raycastReference(d, f.inputs(), cam, s); };
      const FrameBuffers a = run(frame0), b = run(frame1);
      double sa = 0, sb = 0, ax = 0, ay = 0, bx = 0, by = 0, mx = 0, my = 0;
      for (int y = 0; y < cam.height; ++y)
        for (int x = 0; x < cam.width; ++x) {
          const size_t i = size_t(y * cam.width + x);
          const double oa = a.opacity[i], ob = b.opacity[i];
          sa += oa, ax += oa * x, ay += oa * y, sb += ob, bx += ob * x, by += ob * y;
          mx += oa * a.motion[2 * i], my += oa * a.motion[2 * i + 1];
        }
      ASSERT_GT(sa, 10.0);
      const double seenX = bx / sb - ax / sa, seenY = by / sb - ay / sa;
      const double bufX = mx / sa, bufY = my / sa;
      EXPECT_NEAR(bufX, seenX, 0.25) << "pose " << pose[0] << "," << pose[1] << (backend ? " OpenCL" : " reference");
      EXPECT_NEAR(bufY, seenY, 0.25) << "pose " << pose[0] << "," << pose[1] << (backend ? " OpenCL" : " reference");
      EXPECT_GT(std::hypot(seenX, seenY), 1.0) << "the pose must show the motion";
      std::printf("pose %.0f/%.0f %s %s: motion buffer (%.3f, %.3f) px, blob moved (%.3f, %.3f) px\n", pose[0], pose[1],
                  pose[2] > 0 ? "perspective" : "parallel", backend ? "OpenCL" : "reference", bufX, bufY, seenX, seenY);
    }
  }
}

TEST(RayCaster, HardCases) {
  const FrameVolumes& f = phantomFrame();
  auto both = [&](const tf::TfDesign& d, const RenderInputs& in, const Camera& cam, const RenderSettings& s, auto check) {
    check(raycastReference(d, in, cam, s));
    if (haveOpenCL()) check(raycastOpenCL(d, in, cam, s));
    else test::openCLHalfSkipped(ocl::Context::unavailableReason());
  };
  RenderSettings s;
  const Camera cam = orbitCamera(f.grid, 48, 40, 30, 20);
  // All-zero opacity: black, transparent, no NaN.
  both(design("lut(I)", "I", "rainbow", {{0, 0}, {1, 0}}), f.inputs(), cam, s, [](const FrameBuffers& b) {
    expectFinite(b);
    for (float v : b.colour) ASSERT_EQ(v, 0.0f);
  });
  // Opacity 1 everywhere: the first sample wins, its colour exactly.
  {
    auto d = design("0.25", "1", "greyscale", {{0, 1}, {1, 1}});
    s.emptySpaceSkipping = true;
    both(d, f.inputs(), cam, s, [](const FrameBuffers& b) {
      expectFinite(b);
      size_t hit = 0;
      for (size_t i = 0; i < b.opacity.size(); ++i)
        if (b.opacity[i] > 0) {
          ++hit;
          ASSERT_FLOAT_EQ(b.opacity[i], 1.0f);
          ASSERT_NEAR(b.colour[4 * i], 0.25f, 1e-6);
        }
      ASSERT_GT(hit, 100u);
    });
  }
  // Camera inside the volume, looking outward: renders, finite.
  {
    Camera inside = cam;
    const auto& g = f.grid;
    double c[3];
    for (int r = 0; r < 3; ++r) {
      c[r] = g.originMm[size_t(r)];
      for (int d = 0; d < 3; ++d) c[r] += g.direction[size_t(3 * r + d)] * 0.5 * double(g.size[size_t(d)] - 1) * g.spacingMm[size_t(d)];
    }
    inside.view = {1, 0, 0, -c[0], 0, 0, 1, -c[2], 0, -1, 0, c[1], 0, 0, 0, 1};  // eye at the centre, looking along +y
    const double n = 1, fa = 1000, t = 1 / std::tan(0.5);                           // 57 degree field, near plane 1 mm
    inside.projection = {t * 40 / 48, 0, 0, 0, 0, t, 0, 0, 0, 0, (fa + n) / (n - fa), 2 * fa * n / (n - fa), 0, 0, -1, 0};
    both(design("lut(I)", "I"), f.inputs(), inside, s, [](const FrameBuffers& b) {
      expectFinite(b);
      double sum = 0;
      for (float o : b.opacity) sum += o;
      ASSERT_GT(sum, 1.0);
    });
  }
  // 1 x 1 and 4096 x 16 outputs.
  for (auto [w, h] : {std::pair{1, 1}, std::pair{4096, 16}}) {
    Camera c = orbitCamera(f.grid, w, h, 30, 20);
    both(design("lut(I)", "mu*I"), f.inputs(), c, s, [&](const FrameBuffers& b) {
      expectFinite(b);
      ASSERT_EQ(b.colour.size(), size_t(w) * size_t(h) * 4);
    });
  }
  // nz = 1: one slice renders as a slab one voxel thick.
  {
    const auto thin = motiontf::test::sliceOf(f, 5);
    Camera c = orbitCamera(thin.grid, 64, 64, 0, 89);
    both(design("lut(I)", "I"), thin.inputs(), c, s, [](const FrameBuffers& b) {
      expectFinite(b);
      double sum = 0;
      for (float o : b.opacity) sum += o;
      ASSERT_GT(sum, 1.0);
    });
  }
  // A design that reads mu when no motion was computed is refused in one sentence.
  {
    RenderInputs noMotion = f.inputs();
    noMotion.attributes[2] = {};
    noMotion.attributes[3] = {};
    noMotion.attributes[4] = {};
    for (const char* o : {"mu*I", "ev*I"})
      try {
        (void)raycastReference(design("lut(I)", o), noMotion, cam, s);
        ADD_FAILURE() << o << " accepted";
      } catch (const std::invalid_argument& e) {
        const std::string want = std::string("reads ") + (o[0] == 'm' ? "mu" : "ev") + ", but no motion was computed";
        EXPECT_NE(std::string(e.what()).find(want), std::string::npos) << e.what();
      }
    if (haveOpenCL()) {
      EXPECT_THROW((void)raycastOpenCL(design("lut(I)", "gmu"), noMotion, cam, s), std::invalid_argument);
    } else
      test::openCLHalfSkipped(ocl::Context::unavailableReason());
    // Intensity-only designs still render without motion.
    EXPECT_NO_THROW((void)raycastReference(design("lut(I)", "gI"), noMotion, cam, s));
  }
}
