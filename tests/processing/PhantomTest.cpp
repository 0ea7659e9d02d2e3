// The phantom's motion is what the scene says: the truth field warps each
// phase onto the next, the cavity volume follows the scene's curve, static
// tissue does not move, and only the effects a scene names are simulated.
#include "CardiacCycle.h"
#include "CineLoader.h"
#include "HeartModel.h"
#include "PhantomSimulator.h"
#include "PhantomWriter.h"
#include "TestData.h"

#include <gtest/gtest.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkVector.h>

#include <cmath>
#include <cstring>
#include <map>

using namespace motiontf;
using namespace motiontf::phantom;
namespace fs = std::filesystem;

namespace {

// One simulation per scene for the whole test program (the default grid takes ~1-2 s).
const PhantomResult& simulated(const std::string& name) {
  static std::map<std::string, PhantomResult> cache;
  auto it = cache.find(name);
  if (it == cache.end()) it = cache.emplace(name, simulatePhantom(loadScene(name))).first;
  return it->second;
}

// Trilinear sample of phase t at a physical point (the phantom grid is axis aligned).
double sample(const Cine4D& c, size_t t, double px, double py, double pz) {
  const auto& g = c.geometry();
  double f[3] = {(px - g.originMm[0]) / g.spacingMm[0], (py - g.originMm[1]) / g.spacingMm[1], (pz - g.originMm[2]) / g.spacingMm[2]};
  long i0[3];
  double w[3];
  for (int d = 0; d < 3; ++d) {
    f[d] = std::clamp(f[d], 0.0, double(g.size[size_t(d)] - 1));
    i0[d] = std::min(long(std::floor(f[d])), long(g.size[size_t(d)]) - 2 < 0 ? 0 : long(g.size[size_t(d)]) - 2);
    if (g.size[size_t(d)] == 1) i0[d] = 0;
    w[d] = f[d] - double(i0[d]);
  }
  double v = 0;
  for (int k = 0; k < 8; ++k) {
    long ix = i0[0] + (k & 1), iy = i0[1] + ((k >> 1) & 1), iz = i0[2] + ((k >> 2) & 1);
    if (ix >= long(g.size[0]) || iy >= long(g.size[1]) || iz >= long(g.size[2])) continue;
    double wk = ((k & 1) ? w[0] : 1 - w[0]) * (((k >> 1) & 1) ? w[1] : 1 - w[1]) * (((k >> 2) & 1) ? w[2] : 1 - w[2]);
    v += wk * c.at(size_t(ix), size_t(iy), size_t(iz), t);
  }
  return v;
}

// Trilinear sample of the truth displacement of phase t at a physical point.
std::array<double, 3> sampleU(const PhantomResult& ph, size_t t, const std::array<double, 3>& p) {
  const auto& g = ph.image.geometry();
  double f[3];
  long i0[3];
  for (int d = 0; d < 3; ++d) {
    f[d] = std::clamp((p[size_t(d)] - g.originMm[size_t(d)]) / g.spacingMm[size_t(d)], 0.0, double(g.size[size_t(d)] - 1));
    i0[d] = std::min(long(f[d]), long(g.size[size_t(d)]) - 2);
    f[d] -= double(i0[d]);
  }
  std::array<double, 3> u{0, 0, 0};
  for (int k = 0; k < 8; ++k) {
    const size_t ix = size_t(i0[0] + (k & 1)), iy = size_t(i0[1] + ((k >> 1) & 1)), iz = size_t(i0[2] + ((k >> 2) & 1));
    const double w = ((k & 1) ? f[0] : 1 - f[0]) * (((k >> 1) & 1) ? f[1] : 1 - f[1]) * (((k >> 2) & 1) ? f[2] : 1 - f[2]);
    const auto v = ph.displacement.at(ix, iy, iz, t);
    for (int c = 0; c < 3; ++c) u[size_t(c)] += w * v[size_t(c)];
  }
  return u;
}

// Myocardium at end-diastole, carried to end-systole by chaining the truth
// field phase by phase: the share that lands on myocardium, against the
// share that stays myocardium without moving.
std::pair<double, double> chainedLabelTransport(const PhantomResult& ph, size_t toPhase) {
  const auto& g = ph.image.geometry();
  size_t n = 0, keptChained = 0, keptStatic = 0;
  for (size_t z = 0; z < g.size[2]; ++z)
    for (size_t y = 0; y < g.size[1]; ++y)
      for (size_t x = 0; x < g.size[0]; ++x) {
        const size_t i = (z * g.size[1] + y) * g.size[0] + x;
        if (ph.labelsOf(0)[i] != Myocardium) continue;
        std::array<double, 3> p{g.originMm[0] + double(x) * g.spacingMm[0], g.originMm[1] + double(y) * g.spacingMm[1],
                                g.originMm[2] + double(z) * g.spacingMm[2]};
        for (size_t t = 0; t < toPhase; ++t) {
          const auto u = sampleU(ph, t, p);
          for (int c = 0; c < 3; ++c) p[size_t(c)] += u[size_t(c)];
        }
        long q[3];
        bool inGrid = true;
        for (int d = 0; d < 3; ++d) {
          q[d] = std::lround((p[size_t(d)] - g.originMm[size_t(d)]) / g.spacingMm[size_t(d)]);
          inGrid = inGrid && q[d] >= 0 && q[d] < long(g.size[size_t(d)]);
        }
        ++n;
        keptStatic += ph.labelsOf(toPhase)[i] == Myocardium;
        if (inGrid) keptChained += ph.labelsOf(toPhase)[(size_t(q[2]) * g.size[1] + size_t(q[1])) * g.size[0] + size_t(q[0])] == Myocardium;
      }
  return {double(keptChained) / double(n), double(keptStatic) / double(n)};
}

struct Residuals {
  double warped = 0, unwarped = 0;  // mean |I_t(x) - I_{t+1}(x + u)|, |I_t(x) - I_{t+1}(x)| (wall interior)
  size_t voxels = 0;
  double labelKeptWarped = 0, labelKeptUnwarped = 0;  // share of myocardium voxels still myocardium at t+1
};

// Mean |I_t(x) - I_{t+1}(x + u_t(x))| over myocardium voxels whose in-plane
// neighbours are myocardium too (away from the anti-aliased edges).
Residuals warpResidual(const PhantomResult& ph) {
  const auto& g = ph.image.geometry();
  const size_t nx = g.size[0], ny = g.size[1], nz = g.size[2], nt = g.size[3];
  Residuals r;
  size_t myo = 0, keptW = 0, keptU = 0;
  for (size_t t = 0; t < nt; ++t) {
    const size_t tn = (t + 1) % nt;
    const std::uint8_t* lab = ph.labelsOf(t);
    const std::uint8_t* labNext = ph.labelsOf(tn);
    for (size_t z = 0; z < nz; ++z)
      for (size_t y = 2; y + 2 < ny; ++y)
        for (size_t x = 2; x + 2 < nx; ++x) {
          const size_t i = (z * ny + y) * nx + x;
          if (lab[i] == Myocardium) {
            // Label transport, nearest voxel: independent of intensity interpolation.
            const auto u = ph.displacement.at(x, y, z, t);
            const long wx = std::lround(double(x) + u[0] / g.spacingMm[0]), wy = std::lround(double(y) + u[1] / g.spacingMm[1]),
                       wz = std::lround(double(z) + u[2] / g.spacingMm[2]);
            ++myo;
            keptU += labNext[i] == Myocardium;
            if (wx >= 0 && wy >= 0 && wz >= 0 && wx < long(nx) && wy < long(ny) && wz < long(nz))
              keptW += labNext[(size_t(wz) * ny + size_t(wy)) * nx + size_t(wx)] == Myocardium;
          }
          bool inside = true;
          for (long dy = -2; dy <= 2 && inside; ++dy)
            for (long dx = -2; dx <= 2 && inside; ++dx) inside = lab[size_t(long(i) + dy * long(nx) + dx)] == Myocardium;
          if (!inside) continue;
          const auto u = ph.displacement.at(x, y, z, t);
          const double px = g.originMm[0] + double(x) * g.spacingMm[0], py = g.originMm[1] + double(y) * g.spacingMm[1],
                       pz = g.originMm[2] + double(z) * g.spacingMm[2];
          const double here = ph.image.at(x, y, z, t);
          r.warped += std::abs(here - sample(ph.image, tn, px + u[0], py + u[1], pz + u[2]));
          r.unwarped += std::abs(here - ph.image.at(x, y, z, tn));
          ++r.voxels;
        }
  }
  r.warped /= double(r.voxels);
  r.unwarped /= double(r.voxels);
  r.labelKeptWarped = double(keptW) / double(myo);
  r.labelKeptUnwarped = double(keptU) / double(myo);
  return r;
}

} // namespace

