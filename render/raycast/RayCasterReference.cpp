// The plain C++ twin of resources/kernels/raycast.cl: the same steps in
// double precision, written for clarity. Tests compare the two.
#include "RayCaster.h"

#include "RaySetup.h"

#include <algorithm>
#include <cmath>

namespace motiontf::render {
namespace {

using detail::kBlock;
using detail::RaySetup;
using V3 = std::array<double, 3>;

// Trilinear sample of `comps` values per voxel at continuous index p (clamped).
void sampleAt(std::span<const float> vol, int comps, const std::array<std::size_t, 3>& n, const V3& p, double* out) {
  long i0[3];
  double t[3];
  for (int d = 0; d < 3; ++d) {
    const double hi = double(n[size_t(d)] - 1);
    const double q = std::min(std::max(p[size_t(d)], 0.0), hi);
    i0[d] = std::min(long(std::floor(q)), long(n[size_t(d)]) - 1);
    t[d] = q - double(i0[d]);
  }
  for (int c = 0; c < comps; ++c) out[c] = 0;
  for (int k = 0; k < 8; ++k) {
    long q[3];
    double w = 1;
    for (int d = 0; d < 3; ++d) {
      const int bit = (k >> d) & 1;
      q[d] = std::min(i0[d] + bit, long(n[size_t(d)]) - 1);
      w *= bit ? t[d] : 1 - t[d];
    }
    if (w == 0) continue;
    const std::size_t i = (std::size_t(q[2]) * n[1] + std::size_t(q[1])) * n[0] + std::size_t(q[0]);
    for (int c = 0; c < comps; ++c) out[c] += w * double(vol[i * size_t(comps) + size_t(c)]);
  }
}

double unit(double v) { return std::fmin(std::fmax(v, 0.0), 1.0); }  // NaN -> 0

V3 transformPoint(const std::array<double, 16>& m, const V3& p, double w, double& outW) {
  V3 r;
  for (int i = 0; i < 3; ++i) r[size_t(i)] = m[size_t(4 * i)] * p[0] + m[size_t(4 * i + 1)] * p[1] + m[size_t(4 * i + 2)] * p[2] + m[size_t(4 * i + 3)] * w;
  outW = m[12] * p[0] + m[13] * p[1] + m[14] * p[2] + m[15] * w;
  return r;
}

// Slab intersection of the ray o + t d with [lo, hi]; false when it misses.
bool slab(const V3& o, const V3& d, const V3& lo, const V3& hi, double& t0, double& t1) {
  t0 = -1e300, t1 = 1e300;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[size_t(a)]) < 1e-300) {
      if (o[size_t(a)] < lo[size_t(a)] || o[size_t(a)] > hi[size_t(a)]) return false;
      continue;
    }
    double u = (lo[size_t(a)] - o[size_t(a)]) / d[size_t(a)], v = (hi[size_t(a)] - o[size_t(a)]) / d[size_t(a)];
    if (u > v) std::swap(u, v);
    t0 = std::max(t0, u), t1 = std::min(t1, v);
  }
  return t0 <= t1;
}

} // namespace

