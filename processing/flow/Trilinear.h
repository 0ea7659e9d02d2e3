#pragma once
// Trilinear sampling at a continuous voxel index (x fastest), clamped to the
// grid, of `Comps` interleaved values per voxel: what the study-level passes
// (evidence, cycle closure, contour propagation) share. The flow kernels and
// their reference keep their own copies, written as their twins.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>

namespace motiontf::flow {

template <int Comps, typename T>
inline void sampleTrilinear(const T* f, const std::array<std::size_t, 3>& n, double px, double py, double pz, double* out) {
  const double p[3] = {px, py, pz};
  long i0[3];
  double t[3];
  for (int d = 0; d < 3; ++d) {
    const double c = std::isfinite(p[d]) ? std::clamp(p[d], 0.0, double(n[std::size_t(d)] - 1)) : 0.0;  // never index by NaN
    i0[d] = std::min(long(std::floor(c)), long(n[std::size_t(d)]) - 1);
    t[d] = c - double(i0[d]);
  }
  for (int c = 0; c < Comps; ++c) out[c] = 0;
  for (int k = 0; k < 8; ++k) {
    double w = 1;
    long q[3];
    for (int d = 0; d < 3; ++d) {
      const int bit = (k >> d) & 1;
      q[d] = std::min(i0[d] + bit, long(n[std::size_t(d)]) - 1);
      w *= bit ? t[d] : 1 - t[d];
    }
    if (w == 0) continue;
    const T* v = f + Comps * ((std::size_t(q[2]) * n[1] + std::size_t(q[1])) * n[0] + std::size_t(q[0]));
    for (int c = 0; c < Comps; ++c) out[c] += w * double(v[c]);
  }
}

} // namespace motiontf::flow