TEST(Phantom, EffectsNotNamedAreNotRun) {
  EXPECT_TRUE(simulated("clean").passesRun.empty());
  EXPECT_EQ(simulated("noisy").passesRun, (std::vector<std::string>{"ricianNoise"}));
  EXPECT_EQ(simulated("strain-intensity").passesRun, (std::vector<std::string>{"strainIntensity"}));
  Scene s = parseScene(R"({"grid":{"size":[48,40,4],"phases":4},"effects":[{"type":"gatingJitter","sigmaMs":10}]})", "t.json");
  EXPECT_EQ(simulatePhantom(s).passesRun, (std::vector<std::string>{"gatingJitter"}));
  s = loadScene("hard");
  s.grid.size = {64, 64, 4};
  s.grid.spacingMm = {5.6, 5.6, 24};
  s.grid.phases = 4;
  EXPECT_EQ(simulatePhantom(s).passesRun,
            (std::vector<std::string>{"gatingJitter", "breathingDrift", "sliceProfile", "strainIntensity", "ricianNoise"}));
}

TEST(Phantom, CleanSceneIsPiecewiseSmoothAndNoiseFree) {
  const auto& ph = simulated("clean");
  const auto& g = ph.image.geometry();
  const size_t n = g.voxelsPerPhase() * g.size[3];
  size_t blood = 0, bloodExact = 0, bg = 0, bgExact = 0;
  for (size_t i = 0; i < n; ++i) {
    const std::uint8_t l = ph.labels[i];
    if (l == Background) {
      ++bg;
      bgExact += ph.image.voxels()[i] == 0.0f;
    }
    if (l == BloodPool) {
      ++blood;
      bloodExact += ph.image.voxels()[i] == 800.0f;
    }
  }
  // Background is exactly 0 (no noise pass ran) except the anti-aliased rim
  // next to tissue: at most the voxels touching a tissue label.
  size_t rim = 0;
  for (size_t t = 0; t < g.size[3]; ++t) {
    const std::uint8_t* lab = ph.labelsOf(t);
    for (size_t i = g.size[0]; i + g.size[0] < g.voxelsPerPhase(); ++i)
      if (lab[i] == Background && (lab[i - 1] || lab[i + 1] || lab[i - g.size[0]] || lab[i + g.size[0]])) ++rim;
  }
  EXPECT_GE(bgExact + rim, bg);
  EXPECT_GT(double(bgExact) / double(bg), 0.99);
  EXPECT_GT(double(bloodExact) / double(blood), 0.8);  // ... and blood flat, edges anti-aliased
}

