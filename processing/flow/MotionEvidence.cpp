#include "MotionEvidence.h"

#include "Trilinear.h"
#include "VectorLanes.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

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

// One row (y, z) of the residuals: r0 = (I - J)^2 at the voxel, rv =
// (I - J(x + v))^2 with J sampled trilinearly where the field moves it (v
// the field along the image axes, times `scale`), r0 where it does not or
// where the sample is not finite. For a J with finite values only:
// sampleTrilinear<1> with all eight corners read, a corner of zero weight
// adding a zero that changes no residual, so that the loop runs across
// voxels in vector lanes with the same values (this file is built without
// fused multiply-adds). residualsAnyJ is the same for any J.
struct RowArgs {
  const float* I;       // the row of I
  const float* J;       // all of J
  const float* u;       // the row of the field (3 floats a voxel, patient axes)
  double D[9];          // the field's direction (columns: the image axes)
  double scale, spacing[3];
  int nx, ny, nz, y, z;
};

__attribute__((always_inline)) inline void residualRowBody(const RowArgs& A, double* __restrict r0, double* __restrict rv) {
  const int nx = A.nx, ny = A.ny, lastX = A.nx - 1, lastY = A.ny - 1, lastZ = A.nz - 1;
  const double D0 = A.D[0], D1 = A.D[1], D2 = A.D[2], D3 = A.D[3], D4 = A.D[4], D5 = A.D[5], D6 = A.D[6], D7 = A.D[7], D8 = A.D[8];
  const float* __restrict I = A.I;
  const float* __restrict J = A.J;
  const float* __restrict u = A.u;
  const float* __restrict Jrow = A.J + (std::size_t(A.z) * std::size_t(ny) + std::size_t(A.y)) * std::size_t(nx);
  for (int x = 0; x < nx; ++x) {
    // Widened first, then tested (the same values; a float test feeding a
    // double select keeps the compiler from vectorising the loop).
    const double ia = I[x], jb = Jrow[x];
    const double a = std::isfinite(ia) ? ia : 0.0;
    const double b = std::isfinite(jb) ? jb : 0.0;
    const double e0 = (a - b) * (a - b);
    // MotionField4D::inImageAxes, voxel by voxel.
    const double f0 = u[3 * x], f1 = u[3 * x + 1], f2 = u[3 * x + 2];
    // Rounded to float, as the field's voxel is, then widened again.
    const double v0 = float(A.scale * (D0 * f0 + D3 * f1 + D6 * f2));
    const double v1 = float(A.scale * (D1 * f0 + D4 * f1 + D7 * f2));
    const double v2 = float(A.scale * (D2 * f0 + D5 * f1 + D8 * f2));
    const bool still = (v0 == 0) & (v1 == 0) & (v2 == 0);  // the sample at the voxel itself: J there
    const double cx = clampToGrid(double(x) + v0 / A.spacing[0], double(lastX));
    const double cy = clampToGrid(double(A.y) + v1 / A.spacing[1], double(lastY));
    const double cz = clampToGrid(double(A.z) + v2 / A.spacing[2], double(lastZ));
    const int ix = int(cx), iy = int(cy), iz = int(cz);
    const int x0 = ix < lastX ? ix : lastX, y0 = iy < lastY ? iy : lastY, z0 = iz < lastZ ? iz : lastZ;
    const int x1 = x0 < lastX ? x0 + 1 : lastX, y1 = y0 < lastY ? y0 + 1 : lastY, z1 = z0 < lastZ ? z0 + 1 : lastZ;
    const double tx = cx - double(x0), ty = cy - double(y0), tz = cz - double(z0);
    const double wz0 = 1 - tz, wy0 = 1 - ty, wx0 = 1 - tx;
    const int r00 = (z0 * ny + y0) * nx, r01 = (z0 * ny + y1) * nx, r10 = (z1 * ny + y0) * nx, r11 = (z1 * ny + y1) * nx;
    // Corners in sampleTrilinear's order (z, then y, then x), its weights as it makes them.
    double w = 0;
    w += wx0 * wy0 * wz0 * double(J[r00 + x0]);
    w += tx * wy0 * wz0 * double(J[r00 + x1]);
    w += wx0 * ty * wz0 * double(J[r01 + x0]);
    w += tx * ty * wz0 * double(J[r01 + x1]);
    w += wx0 * wy0 * tz * double(J[r10 + x0]);
    w += tx * wy0 * tz * double(J[r10 + x1]);
    w += wx0 * ty * tz * double(J[r11 + x0]);
    w += tx * ty * tz * double(J[r11 + x1]);
    const double ev = (a - w) * (a - w);
    r0[x] = e0;
    rv[x] = still | !std::isfinite(w) ? e0 : ev;
  }
}

