#include "PhantomSimulator.h"

#include "CardiacCycle.h"
#include "HeartModel.h"
#include "StudyLabel.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <functional>
#include <map>
#include <mutex>
#include <numbers>
#include <random>
#include <thread>

namespace motiontf::phantom {
namespace {

std::uint64_t mix(std::uint64_t x) {  // splitmix64: independent streams per slice
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

std::uint64_t streamSeed(std::uint64_t seed, std::uint64_t pass, std::uint64_t a, std::uint64_t b = 0) {
  return mix(mix(mix(seed ^ (pass << 56)) ^ a) ^ (b << 20));
}

// How a voxel of slice z at phase t is sampled: the geometric effects
// (gating jitter, breathing drift, slice profile) and strain intensity
// change this; only passes that the scene lists touch it.
struct Sampling {
  std::vector<std::pair<double, double>> profile{{0.0, 1.0}};  // (offset along z in mm, weight)
  std::vector<double> timeShift;                                 // per slice, fraction of the cycle
  std::function<Vec3(size_t z, size_t t)> drift;                 // heart translation, mm
  bool strain = false;
  double strainGain = 0;
};

void forEachTask(size_t tasks, int threads, Progress& progress, const std::string& what, const std::function<void(size_t)>& fn) {
  std::atomic<size_t> next{0}, done{0};
  std::atomic<bool> stop{false};
  std::exception_ptr error;
  std::mutex m;
  auto work = [&](bool reporter) {
    for (size_t i; !stop && (i = next++) < tasks;) {
      if (progress.cancelled()) {
        stop = true;
        break;
      }
      try {
        fn(i);
      } catch (...) {
        std::lock_guard lock(m);
        if (!error) error = std::current_exception();
        stop = true;
      }
      ++done;
      if (reporter) progress.report(double(done) / double(tasks), what);
    }
  };
  std::vector<std::thread> pool;
  for (int k = 1; k < threads; ++k) pool.emplace_back(work, false);
  work(true);
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
  progress.checkCancelled();
}

} // namespace

std::string phantomSeriesUid(const Scene& scene) {
  // Over the canonical scene text: stable across runs and builds.
  return "2.25." + std::to_string(mix(dicom::fnv1a(scene.canonicalJson)));
}

PhantomResult simulatePhantom(const Scene& scene, Progress& progress, const SimulateOptions& options) {
  const auto& G = scene.grid;
  CineGeometry g;
  g.size = {size_t(G.size[0]), size_t(G.size[1]), size_t(G.size[2]), size_t(G.phases)};
  g.spacingMm = G.spacingMm;
  for (int d = 0; d < 3; ++d) g.originMm[size_t(d)] = -0.5 * double(G.size[size_t(d)] - 1) * G.spacingMm[size_t(d)];  // grid centre at 0

  PhantomResult res{scene, Cine4D(g), MotionField4D(g), {}, {}, {}, {}};
  const size_t nx = g.size[0], ny = g.size[1], nz = g.size[2], nt = g.size[3];
  const size_t perPhase = g.voxelsPerPhase();
  res.labels.assign(perPhase * nt, 0);
  res.voxelsPerPhase = perPhase;
  const Vec3 lvCentre = scene.leftVentricle.centreOffsetMm;
  const HeartModel heart(scene, lvCentre);
  CycleShape cycle;
  cycle.endSystole = scene.leftVentricle.endSystoleFraction;
  cycle.earlyFillingEnd = cycle.endSystole + 0.2;
  for (size_t t = 0; t < nt; ++t) {
    res.contraction.push_back(contraction(double(t) / double(nt), cycle));
    res.cavityVolumeMm3.push_back(heart.cavityVolumeMm3(res.contraction.back()));
  }

  // ---- sampling passes: each runs only when the scene lists it ------------
  Sampling S;
  S.timeShift.assign(nz, 0.0);
  if (const EffectSpec* e = scene.effect("gatingJitter")) {
    // Each slice position is triggered on its own beats: its phases are late
    // or early by a fixed offset (normal, clipped at 3 sigma).
    std::mt19937_64 rng(streamSeed(scene.seed, 1, 0));
    std::normal_distribution<double> n(0.0, e->sigmaMs);
    for (size_t z = 0; z < nz; ++z) S.timeShift[z] = std::clamp(n(rng), -3 * e->sigmaMs, 3 * e->sigmaMs) / G.rrIntervalMs;
    res.passesRun.push_back("gatingJitter");
  }
  if (const EffectSpec* e = scene.effect("breathingDrift")) {
    Vec3 dir = e->direction;
    const double len = std::hypot(dir[0], dir[1], dir[2]);
    for (auto& v : dir) v /= len;
    std::vector<double> phase0(nz, 0.0);
    std::mt19937_64 rng(streamSeed(scene.seed, 2, 0));
    std::uniform_real_distribution<double> u(0.0, 2 * std::numbers::pi);
    for (size_t z = 0; z < nz; ++z) phase0[z] = e->perSliceBreathHold ? u(rng) : 0.0;
    const double A = e->amplitudeMm, bpc = e->breathsPerCycle;
    S.drift = [=](size_t z, size_t t) {
      const double s = A * std::sin(2 * std::numbers::pi * bpc * double(t) / double(nt) + phase0[z]);
      return Vec3{s * dir[0], s * dir[1], s * dir[2]};
    };
    res.passesRun.push_back("breathingDrift");
  }
  if (const EffectSpec* e = scene.effect("sliceProfile")) {
    // The slice integrates the object over its profile along z: FWHM = thickness.
    S.profile.clear();
    const int n = e->samples;
    const bool gauss = e->shape == "gaussian";
    const double sigma = e->thicknessMm / 2.3548200450309493;
    const double half = gauss ? 2.5 * sigma : 0.5 * e->thicknessMm;
    double wsum = 0;
    for (int k = 0; k < n; ++k) {
      const double off = n == 1 ? 0.0 : -half + 2 * half * (double(k) + 0.5) / double(n) ;
      const double w = gauss ? std::exp(-0.5 * off * off / (sigma * sigma)) : 1.0;
      S.profile.emplace_back(off, w);
      wsum += w;
    }
    for (auto& p : S.profile) p.second /= wsum;
    res.passesRun.push_back("sliceProfile");
  }
  if (const EffectSpec* e = scene.effect("strainIntensity")) {
    S.strain = true;
    S.strainGain = e->gain;
    res.passesRun.push_back("strainIntensity");
  }
  const double myoIntensity = scene.leftVentricle.myocardiumIntensity;
  auto driftAt = [&](size_t z, size_t t) { return S.drift ? S.drift(z, t % nt) : Vec3{0, 0, 0}; };
  auto contractionAt = [&](size_t z, size_t t) { return contraction(double(t) / double(nt) + S.timeShift[z], cycle); };

  const int threads = options.threads > 0 ? options.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  auto centreOf = [&](size_t x, size_t y, size_t z) {
    return Vec3{g.originMm[0] + double(x) * g.spacingMm[0], g.originMm[1] + double(y) * g.spacingMm[1],
                g.originMm[2] + double(z) * g.spacingMm[2]};
  };

  // ---- static tissue: the same in every phase, so rendered once ------------
  std::vector<float> staticImage;
  std::vector<std::uint8_t> staticLabel;
  if (!scene.distractors.empty()) {
    staticImage.assign(perPhase, 0.0f);
    staticLabel.assign(perPhase, 0);
    forEachTask(nz, threads, progress, "static tissue", [&](size_t z) {
      for (size_t y = 0; y < ny; ++y)
        for (size_t x = 0; x < nx; ++x) {
          const Vec3 p = centreOf(x, y, z);
          const size_t i = (z * ny + y) * nx + x;
          double v = 0;
          for (const auto& [off, w] : S.profile) v += w * heart.distractors({p[0], p[1], p[2] + off}).intensity;
          staticImage[i] = float(v);
          staticLabel[i] = heart.distractors(p).label;
        }
    });
  }

  // ---- anatomy, motion and labels, one task per (phase, slice) -------------
  forEachTask(nt * nz, threads, progress, "simulating phantom", [&](size_t task) {
    const size_t t = task / nz, z = task % nz;
    const double c = contractionAt(z, t), cNext = contractionAt(z, t + 1);
    const Vec3 d = driftAt(z, t), dNext = driftAt(z, t + 1);
    const double reach = std::hypot(d[0], d[1], d[2]);
    float* img = res.image.phase(t) + z * nx * ny;
    float* u = res.displacement.phase(t) + z * nx * ny * 3;
    std::uint8_t* lab = res.labels.data() + t * perPhase + z * nx * ny;
    // Warm starts for the inverse map: the offset X - x found at the previous
    // voxel of the row, per profile sample and for the centre.
    std::vector<Vec3> lastOffset(S.profile.size() + 1, Vec3{0, 0, 0});
    for (size_t y = 0; y < ny; ++y)
      for (size_t x = 0; x < nx; ++x) {
        const size_t i = y * nx + x;
        const Vec3 p = centreOf(x, y, z);
        const size_t iv = z * nx * ny + i;
        double value = staticImage.empty() ? 0.0 : staticImage[iv];
        std::uint8_t label = staticLabel.empty() ? 0 : staticLabel[iv];
        for (size_t k = 0; k < S.profile.size(); ++k) {
          const auto [off, w] = S.profile[k];
          const Vec3 q{p[0], p[1], p[2] + off};
          if (heart.mayShowHeart(q, reach)) {
            double strain = 0;
            const Vec3 X = heart.inverse(q, c, d, S.strain ? &strain : nullptr, &lastOffset[k]);
            lastOffset[k] = {X[0] - q[0], X[1] - q[1], X[2] - q[2]};
            AnatomySample h = heart.heart(X);
            if (S.strain && h.myocardium) h.intensity += myoIntensity * h.myocardiumWeight * S.strainGain * strain;
            value += w * h.intensity;
          }
        }
        img[i] = float(value);
        // Truth at the voxel centre (the slice centre, whatever its profile).
        if (heart.inMovingDomain(p, reach)) {
          const Vec3 X = heart.inverse(p, c, d, nullptr, &lastOffset.back());
          lastOffset.back() = {X[0] - p[0], X[1] - p[1], X[2] - p[2]};
          label = std::max<std::uint8_t>(label, heart.heart(X).label);
          const Vec3 next = heart.forward(X, cNext, dNext);
          u[3 * i + 0] = float(next[0] - p[0]);
          u[3 * i + 1] = float(next[1] - p[1]);
          u[3 * i + 2] = float(next[2] - p[2]);
        }
        lab[i] = label;
      }
  });

  // ---- image passes ---------------------------------------------------------
  if (const EffectSpec* e = scene.effect("ricianNoise")) {
    // Magnitude of a complex signal with independent Gaussian noise of
    // standard deviation sigma in each channel (Gudbjartsson & Patz 1995).
    const double sigma = e->sigma ? *e->sigma : scene.leftVentricle.bloodIntensity / *e->snr;
    forEachTask(nt * nz, threads, progress, "adding Rician noise", [&](size_t task) {
      const size_t t = task / nz, z = task % nz;
      std::mt19937_64 rng(streamSeed(scene.seed, 3, t, z));
      std::normal_distribution<double> n(0.0, sigma);
      float* img = res.image.phase(t) + z * nx * ny;
      for (size_t i = 0; i < nx * ny; ++i) {
        const double re = img[i] + n(rng), im = n(rng);
        img[i] = float(std::sqrt(re * re + im * im));
      }
    });
    res.passesRun.push_back("ricianNoise");
  }

  // Stored as a scanner stores magnitude images: non-negative integers.
  float* v = res.image.voxels();
  for (size_t i = 0; i < perPhase * nt; ++i) v[i] = std::clamp(std::round(v[i]), 0.0f, 32767.0f);

  Cine4D& cine = res.image;
  cine.rrIntervalMs = G.rrIntervalMs;
  cine.triggerTimesFromHeader = true;
  for (size_t t = 0; t < nt; ++t) cine.triggerTimesMs.push_back(G.rrIntervalMs * double(t) / double(nt));
  cine.triggerTimesPerSliceMs.assign(nz, cine.triggerTimesMs);  // nominal: jitter is what the scanner did not know
  cine.seriesInstanceUid = phantomSeriesUid(scene);
  cine.studyLabel = dicom::studyLabelFromUid(cine.seriesInstanceUid);
  cine.seriesDescription = "motiontf phantom " + scene.name;
  return res;
}

} // namespace motiontf::phantom