TEST(Phantom, TruthWarpsEachPhaseOntoTheNextInsideMyocardium) {
  for (const char* name : {"clean", "through-plane"}) {
    const auto& ph = simulated(name);
    Residuals r = warpResidual(ph);
    ASSERT_GT(r.voxels, 10000u) << name;
    // Tissue carried by the truth lands on tissue of the same kind, phase to phase ...
    EXPECT_GT(r.labelKeptWarped, 0.97) << name;
    // ... and chained from end-diastole to end-systole (phase 9 of 25), where
    // staying in place would leave the wall for a large share of it.
    auto [chained, still] = chainedLabelTransport(ph, 9);
    // (Through-plane: the field is sampled trilinearly across 8 mm slices.)
    EXPECT_GT(chained, std::string(name) == "clean" ? 0.95 : 0.93) << name << ": chained " << chained;
    std::printf("%s: myocardium kept phase-to-phase %.4f (unwarped %.4f); ED->ES chained %.4f, unmoved %.4f\n", name,
                r.labelKeptWarped, r.labelKeptUnwarped, chained, still);
    EXPECT_LT(still, chained - 0.15) << name << ": chained " << chained << ", unmoved " << still;
  }
  // In-plane motion (clean): intensities match after warping, trilinear
  // interpolation being all that is left; through-plane motion at 8 mm
  // slices is beyond what trilinear sampling across slices can resolve.
  const auto& ph = simulated("clean");
  Residuals r = warpResidual(ph);
  const double myo = ph.scene.leftVentricle.myocardiumIntensity;
  EXPECT_LT(r.warped, 0.25 * r.unwarped) << "warped " << r.warped << ", unwarped " << r.unwarped;
  EXPECT_LT(r.warped / myo, 0.02) << "warped " << r.warped;
}