void residualRowBaseline(const RowArgs& A, double* r0, double* rv) { residualRowBody(A, r0, rv); }

// The same residuals voxel by voxel through sampleTrilinear<1>, which reads
// only the corners of non-zero weight: for any J.
void residualsAnyJ(const Volume& I, const Volume& J, const MotionField4D& field, std::size_t fieldPhase, double scale, double* r0, double* rv) {
  const std::size_t nx = I.size[0], ny = I.size[1], nz = I.size[2];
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
}
#if defined(MOTIONTF_VECTOR_LANES)
__attribute__((target("avx2"))) void residualRowAvx2(const RowArgs& A, double* r0, double* rv) { residualRowBody(A, r0, rv); }
__attribute__((target("avx512f"))) void residualRowAvx512(const RowArgs& A, double* r0, double* rv) { residualRowBody(A, r0, rv); }
#endif

using RowFunction = void (*)(const RowArgs&, double*, double*);

// The widest this processor runs, chosen on the first call.
RowFunction residualRow() {
#if defined(MOTIONTF_VECTOR_LANES)
  static const RowFunction best = LaneBuilds<RowFunction>{residualRowAvx512, residualRowAvx2, residualRowBaseline}.widest();
#else
  static const RowFunction best = residualRowBaseline;
#endif
  return best;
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

double noiseFloor(const NoiseEstimate& e) { return e.zero + 3 * e.sigma; }

double noiseFloor(const Cine4D& cine) { return noiseFloor(estimateNoise(cine)); }

std::vector<float> motionEvidence(const Volume& I, const Volume& J, const MotionField4D& field, std::size_t fieldPhase, double scale, const NoiseEstimate& noise) {
  const std::size_t nx = I.size[0], ny = I.size[1], nz = I.size[2], n = I.count();
  std::vector<float> out(n, 0.0f);
  const auto& g = field.geometry;
  if (n == 0 || J.count() != n || g.size[0] != nx || g.size[1] != ny || g.size[2] != nz || fieldPhase >= g.size[3] || field.data.size() != 3 * n * g.size[3])
    return out;
  if (n > std::size_t(std::numeric_limits<int>::max())) throw std::length_error("motionEvidence: a phase of more than 2^31 voxels");
  std::vector<double> r0(n), rv(n);
  // A J with a value that is not finite takes the plain path, where a
  // corner of zero weight is not read at all.
  if (!std::all_of(J.data.begin(), J.data.end(), [](float v) { return std::isfinite(v); })) {
    residualsAnyJ(I, J, field, fieldPhase, scale, r0.data(), rv.data());
  } else {
    RowArgs args{};
    args.J = J.data.data();
    for (int k = 0; k < 9; ++k) args.D[k] = g.direction[std::size_t(k)];
    args.scale = scale;
    for (int k = 0; k < 3; ++k) args.spacing[k] = I.spacingMm[std::size_t(k)];
    args.nx = int(nx), args.ny = int(ny), args.nz = int(nz);
    const RowFunction row = residualRow();
    const float* fieldPhaseData = field.phase(fieldPhase);
    for (std::size_t z = 0; z < nz; ++z)
      for (std::size_t y = 0; y < ny; ++y) {
        const std::size_t i = (z * ny + y) * nx;
        args.I = I.data.data() + i;
        args.u = fieldPhaseData + 3 * i;
        args.y = int(y), args.z = int(z);
        row(args, r0.data() + i, rv.data() + i);
      }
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
