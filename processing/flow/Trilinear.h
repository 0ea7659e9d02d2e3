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
  std::size_t i0[3], i1[3];
  double t[3];
  for (int d = 0; d < 3; ++d) {
    const std::size_t last = n[std::size_t(d)] - 1;
    const double c = std::isfinite(p[d]) ? std::clamp(p[d], 0.0, double(last)) : 0.0;  // never index by NaN
    i0[d] = std::min(std::size_t(c), last);  // c >= 0: truncation is floor
    i1[d] = std::min(i0[d] + 1, last);
    t[d] = c - double(i0[d]);
  }
  for (int c = 0; c < Comps; ++c) out[c] = 0;
  // Corners in the order x fastest; those of zero weight are not read (a
  // point on a grid line or at a voxel reads 4, 2 or 1).
  for (int kz = 0; kz < 2; ++kz) {
    const double wz = kz ? t[2] : 1 - t[2];
    if (wz == 0) continue;
    for (int ky = 0; ky < 2; ++ky) {
      const double wy = ky ? t[1] : 1 - t[1];
      if (wy == 0) continue;
      const T* row = f + Comps * (((kz ? i1[2] : i0[2]) * n[1] + (ky ? i1[1] : i0[1])) * n[0]);
      for (int kx = 0; kx < 2; ++kx) {
        const double w = (kx ? t[0] : 1 - t[0]) * wy * wz;
        if (w == 0) continue;
        const T* v = row + Comps * (kx ? i1[0] : i0[0]);
        for (int c = 0; c < Comps; ++c) out[c] += w * double(v[c]);
      }
    }
  }
}

} // namespace motiontf::flow