TEST(Phantom, CavityVolumeFollowsTheScenesCurve) {
  for (const char* name : {"clean", "through-plane"}) {
    const auto& ph = simulated(name);
    const auto& g = ph.image.geometry();
    const double voxelMm3 = g.spacingMm[0] * g.spacingMm[1] * g.spacingMm[2];
    const double ef = ph.scene.leftVentricle.ejectionFraction;
    std::vector<double> measured;
    for (size_t t = 0; t < g.size[3]; ++t) {
      size_t count = 0;
      const std::uint8_t* lab = ph.labelsOf(t);
      for (size_t i = 0; i < g.voxelsPerPhase(); ++i) count += lab[i] == BloodPool;
      measured.push_back(double(count) * voxelMm3);
    }
    // Against the curve the scene asks for: V(t) = V_ED (1 - EF c(t)).
    CycleShape shape;
    shape.endSystole = ph.scene.leftVentricle.endSystoleFraction;
    shape.earlyFillingEnd = shape.endSystole + 0.2;
    size_t es = 0;
    for (size_t t = 0; t < g.size[3]; ++t) {
      const double expected = 1 - ef * contraction(double(t) / double(g.size[3]), shape);
      // Voxel counting at 8 mm slices: the base plane cuts the stack coarsely.
      EXPECT_NEAR(measured[t] / measured[0], expected, std::string(name) == "clean" ? 0.02 : 0.06) << name << " phase " << t;
      if (measured[t] < measured[es]) es = t;
    }
    EXPECT_NEAR(measured[0], ph.cavityVolumeMm3[0], 0.05 * ph.cavityVolumeMm3[0]) << name;
    // End-systole at about a third of the cycle, and the ejection fraction
    // the scene asks for, counted (not through the same contraction curve).
    EXPECT_NEAR(double(es) / double(g.size[3]), 0.35, 0.05) << name;
    EXPECT_NEAR(1 - measured[es] / measured[0], ef, std::string(name) == "clean" ? 0.03 : 0.07) << name << ": the counted ejection fraction";
  }
  // The curve itself: at rest at end-diastole, fully contracted at end-systole.
  CycleShape shape;
  EXPECT_NEAR(contraction(0.0, shape), 0.0, 1e-9);
  EXPECT_NEAR(contraction(shape.endSystole, shape), 1.0, 1e-9);
}

