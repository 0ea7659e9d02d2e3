#include "MotionEvidence.h"

#include "Trilinear.h"

#include <algorithm>
#include <cmath>

namespace motiontf::flow {
namespace {

// 9 voxels times the 0.99 quantile of chi^2 with 9 degrees of freedom over 9 (21.67 / 9).
constexpr double kChangeThreshold = 9 * 21.666 / 9;

NoiseEstimate noiseOfSamples(std::vector<float> s) {
  NoiseEstimate e;
  if (s.empty()) return e;
  std::sort(s.begin(), s.end());
  const double zero = std::min(0.0, double(s.front()));
  // What the array sets to its lowest value (masked or zero-filled regions)
  // says nothing of the noise: the mode is looked for in the rest.
  const float lowest = s.front();
  s.erase(s.begin(), std::upper_bound(s.begin(), s.end(), lowest));
  if (s.empty()) return e;
  const double p99 = s[std::size_t(0.99 * double(s.size() - 1))] - zero;
  const double median = s[s.size() / 2] - zero;
  // Histogram of the lower half: the background's Rayleigh mode is its peak.
  constexpr int kBins = 128;
  std::vector<double> h(kBins, 0);
  // Bins no finer than the data's own step (integer pixels would comb the histogram).
  double quantum = 1e300;
  for (std::size_t i = 1; i < s.size() && double(s[i]) - zero < median; ++i)
    if (s[i] > s[i - 1]) quantum = std::min(quantum, double(s[i]) - double(s[i - 1]));
  const double width = std::max(median / kBins, quantum < 1e300 ? quantum : 0.0);
  double sigma = 0;
  if (width > 0) {
    for (float x : s) {
      const double d = double(x) - zero;
      if (d >= median) break;
      h[std::min<std::size_t>(kBins - 1, std::size_t(std::max(0.0, d) / width))] += 1;  // (wide bins: the top bin takes the rest)
    }
    std::vector<double> sm(kBins, 0);  // [1 4 6 4 1]/16: one spurious bin is not a mode
    for (int b = 0; b < kBins; ++b)
      for (int k = -2; k <= 2; ++k) sm[size_t(b)] += (k == 0 ? 6 : std::abs(k) == 1 ? 4 : 1) / 16.0 * h[size_t(std::clamp(b + k, 0, kBins - 1))];
    // The highest bin: in a magnitude image the background is the commonest
    // intensity below the median (a first local maximum would be a counting
    // fluctuation where the Rayleigh density starts at zero).
    int best = 0;
    for (int b = 1; b < kBins; ++b)
      if (sm[size_t(b)] > sm[size_t(best)]) best = b;
    if (sm[size_t(best)] > 0) sigma = (best + 0.5) * width;
  }
  // A Rayleigh background is dark: a peak above a tenth of the bright end is
  // tissue or texture (no background in view, or not a magnitude image).
  if (sigma > 0.1 * p99) sigma = 0;
  e.zero = zero;
  e.floor = 1e-3 * p99;
  e.sigma = std::max(sigma, e.floor);
  e.tissueLow = zero + 2 * e.sigma;
  e.tissueHigh = zero + 4 * e.sigma;
  return e;
}

// The estimate's scale replaced by `sigma`, its tissue ramp with it.
NoiseEstimate withSigma(NoiseEstimate e, double sigma) {
  e.sigma = sigma;
  e.tissueLow = e.zero + 2 * sigma;
  e.tissueHigh = e.zero + 4 * sigma;
  return e;
}

// One sampled voxel of a phase pair: its two values and its in-plane
// gradient energy (central differences on the first phase).
struct PairSample {
  float a, b;
  double gradient2;
};

void samplePairs(const float* a, const float* b, std::size_t nx, std::size_t ny, std::size_t count, std::size_t stride, std::vector<PairSample>& out) {
  for (std::size_t i = 0; i < count; i += stride) {
    const std::size_t x = i % nx, y = (i / nx) % ny;
    if (x == 0 || y == 0 || x + 1 == nx || y + 1 == ny) continue;
    const float gx = a[i + 1] - a[i - 1], gy = a[i + nx] - a[i - nx];
    if (std::isfinite(a[i]) && std::isfinite(b[i]) && std::isfinite(gx) && std::isfinite(gy)) out.push_back({a[i], b[i], double(gx) * gx + double(gy) * gy});
  }
}

// Noise seen directly (MotionEvidence.h): over the samples in signal, the
// flatter half, 1.4826 times the median of |a - b| / sqrt 2 (0: noise-free);
// -1 under 2000 samples in signal.
double pairNoise(std::vector<PairSample> s, const NoiseEstimate& mode) {
  if (s.empty()) return -1;
  std::vector<float> values;
  for (const auto& p : s) values.push_back(p.a);
  std::sort(values.begin(), values.end());
  values.erase(values.begin(), std::upper_bound(values.begin(), values.end(), values.front()));
  const double above = values.empty() ? mode.tissueHigh : std::max(mode.tissueHigh, double(values[values.size() / 2]));
  std::erase_if(s, [&](const PairSample& p) { return !(p.a > above && p.b > above); });
  if (s.size() < 2000) return -1;
  std::nth_element(s.begin(), s.begin() + long(s.size() / 2), s.end(), [](const PairSample& l, const PairSample& r) { return l.gradient2 < r.gradient2; });
  s.resize(s.size() / 2);
  std::vector<double> d;
  for (const auto& p : s) d.push_back(std::abs(double(p.a) - double(p.b)) / std::sqrt(2.0));
  std::nth_element(d.begin(), d.begin() + long(d.size() / 2), d.end());
  return 1.4826 * d[d.size() / 2];
}

// The pairs' estimate combined with the mode's.
NoiseEstimate combine(const NoiseEstimate& mode, double t) {
  if (t < 0) return mode;
  // Each estimate fails upward: the pairs' where most of the view moves (a
  // heart-filled view), the mode's where the background is masked so that
  // its peak is dark tissue. The lower is used; a mode at the floor is none
  // found (no dark background in view).
  const bool modeFound = mode.sigma > mode.floor;
  return withSigma(mode, std::max(modeFound ? std::min(t, mode.sigma) : t, mode.floor));
}

} // namespace

NoiseEstimate estimateNoise(const float* values, std::size_t n) {
  const std::size_t stride = std::max<std::size_t>(1, n >> 20);
  std::vector<float> s;
  for (std::size_t i = 0; i < n; i += stride)
    if (std::isfinite(values[i])) s.push_back(values[i]);
  return noiseOfSamples(std::move(s));
}

NoiseEstimate estimateNoise(const Cine4D& cine) {
  const auto& g = cine.geometry();
  const std::size_t nv = g.voxelsPerPhase(), nt = g.size[3], n = nv * nt;
  const NoiseEstimate mode = estimateNoise(cine.voxels(), n);
  if (nt < 2 || nv == 0) return mode;
  // Each phase beside the next (the wrap pair spans the gating gap: left
  // out); the quietest pair (diastasis) is the one least changed by motion.
  const std::size_t stride = std::max<std::size_t>(1, n >> 20);
  double quietest = -1;
  for (std::size_t t = 0; t + 1 < nt; ++t) {
    std::vector<PairSample> pairs;
    samplePairs(cine.phase(t), cine.phase(t + 1), g.size[0], g.size[1], nv, stride, pairs);
    const double p = pairNoise(std::move(pairs), mode);
    if (p >= 0 && (quietest < 0 || p < quietest)) quietest = p;
  }
  return combine(mode, quietest);
}

double noiseFloor(const Cine4D& cine) {
  const NoiseEstimate e = estimateNoise(cine);
  return e.zero + 3 * e.sigma;
}

std::vector<float> motionEvidence(const Volume& I, const Volume& J, const MotionField4D& field, std::size_t fieldPhase, double scale, const NoiseEstimate& noise) {
  const std::size_t nx = I.size[0], ny = I.size[1], nz = I.size[2], n = I.count();
  std::vector<float> out(n, 0.0f);
  const auto& g = field.geometry;
  if (n == 0 || J.count() != n || g.size[0] != nx || g.size[1] != ny || g.size[2] != nz || fieldPhase >= g.size[3] || field.data.size() != 3 * n * g.size[3])
    return out;
  std::vector<double> r0(n), rv(n);
  for (std::size_t z = 0; z < nz; ++z)
    for (std::size_t y = 0; y < ny; ++y)
      for (std::size_t x = 0; x < nx; ++x) {
        const std::size_t i = (z * ny + y) * nx + x;
        const double a = std::isfinite(I.data[i]) ? I.data[i] : 0.0;
        const double b = std::isfinite(J.data[i]) ? J.data[i] : 0.0;
        r0[i] = (a - b) * (a - b);
        const std::array<float, 3> u = field.inImageAxes(fieldPhase, i, scale);
        if (u[0] == 0 && u[1] == 0 && u[2] == 0) {
          rv[i] = r0[i];  // the sample at the voxel itself: J there
          continue;
        }
        double w;
        sampleTrilinear<1>(J.data.data(), J.size, double(x) + u[0] / I.spacingMm[0], double(y) + u[1] / I.spacingMm[1],
                           double(z) + u[2] / I.spacingMm[2], &w);
        rv[i] = std::isfinite(w) ? (a - w) * (a - w) : r0[i];
      }
  const double s2 = 2 * noise.sigma * noise.sigma;
  const double ramp = noise.tissueHigh - noise.tissueLow;
  for (std::size_t z = 0; z < nz; ++z)
    for (std::size_t y = 0; y < ny; ++y)
      for (std::size_t x = 0; x < nx; ++x) {
        const std::size_t i = (z * ny + y) * nx + x;
        const double a = std::isfinite(I.data[i]) ? I.data[i] : 0.0;
        const double tissue = ramp > 0 ? std::clamp((a - noise.tissueLow) / ramp, 0.0, 1.0) : (a > noise.tissueLow ? 1.0 : 0.0);
        if (tissue == 0) continue;
        double e0 = 0, ev = 0;
        for (long dy = -1; dy <= 1; ++dy)
          for (long dx = -1; dx <= 1; ++dx) {
            const long qx = long(x) + dx, qy = long(y) + dy;
            if (qx < 0 || qy < 0 || qx >= long(nx) || qy >= long(ny)) continue;
            const std::size_t j = (z * ny + std::size_t(qy)) * nx + std::size_t(qx);
            e0 += r0[j], ev += rv[j];
          }
        // Change detection: over 9 voxels, pure noise gives e0 ~ 2 sigma^2 chi^2_9,
        // below 9 * 2.41 * 2 sigma^2 with probability 0.99. Below that the
        // voxel shows no change to explain; the evidence ramps in up to twice it.
        const double significant = std::clamp((e0 - kChangeThreshold * s2) / (kChangeThreshold * s2 + 1e-30), 0.0, 1.0);
        const double explained = e0 > 0 ? std::clamp((e0 - ev) / e0, 0.0, 1.0) : 0.0;
        out[i] = float(tissue * significant * explained);
      }
  return out;
}

} // namespace motiontf::flow
