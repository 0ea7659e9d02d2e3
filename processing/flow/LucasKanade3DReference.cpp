// The plain C++ twin of resources/kernels/lucas_kanade_3d.cl: the same steps
// in double precision, written for clarity. Tests compare the two.
#include "LucasKanade3D.h"

#include "SymmetricEigen3.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>

namespace motiontf::flow {
namespace {

using Grid = std::array<std::size_t, 3>;

struct Field {  // `comps` values per voxel
  Grid size;
  int comps;
  std::vector<double> v;
  Field(Grid s, int c) : size(s), comps(c), v(s[0] * s[1] * s[2] * size_t(c), 0.0) {}
  double& at(std::size_t i, int c) { return v[i * size_t(comps) + size_t(c)]; }
  double at(std::size_t i, int c) const { return v[i * size_t(comps) + size_t(c)]; }
};

std::size_t idx(const Grid& s, std::size_t x, std::size_t y, std::size_t z) { return (z * s[1] + y) * s[0] + x; }
long clampl(long v, long lo, long hi) { return std::max(lo, std::min(hi, v)); }

// [1 4 6 4 1]/16 along one axis, indices clamped at the borders.
Field smoothAxis(const Field& in, int axis) {
  static const double w[5] = {1 / 16.0, 4 / 16.0, 6 / 16.0, 4 / 16.0, 1 / 16.0};
  Field out(in.size, in.comps);
  const Grid& s = in.size;
  for (std::size_t z = 0; z < s[2]; ++z)
    for (std::size_t y = 0; y < s[1]; ++y)
      for (std::size_t x = 0; x < s[0]; ++x) {
        long p[3] = {long(x), long(y), long(z)};
        for (int c = 0; c < in.comps; ++c) {
          double acc = 0;
          for (int k = -2; k <= 2; ++k) {
            long q[3] = {p[0], p[1], p[2]};
            q[axis] = clampl(q[axis] + k, 0, long(s[size_t(axis)]) - 1);
            acc += w[k + 2] * in.at(idx(s, size_t(q[0]), size_t(q[1]), size_t(q[2])), c);
          }
          out.at(idx(s, x, y, z), c) = acc;
        }
      }
  return out;
}

Field downsample(const Field& fine, const PyramidLevel& coarse) {
  Field s = fine;
  for (int d = 0; d < 3; ++d)
    if (coarse.halved[size_t(d)]) s = smoothAxis(s, d);
  Field out(coarse.size, fine.comps);
  for (std::size_t z = 0; z < coarse.size[2]; ++z)
    for (std::size_t y = 0; y < coarse.size[1]; ++y)
      for (std::size_t x = 0; x < coarse.size[0]; ++x) {
        const std::size_t fx = coarse.halved[0] ? 2 * x : x, fy = coarse.halved[1] ? 2 * y : y, fz = coarse.halved[2] ? 2 * z : z;
        for (int c = 0; c < fine.comps; ++c) out.at(idx(coarse.size, x, y, z), c) = s.at(idx(fine.size, fx, fy, fz), c);
      }
  return out;
}

// Trilinear sample at a continuous index, clamped to the grid.
double sampleAt(const Field& f, int c, double fx, double fy, double fz) {
  const Grid& s = f.size;
  double p[3] = {fx, fy, fz};
  long i0[3];
  double t[3];
  for (int d = 0; d < 3; ++d) {
    const double hi = double(s[size_t(d)] - 1);
    p[d] = std::min(std::max(p[d], 0.0), hi);
    i0[d] = std::min(long(std::floor(p[d])), long(s[size_t(d)]) - 1);
    t[d] = p[d] - double(i0[d]);
  }
  double acc = 0;
  for (int k = 0; k < 8; ++k) {
    long q[3];
    double w = 1;
    for (int d = 0; d < 3; ++d) {
      const int bit = (k >> d) & 1;
      q[d] = std::min(i0[d] + bit, long(s[size_t(d)]) - 1);
      w *= bit ? t[d] : 1 - t[d];
    }
    if (w != 0.0) acc += w * f.at(idx(s, size_t(q[0]), size_t(q[1]), size_t(q[2])), c);
  }
  return acc;
}

// Central differences in physical units; one-sided at borders; 0 across an
// axis of size 1, and along z when its spacing is given as 0 (a level that
// solves in-plane).
Field gradient(const Field& I, const std::array<double, 3>& h) {
  const Grid& s = I.size;
  Field g(s, 3);
  for (std::size_t z = 0; z < s[2]; ++z)
    for (std::size_t y = 0; y < s[1]; ++y)
      for (std::size_t x = 0; x < s[0]; ++x) {
        const std::size_t p[3] = {x, y, z};
        for (int d = 0; d < 3; ++d) {
          const std::size_t n = s[size_t(d)];
          if (n == 1 || (d == 2 && !(h[2] > 0))) continue;
          std::size_t a[3] = {x, y, z}, b[3] = {x, y, z};
          a[d] = p[d] == 0 ? 0 : p[d] - 1;
          b[d] = p[d] + 1 == n ? n - 1 : p[d] + 1;
          const double span = double(b[d] - a[d]) * h[size_t(d)];
          g.at(idx(s, x, y, z), d) = (I.at(idx(s, b[0], b[1], b[2]), 0) - I.at(idx(s, a[0], a[1], a[2]), 0)) / span;
        }
      }
  return g;
}

// Window sums: one axis at a time, neighbours outside the grid left out.
Field boxSum(Field f, const std::array<int, 3>& window) {
  const Grid& s = f.size;
  for (int d = 0; d < 3; ++d) {
    const long r = window[size_t(d)] / 2;
    if (r == 0) continue;
    Field out(s, f.comps);
    for (std::size_t z = 0; z < s[2]; ++z)
      for (std::size_t y = 0; y < s[1]; ++y)
        for (std::size_t x = 0; x < s[0]; ++x) {
          const long p[3] = {long(x), long(y), long(z)};
          for (int c = 0; c < f.comps; ++c) {
            double acc = 0;
            for (long k = -r; k <= r; ++k) {
              long q[3] = {p[0], p[1], p[2]};
              q[d] += k;
              if (q[d] < 0 || q[d] >= long(s[size_t(d)])) continue;
              acc += f.at(idx(s, size_t(q[0]), size_t(q[1]), size_t(q[2])), c);
            }
            out.at(idx(s, x, y, z), c) = acc;
          }
        }
    f = std::move(out);
  }
  return f;
}

// Solves the symmetric 3x3 system A u = r (A = a00 a01 a02 a11 a12 a22) by
// its adjugate; none when A is not positive definite.
std::optional<std::array<double, 3>> solveSpd3(const double* A, const double* r) {
  const double c00 = A[3] * A[5] - A[4] * A[4], c01 = A[2] * A[4] - A[1] * A[5], c02 = A[1] * A[4] - A[2] * A[3];
  const double c11 = A[0] * A[5] - A[2] * A[2], c12 = A[1] * A[2] - A[0] * A[4], c22 = A[0] * A[3] - A[1] * A[1];
  const double det = A[0] * c00 + A[1] * c01 + A[2] * c02;
  if (!(det > 0)) return std::nullopt;
  return std::array<double, 3>{(c00 * r[0] + c01 * r[1] + c02 * r[2]) / det, (c01 * r[0] + c11 * r[1] + c12 * r[2]) / det,
                               (c02 * r[0] + c12 * r[1] + c22 * r[2]) / det};
}

} // namespace

void medianFilterReference(std::vector<float>& v, const std::vector<float>& confidence, const std::array<std::size_t, 3>& size) {
  const std::size_t nx = size[0], ny = size[1], nz = size[2], r = kMedianTaps / 2;
  // Along `axis` (0: x, 1: y) of `in` into `out`, at every voxel where `where` says so.
  auto pass = [&](const std::vector<float>& in, std::vector<float>& out, int axis, auto where) {
    const std::size_t n = axis == 0 ? nx : ny, stride = axis == 0 ? 1 : nx;
    std::vector<float> window;
    for (std::size_t i = 0; i < nx * ny * nz; ++i) {
      if (!where(i)) continue;
      const std::size_t p = axis == 0 ? i % nx : (i / nx) % ny;
      const std::size_t first = p < r ? 0 : p - r, last = std::min(n - 1, p + r);
      for (std::size_t c = 0; c < 3; ++c) {
        window.clear();
        for (std::size_t q = first; q <= last; ++q) window.push_back(in[3 * (i + q * stride - p * stride) + c]);
        const auto middle = window.begin() + long(window.size() / 2);
        std::nth_element(window.begin(), middle, window.end());
        out[3 * i + c] = *middle;
      }
    }
  };
  // Non-finite values count as 0, as the field is copied out of both implementations.
  std::vector<float> copied = v, alongX(v.size());
  for (float& x : copied)
    if (!std::isfinite(x)) x = 0.0f;
  pass(copied, alongX, 0, [](std::size_t) { return true; });
  pass(alongX, v, 1, [&](std::size_t i) { return confidence[i] > 0; });
}

PairFlow lucasKanade3DReference(const Volume& I0, const Volume& J0, const FlowParams& given) {
  given.validate();
  const FlowParams P = given.resolvedFor(I0.spacingMm);
  if (I0.size != J0.size || I0.data.size() != I0.count() || J0.data.size() != J0.count())
    throw std::invalid_argument("lucasKanade3D: the two volumes must have the same grid");
  PairFlow out;
  const std::size_t N = I0.count();
  out.displacementMm.assign(3 * N, 0.0f);
  out.confidence.assign(N, 0.0f);
  if (N == 0) return out;

  std::vector<float> a = I0.data, b = J0.data;
  const std::size_t bad = sanitise(a) + sanitise(b);
  if (bad) out.warnings.push_back(std::to_string(bad) + " non-finite input voxels (NaN or Inf) were replaced by 0 before computing flow.");

  const auto levels = pyramidLevels(I0.size, I0.spacingMm, P.levels);
  std::vector<Field> pi, pj;
  pi.emplace_back(I0.size, 1);
  pj.emplace_back(I0.size, 1);
  for (std::size_t i = 0; i < N; ++i) pi[0].v[i] = a[i], pj[0].v[i] = b[i];
  for (std::size_t l = 1; l < levels.size(); ++l) {
    pi.push_back(downsample(pi[l - 1], levels[l]));
    pj.push_back(downsample(pj[l - 1], levels[l]));
  }

  Field v(levels.back().size, 3);
  Field confidence(I0.size, 1);
  std::vector<char> unsolved;
  for (long l = long(levels.size()) - 1; l >= 0; --l) {
    const PyramidLevel& L = levels[size_t(l)];
    const Grid& s = L.size;
    const std::size_t n = s[0] * s[1] * s[2];
    const std::array<int, 3> window = P.windowAt(size_t(l), L.spacingMm);
    const double nWindow = double(window[0]) * window[1] * window[2];
    const double tau = P.minEigenvalue * nWindow;  // thresholds are per window voxel
    if (l < long(levels.size()) - 1) {
      // Flow is in mm: carried to the finer grid by interpolation, not scaled.
      const PyramidLevel& C = levels[size_t(l) + 1];
      Field fine(s, 3);
      for (std::size_t z = 0; z < s[2]; ++z)
        for (std::size_t y = 0; y < s[1]; ++y)
          for (std::size_t x = 0; x < s[0]; ++x)
            for (int c = 0; c < 3; ++c)
              fine.at(idx(s, x, y, z), c) = sampleAt(v, c, C.halved[0] ? 0.5 * double(x) : double(x), C.halved[1] ? 0.5 * double(y) : double(y),
                                                     C.halved[2] ? 0.5 * double(z) : double(z));
      v = std::move(fine);
    }
    const bool inPlane = solvesInPlane(P, size_t(l), levels.size(), L.spacingMm);
    const std::array<double, 3> gradH{L.spacingMm[0], L.spacingMm[1], gradientSpacingZ(P, size_t(l), levels.size(), L.spacingMm)};
    const Field g = gradient(pi[size_t(l)], gradH);
    Field G(s, 6);
    Field Ginv(s, 6);
    Field conf(s, 1);
    std::vector<char> none(n, 0);
    auto solveAll = [&] {
      for (std::size_t i = 0; i < n; ++i) {
        const PseudoInverse3 pinv = pseudoInverse3(&G.v[i * 6], tau, P.minEigenRatio, P.apertureNormalFlow);
        for (int c = 0; c < 6; ++c) Ginv.at(i, c) = pinv.inverse[c];
        conf.at(i, 0) = pinv.confidence;
        none[i] = pinv.solvedDirections == 0;
      }
    };
    if (!P.symmetricGradient) {
      // The tensor of grad I alone, fixed for the level (the symmetric form rebuilds it each iteration).
      Field prod(s, 6);
      for (std::size_t i = 0; i < n; ++i) {
        const double gx = g.at(i, 0), gy = g.at(i, 1), gz = g.at(i, 2);
        prod.at(i, 0) = gx * gx, prod.at(i, 1) = gx * gy, prod.at(i, 2) = gx * gz;
        prod.at(i, 3) = gy * gy, prod.at(i, 4) = gy * gz, prod.at(i, 5) = gz * gz;
      }
      G = boxSum(std::move(prod), window);
      solveAll();
    }
    const Field gJ = P.symmetricGradient ? gradient(pj[size_t(l)], gradH) : Field(Grid{0, 0, 0}, 3);
    std::vector<char> converged(n, 0);
    const auto bounds = flowBounds(levels, size_t(l), P);
    const double* lim = bounds.reachMm.data();
    const double* step = bounds.stepMm.data();
    const int iterations = iterationsAt(P, size_t(l), levels.size(), L.spacingMm);
    for (int it = 0; it < iterations; ++it) {
      Field mis(s, 3);
      if (P.symmetricGradient) {
        // Symmetric gradient: the tensor is rebuilt at the current estimate (see the kernel symmetric_products).
        Field sp(s, 6);
        for (std::size_t z = 0; z < s[2]; ++z)
          for (std::size_t y = 0; y < s[1]; ++y)
            for (std::size_t x = 0; x < s[0]; ++x) {
              const std::size_t i = idx(s, x, y, z);
              const double px = double(x) + v.at(i, 0) / L.spacingMm[0], py = double(y) + v.at(i, 1) / L.spacingMm[1],
                           pz = double(z) + v.at(i, 2) / L.spacingMm[2];
              const double wj = sampleAt(pj[size_t(l)], 0, px, py, pz);
              double gs[3];
              for (int c = 0; c < 3; ++c) gs[c] = 0.5 * (g.at(i, c) + sampleAt(gJ, c, px, py, pz));
              const double d = pi[size_t(l)].at(i, 0) - wj + gs[0] * v.at(i, 0) + gs[1] * v.at(i, 1) + gs[2] * v.at(i, 2);
              sp.at(i, 0) = gs[0] * gs[0], sp.at(i, 1) = gs[0] * gs[1], sp.at(i, 2) = gs[0] * gs[2];
              sp.at(i, 3) = gs[1] * gs[1], sp.at(i, 4) = gs[1] * gs[2], sp.at(i, 5) = gs[2] * gs[2];
              for (int c = 0; c < 3; ++c) mis.at(i, c) = d * gs[c];
            }
        G = boxSum(std::move(sp), window);
        solveAll();
      } else
      for (std::size_t z = 0; z < s[2]; ++z)
        for (std::size_t y = 0; y < s[1]; ++y)
          for (std::size_t x = 0; x < s[0]; ++x) {
            const std::size_t i = idx(s, x, y, z);
            const double wj = sampleAt(pj[size_t(l)], 0, double(x) + v.at(i, 0) / L.spacingMm[0], double(y) + v.at(i, 1) / L.spacingMm[1],
                                       double(z) + v.at(i, 2) / L.spacingMm[2]);
            // Linearised at this voxel's own estimate (see the kernel's note).
            const double d = pi[size_t(l)].at(i, 0) - wj + g.at(i, 0) * v.at(i, 0) + g.at(i, 1) * v.at(i, 1) + g.at(i, 2) * v.at(i, 2);
            for (int c = 0; c < 3; ++c) mis.at(i, c) = d * g.at(i, c);
          }
      const Field bsum = boxSum(std::move(mis), window);
      std::size_t moving = 0;
      for (std::size_t i = 0; i < n; ++i) {
        if (converged[i]) continue;
        const double* M = &Ginv.v[i * 6];
        const double* S = &G.v[i * 6];
        const double vx = v.at(i, 0), vy = v.at(i, 1), vz = v.at(i, 2);
        const double bx = bsum.at(i, 0) - (S[0] * vx + S[1] * vy + S[2] * vz);
        const double by = bsum.at(i, 1) - (S[1] * vx + S[3] * vy + S[4] * vz);
        const double bz = bsum.at(i, 2) - (S[2] * vx + S[4] * vy + S[5] * vz);
        const double dx = std::clamp(M[0] * bx + M[1] * by + M[2] * bz, -step[0], step[0]);
        const double dy = std::clamp(M[1] * bx + M[3] * by + M[4] * bz, -step[1], step[1]);
        const double dz = std::clamp(M[2] * bx + M[4] * by + M[5] * bz, -step[2], step[2]);
        // Bounded (flowBounds): a diverging voxel can never run away or leave a NaN.
        v.at(i, 0) = std::clamp(v.at(i, 0) + dx, -lim[0], lim[0]);
        v.at(i, 1) = std::clamp(v.at(i, 1) + dy, -lim[1], lim[1]);
        v.at(i, 2) = std::clamp(v.at(i, 2) + dz, -lim[2], lim[2]);
        if (dx * dx + dy * dy + dz * dz < P.epsilonMm * P.epsilonMm) converged[i] = 1;
        else ++moving;
      }
      if (moving == 0) break;
    }
    const bool smoothing = P.smoothness > 0 && P.smoothSweeps > 0;
    const double alpha = levelSmoothness(P, size_t(l), levels.size(), window, l == 0 && P.finestPriorMm > 0 ? flowNoiseSigma(I0, P) : 0);
    if (alpha > 0) {
      // Combined local-global, red-black SOR (see the kernel regularise_rb).
      const Field vd = v;
      for (int sweep = 0; sweep < P.smoothSweeps; ++sweep)
        for (std::size_t parity = 0; parity < 2; ++parity)
          for (std::size_t z = 0; z < s[2]; ++z)
            for (std::size_t y = 0; y < s[1]; ++y)
              for (std::size_t x = (y + z + parity) % 2; x < s[0]; x += 2) {
                const std::size_t i = idx(s, x, y, z);
                double sum[3] = {0, 0, 0};
                int cnt = 0;
                auto add = [&](std::size_t j) {
                  for (int c = 0; c < 3; ++c) sum[c] += v.at(j, c);
                  ++cnt;
                };
                if (x > 0) add(i - 1);
                if (x + 1 < s[0]) add(i + 1);
                if (y > 0) add(i - s[0]);
                if (y + 1 < s[1]) add(i + s[0]);
                if (z > 0) add(i - s[0] * s[1]);
                if (z + 1 < s[2]) add(i + s[0] * s[1]);
                if (cnt == 0) continue;
                // (G + alpha cnt) u = G vd + alpha sum
                double A[6];
                for (int c = 0; c < 6; ++c) A[c] = G.at(i, c);
                A[0] += alpha * cnt, A[3] += alpha * cnt, A[5] += alpha * cnt;
                const double* S = &G.v[i * 6];
                const double r[3] = {S[0] * vd.at(i, 0) + S[1] * vd.at(i, 1) + S[2] * vd.at(i, 2) + alpha * sum[0],
                                     S[1] * vd.at(i, 0) + S[3] * vd.at(i, 1) + S[4] * vd.at(i, 2) + alpha * sum[1],
                                     S[2] * vd.at(i, 0) + S[4] * vd.at(i, 1) + S[5] * vd.at(i, 2) + alpha * sum[2]};
                const auto sol = solveSpd3(A, r);
                if (!sol) continue;
                for (int c = 0; c < 3; ++c) v.at(i, c) = std::clamp(v.at(i, c) + kSorOmega * ((*sol)[size_t(c)] - v.at(i, c)), -lim[c], lim[c]);
              }
    }
    if (l == 0 && P.staticTest >= 0) {
      // The static test (LucasKanade3D.h): no change beyond noise, no motion.
      Field r0(s, 1);
      for (std::size_t i = 0; i < n; ++i) {
        const double d = pi[0].at(i, 0) - pj[0].at(i, 0);
        r0.at(i, 0) = d * d;
      }
      const Field E0 = boxSum(std::move(r0), window);
      const double threshold = staticTestThreshold(P, flowNoiseSigma(I0, P), window);
      for (std::size_t i = 0; i < n; ++i)
        if (!(E0.at(i, 0) > threshold))
          for (int c = 0; c < 3; ++c) v.at(i, c) = 0;
    }
    if (l == 0) {
      if (!smoothing) {
        // Keep only what this level observes: v <- G+ G v (see the kernel), z
        // too unless the level solves in-plane.
        for (std::size_t i = 0; i < n; ++i) {
          const double* S = &G.v[i * 6];
          const double* M = &Ginv.v[i * 6];
          const double vx = v.at(i, 0), vy = v.at(i, 1), vz = v.at(i, 2);
          const double gx = S[0] * vx + S[1] * vy + S[2] * vz, gy = S[1] * vx + S[3] * vy + S[4] * vz, gz = S[2] * vx + S[4] * vy + S[5] * vz;
          v.at(i, 0) = M[0] * gx + M[1] * gy + M[2] * gz;
          v.at(i, 1) = M[1] * gx + M[3] * gy + M[4] * gz;
          if (!inPlane) v.at(i, 2) = M[2] * gx + M[4] * gy + M[5] * gz;
        }
      }
      confidence = conf;
      unsolved = none;
    }
  }
  for (std::size_t i = 0; i < N; ++i) {
    if (unsolved[i]) {
      ++out.unsolved;
      continue;  // zero flow, confidence 0
    }
    for (int c = 0; c < 3; ++c) {
      const double x = v.at(i, c);
      out.displacementMm[3 * i + size_t(c)] = std::isfinite(x) ? float(x) : 0.0f;
    }
    out.confidence[i] = float(confidence.at(i, 0));
  }
  if (P.medianFilter) medianFilterReference(out.displacementMm, out.confidence, I0.size);
  return out;
}

} // namespace motiontf::flow