TEST(Phantom, StaticDistractorsHaveExactlyZeroDisplacement) {
  for (const char* name : {"distractors", "hard"}) {
    const auto& ph = simulated(name);
    const auto& g = ph.image.geometry();
    size_t staticVoxels = 0, moved = 0, changed = 0;
    for (size_t t = 0; t < g.size[3]; ++t) {
      const std::uint8_t* lab = ph.labelsOf(t);
      const float* u = ph.displacement.phase(t);
      for (size_t i = 0; i < g.voxelsPerPhase(); ++i) {
        if (lab[i] != StaticTissue) continue;
        ++staticVoxels;
        moved += u[3 * i] != 0.0f || u[3 * i + 1] != 0.0f || u[3 * i + 2] != 0.0f;
        if (std::string(name) == "distractors") changed += ph.image.phase(t)[i] != ph.image.phase(0)[i];
      }
    }
    EXPECT_GT(staticVoxels, 100000u) << name;
    EXPECT_EQ(moved, 0u) << name;
    EXPECT_EQ(changed, 0u) << name;
  }
  // The heart does move: peak myocardial displacement of several mm.
  const auto& ph = simulated("distractors");
  float peak = 0;
  for (size_t i = 0; i < ph.labels.size(); ++i)
    if (ph.labels[i] == Myocardium) {
      const float* u = ph.displacement.data.data() + 3 * i;
      peak = std::max(peak, std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]));
    }
  EXPECT_GT(peak, 1.0f);
  EXPECT_LT(peak, 12.0f);
}

TEST(Phantom, RicianNoiseStatisticsMatchSigma) {
  const double sigma = 40, A = 800;
  Scene s = parseScene(R"({"grid":{"size":[160,160,6],"phases":6},"effects":[{"type":"ricianNoise","sigma":40}]})", "noise.json");
  Scene clean = s;
  clean.effects.clear();
  const PhantomResult noisy = simulatePhantom(s), flat = simulatePhantom(clean);
  // Background (truth 0): Rayleigh. Blood interior (truth exactly A): Rician.
  std::vector<double> bg, blood;
  const size_t n = noisy.labels.size();
  for (size_t i = 0; i < n; ++i) {
    if (flat.image.voxels()[i] == 0.0f && noisy.labels[i] == Background) bg.push_back(noisy.image.voxels()[i]);
    if (flat.image.voxels()[i] == float(A)) blood.push_back(noisy.image.voxels()[i]);
  }
  auto meanVar = [](const std::vector<double>& v) {
    double m = 0, q = 0;
    for (double x : v) m += x;
    m /= double(v.size());
    for (double x : v) q += (x - m) * (x - m);
    return std::pair{m, q / double(v.size() - 1)};
  };
  ASSERT_GT(bg.size(), 50000u);
  ASSERT_GT(blood.size(), 5000u);
  auto [mb, vb] = meanVar(bg);
  EXPECT_NEAR(mb, sigma * std::sqrt(M_PI / 2), 0.02 * sigma * std::sqrt(M_PI / 2));
  EXPECT_NEAR(vb, (4 - M_PI) / 2 * sigma * sigma, 0.04 * (4 - M_PI) / 2 * sigma * sigma);
  // Rician mean sigma sqrt(pi/2) L_{1/2}(-A^2 / 2 sigma^2), with L_{1/2}(x) =
  // e^{x/2} [(1 - x) I0(-x/2) - x I1(-x/2)]; e^{x/2} I(.) taken together to stay finite.
  const double x = -A * A / (2 * sigma * sigma);
  const double e0 = std::exp(x / 2 + std::log(std::cyl_bessel_i(0.0, -x / 2)));
  const double e1 = std::exp(x / 2 + std::log(std::cyl_bessel_i(1.0, -x / 2)));
  const double mean = sigma * std::sqrt(M_PI / 2) * ((1 - x) * e0 - x * e1);
  const double var = 2 * sigma * sigma + A * A - mean * mean;
  auto [mr, vr] = meanVar(blood);
  EXPECT_NEAR(mr, mean, 0.005 * mean);
  EXPECT_NEAR(vr, var, 0.05 * var);
  // Deterministic: the same scene gives the same bytes, noise and all.
  const auto again = simulatePhantom(s);
  const auto& g = noisy.image.geometry();
  ASSERT_EQ(again.image.geometry().size, g.size);
  EXPECT_EQ(std::memcmp(again.image.voxels(), noisy.image.voxels(), g.voxelsPerPhase() * g.size[3] * sizeof(float)), 0);
  EXPECT_EQ(again.labels, noisy.labels);
}