FrameBuffers raycastReference(const tf::TfDesign& D, const RenderInputs& in, const Camera& cam, const RenderSettings& s) {
  checkInputs(D, in, cam, s);
  const RaySetup R = detail::makeRaySetup(D, in, cam, s);
  const auto& g = in.grid;
  const auto& n = g.size;
  const std::size_t N = g.count();
  const int W = cam.width, H = cam.height;
  FrameBuffers fb;
  fb.width = W, fb.height = H;
  fb.colour.assign(size_t(W) * size_t(H) * 4, 0.0f);
  fb.motion.assign(size_t(W) * size_t(H) * 2, 0.0f);
  fb.opacity.assign(size_t(W) * size_t(H), 0.0f);
  if (!in.labels.empty()) fb.labelOpacity.assign(size_t(W) * size_t(H), 0.0f);
  const unsigned uses = D.attributes() | (s.shading ? unsigned(tf::UsesI) : 0u);
  const std::function<tf::Rgb(double)> lut = [&](double x) { return D.colourMap.at(x); };

  auto attributesAt = [&](const V3& p) {
    tf::AttributeSample a;
    double v;
    if (uses & tf::UsesI) sampleAt(in.attributes[0], 1, n, p, &v), a.I = unit(v);
    if (uses & tf::UsesGI) sampleAt(in.attributes[1], 1, n, p, &v), a.gI = unit(v);
    if (uses & tf::UsesMu) sampleAt(in.attributes[2], 1, n, p, &v), a.mu = unit(v);
    if (uses & tf::UsesGMu) sampleAt(in.attributes[3], 1, n, p, &v), a.gmu = unit(v);
    if (uses & tf::UsesEv) sampleAt(in.attributes[4], 1, n, p, &v), a.ev = unit(v);
    return a;
  };
  // Pre-classification: the design per voxel, premultiplied, then interpolated.
  std::vector<float> classified;
  if (s.classification == Classification::Pre) {
    classified.resize(N * 4);
    for (std::size_t i = 0; i < N; ++i) {
      tf::AttributeSample a;
      if (uses & tf::UsesI) a.I = unit(in.attributes[0][i]);
      if (uses & tf::UsesGI) a.gI = unit(in.attributes[1][i]);
      if (uses & tf::UsesMu) a.mu = unit(in.attributes[2][i]);
      if (uses & tf::UsesGMu) a.gmu = unit(in.attributes[3][i]);
      if (uses & tf::UsesEv) a.ev = unit(in.attributes[4][i]);
      const double alpha = D.curve.at(D.opacity.evaluate(a));
      const tf::Rgb c = alpha > 0 ? D.colour.evaluateColour(a, lut) : tf::Rgb{0, 0, 0};
      for (int k = 0; k < 3; ++k) classified[4 * i + size_t(k)] = float(c[size_t(k)] * alpha);
      classified[4 * i + 3] = float(alpha);
    }
  }
  const double dirs[9] = {g.direction[0], g.direction[1], g.direction[2], g.direction[3], g.direction[4], g.direction[5], g.direction[6], g.direction[7], g.direction[8]};

  for (int py = 0; py < H; ++py)
    for (int px = 0; px < W; ++px) {
      const double nx = 2 * (px + 0.5) / W - 1, ny = 2 * (py + 0.5) / H - 1;
      double wn, wf;
      V3 nearW = transformPoint(R.invPV, {nx, ny, -1}, 1, wn), farW = transformPoint(R.invPV, {nx, ny, 1}, 1, wf);
      for (int k = 0; k < 3; ++k) nearW[size_t(k)] /= wn, farW[size_t(k)] /= wf;
      const V3 segW{farW[0] - nearW[0], farW[1] - nearW[1], farW[2] - nearW[2]};
      const double L = std::sqrt(segW[0] * segW[0] + segW[1] * segW[1] + segW[2] * segW[2]);
      if (!(L > 0)) continue;
      V3 o, d;
      for (int a = 0; a < 3; ++a) {
        const double* M = &R.worldToIndex[size_t(4 * a)];
        o[size_t(a)] = M[0] * nearW[0] + M[1] * nearW[1] + M[2] * nearW[2] + M[3];
        d[size_t(a)] = M[0] * segW[0] + M[1] * segW[1] + M[2] * segW[2];
      }
      double t0, t1;
      if (!slab(o, d, R.boxLo, R.boxHi, t0, t1)) continue;
      t0 = std::max(t0, 0.0), t1 = std::min(t1, 1.0);
      if (t0 > t1) continue;
      const double dt = R.stepMm / L;
      const double expo = R.stepMm / s.opacityUnitMm;
      const V3 light{-segW[0] / L, -segW[1] / L, -segW[2] / L};
      double T = 1, C[3] = {0, 0, 0}, M3[3] = {0, 0, 0}, P3[3] = {0, 0, 0}, Wsum = 0, Lab = 0;
      long steps = long(std::floor((t1 - t0) / dt)) + 1, first = 0;
      if (s.emptySpaceSkipping) {
        // March only across the occupied box, on the same sample positions.
        double u0, u1;
        if (!R.anyOccupied || !slab(o, d, R.occupiedLo, R.occupiedHi, u0, u1)) steps = 0;
        else {
          first = std::max(0l, long(std::ceil((u0 - t0) / dt - 1e-3)));
          steps = std::min(steps, long(std::floor((u1 - t0) / dt + 1e-3)) + 1);
        }
      }
      for (long k = first; k < steps; ++k) {
        const double t = t0 + double(k) * dt;
        const V3 p{o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]};
        if (s.emptySpaceSkipping) {
          int b[3];
          for (int a = 0; a < 3; ++a)
            b[a] = std::clamp(int(std::floor(std::clamp(p[size_t(a)], 0.0, double(n[size_t(a)] - 1)) / kBlock[size_t(a)])), 0, R.blocks[size_t(a)] - 1);
          if (!R.occupied[size_t((b[2] * R.blocks[1] + b[1]) * R.blocks[0] + b[0])]) {
            // Leave the block: the first sample past its far face.
            V3 lo, hi;
            for (int a = 0; a < 3; ++a) lo[size_t(a)] = double(b[a] * kBlock[size_t(a)]), hi[size_t(a)] = double((b[a] + 1) * kBlock[size_t(a)]);
            double u0, u1;
            if (slab(o, d, lo, hi, u0, u1)) {
              const long next = long(std::ceil((u1 - t0) / dt - 1e-3));
              if (next > k + 1) k = next - 1;
            }
            continue;
          }
        }
        double alpha;
        tf::Rgb rgb;
        if (s.classification == Classification::Pre) {
          double c4[4];
          sampleAt(classified, 4, n, p, c4);
          alpha = c4[3];
          if (!(alpha > 0)) continue;
          rgb = {c4[0] / alpha, c4[1] / alpha, c4[2] / alpha};
        } else {
          const tf::AttributeSample a = attributesAt(p);
          alpha = D.curve.at(D.opacity.evaluate(a));
          if (!(alpha > 0)) continue;
          rgb = D.colour.evaluateColour(a, lut);
        }
        if (s.shading) {
          double gi[3];
          for (int a = 0; a < 3; ++a) {
            V3 pa = p, pb = p;
            pa[size_t(a)] = std::min(p[size_t(a)] + 1, double(n[size_t(a)] - 1));
            pb[size_t(a)] = std::max(p[size_t(a)] - 1, 0.0);
            double va, vb;
            sampleAt(in.attributes[0], 1, n, pa, &va);
            sampleAt(in.attributes[0], 1, n, pb, &vb);
            const double span = (pa[size_t(a)] - pb[size_t(a)]) * g.spacingMm[size_t(a)];
            gi[a] = span > 0 ? (va - vb) / span : 0;
          }
          const double gw[3] = {dirs[0] * gi[0] + dirs[1] * gi[1] + dirs[2] * gi[2], dirs[3] * gi[0] + dirs[4] * gi[1] + dirs[5] * gi[2],
                                dirs[6] * gi[0] + dirs[7] * gi[1] + dirs[8] * gi[2]};
          const double gl = std::sqrt(gw[0] * gw[0] + gw[1] * gw[1] + gw[2] * gw[2]);
          if (gl > 1e-6) {
            const double diff = std::abs((gw[0] * light[0] + gw[1] * light[1] + gw[2] * light[2]) / gl);
            const double spec = std::pow(diff, 20.0);
            for (double& c : rgb) c = std::min(1.0, c * (0.3 + 0.7 * diff) + 0.2 * spec);
          }
        }
        const double as = 1 - std::pow(1 - std::min(alpha, 1.0), expo);
        const double w = T * as;
        for (int c = 0; c < 3; ++c) C[c] += w * rgb[size_t(c)];
        if (!in.displacementMm.empty()) {
          double v[3];
          sampleAt(in.displacementMm, 3, n, p, v);
          for (int c = 0; c < 3; ++c) M3[c] += w * (std::isfinite(v[c]) ? v[c] : 0.0);
        }
        const V3 pw{nearW[0] + t * segW[0], nearW[1] + t * segW[1], nearW[2] + t * segW[2]};
        for (int c = 0; c < 3; ++c) P3[c] += w * pw[size_t(c)];
        Wsum += w;
        if (!in.labels.empty()) {
          std::size_t q[3];
          for (int a = 0; a < 3; ++a) q[a] = std::size_t(std::clamp(long(std::nearbyint(p[size_t(a)])), 0l, long(n[size_t(a)]) - 1));
          if (in.labels[(q[2] * n[1] + q[1]) * n[0] + q[0]] == in.heartLabel) Lab += w;
        }
        T *= 1 - as;
        if (1 - T >= s.earlyTermination) break;
      }
      const std::size_t pix = size_t(py) * size_t(W) + size_t(px);
      for (int c = 0; c < 3; ++c) fb.colour[4 * pix + size_t(c)] = float(C[c]);
      fb.colour[4 * pix + 3] = float(1 - T);
      fb.opacity[pix] = float(1 - T);
      if (!fb.labelOpacity.empty()) fb.labelOpacity[pix] = float(Lab);
      if (Wsum > 1e-6 && !in.displacementMm.empty()) {
        // Project the composited point and the point it moves to.
        const V3 pm{P3[0] / Wsum, P3[1] / Wsum, P3[2] / Wsum};
        const V3 pn{pm[0] + M3[0] / Wsum, pm[1] + M3[1] / Wsum, pm[2] + M3[2] / Wsum};
        double wa, wb;
        const V3 ca = transformPoint(R.PV, pm, 1, wa), cb = transformPoint(R.PV, pn, 1, wb);
        if (wa > 1e-12 && wb > 1e-12) {
          const double mx = (cb[0] / wb - ca[0] / wa) * 0.5 * W, my = (cb[1] / wb - ca[1] / wa) * 0.5 * H;
          if (std::isfinite(mx) && std::isfinite(my)) fb.motion[2 * pix] = float(mx), fb.motion[2 * pix + 1] = float(my);
        }
      }
    }
  return fb;
}

} // namespace motiontf::render