TEST(Phantom, StrainIntensityBrightensThickeningMyocardium) {
  const auto& plain = simulated("distractors");
  const auto& strained = simulated("strain-intensity");
  // Mean myocardium intensity at end-systole vs end-diastole.
  auto meanMyo = [](const PhantomResult& ph, size_t t) {
    double s = 0;
    size_t n = 0;
    const std::uint8_t* lab = ph.labelsOf(t);
    for (size_t i = 0; i < ph.image.geometry().voxelsPerPhase(); ++i)
      if (lab[i] == Myocardium) s += ph.image.phase(t)[i], ++n;
    return s / double(n);
  };
  const size_t es = 9;  // 9/25 = 0.36 of the cycle
  EXPECT_NEAR(meanMyo(plain, es) / meanMyo(plain, 0), 1.0, 0.03);
  EXPECT_GT(meanMyo(strained, es) / meanMyo(strained, 0), 1.15);
}

TEST(Phantom, DicomRoundTripAndTruthFilesReadByItk) {
  const auto& ph = simulated("clean");
  test::ScratchDir dir;
  const fs::path out = dir.path / "phantom";
  writePhantom(ph, out);
  Cine4D back = dicom::loadCineFromPath(out / "dicom");
  const auto &a = ph.image.geometry(), &b = back.geometry();
  ASSERT_EQ(a.size, b.size);
  for (int d = 0; d < 3; ++d) {
    EXPECT_NEAR(a.spacingMm[size_t(d)], b.spacingMm[size_t(d)], 1e-9);
    EXPECT_NEAR(a.originMm[size_t(d)], b.originMm[size_t(d)], 1e-9);
  }
  EXPECT_EQ(a.direction, b.direction);
  EXPECT_EQ(std::memcmp(ph.image.voxels(), back.voxels(), a.voxelsPerPhase() * a.size[3] * sizeof(float)), 0);
  for (size_t t = 0; t < a.size[3]; ++t) EXPECT_NEAR(back.triggerTimesMs[t], ph.image.triggerTimesMs[t], 1e-6);
  EXPECT_EQ(back.seriesInstanceUid, ph.image.seriesInstanceUid);

  using VecImage = itk::Image<itk::Vector<float, 3>, 3>;
  auto reader = itk::ImageFileReader<VecImage>::New();
  reader->SetFileName((out / "truth" / "displacement_t07.mha").string());
  reader->Update();
  const VecImage* u = reader->GetOutput();
  EXPECT_EQ(u->GetLargestPossibleRegion().GetSize()[2], 12u);
  EXPECT_NEAR(u->GetSpacing()[2], 8.0, 1e-9);
  const float* truth = ph.displacement.phase(7);
  size_t diff = 0;
  for (size_t i = 0; i < a.voxelsPerPhase(); ++i)
    for (unsigned k = 0; k < 3; ++k) diff += u->GetBufferPointer()[i][k] != truth[3 * i + k];
  EXPECT_EQ(diff, 0u);
  using LabelImage = itk::Image<unsigned char, 4>;
  auto lr = itk::ImageFileReader<LabelImage>::New();
  lr->SetFileName((out / "truth" / "labels.mha").string());
  lr->Update();
  EXPECT_EQ(std::memcmp(lr->GetOutput()->GetBufferPointer(), ph.labels.data(), ph.labels.size()), 0);
  // A second write into the same folder is refused, leaving it intact.
  EXPECT_THROW(writePhantom(ph, out), std::runtime_error);
  EXPECT_TRUE(fs::exists(out / "truth" / "labels.mha"));
}

TEST(Phantom, CancelStopsSimulation) {
  Progress p;
  p.cancel();
  EXPECT_THROW(simulatePhantom(loadScene("clean"), p), Cancelled);
}
