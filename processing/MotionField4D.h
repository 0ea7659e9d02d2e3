#pragma once
// A dense 3D displacement field per cardiac phase, on the grid of a Cine4D.
// Phase t holds, for every voxel centre of phase t, the displacement in mm
// (patient LPS axes, as the image's physical space) that carries it to where
// the same tissue is at phase t + 1; the last phase wraps to phase 0
// (the cardiac cycle is periodic).
#include "Cine4D.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <vector>

namespace motiontf {

// |u| of one displacement (three values), in double.
inline double speedOf(const float* u) { return std::sqrt(double(u[0]) * u[0] + double(u[1]) * u[1] + double(u[2]) * u[2]); }

struct MotionField4D {
  CineGeometry geometry;       // size[3] = number of phases
  std::vector<float> data;     // [t][z][y][x][component], component fastest
  // [t][z][y][x] in [0, 1]: the evidence that the voxel is tissue that moved
  // as its displacement says (flow/MotionEvidence.h). Empty: not computed,
  // every voxel counts fully.
  std::vector<float> evidence;

  MotionField4D() = default;
  explicit MotionField4D(const CineGeometry& g) : geometry(g), data(g.voxelsPerPhase() * g.size[3] * 3, 0.0f) {}

  const float* evidenceOf(std::size_t t) const { return evidence.empty() ? nullptr : evidence.data() + t * geometry.voxelsPerPhase(); }
  float* phase(std::size_t t) { return data.data() + t * geometry.voxelsPerPhase() * 3; }
  const float* phase(std::size_t t) const { return data.data() + t * geometry.voxelsPerPhase() * 3; }
  // Phase t from 3 values per voxel along the image axes (as the flow gives them).
  void setPhaseFromImageAxes(std::size_t t, const std::vector<float>& v) {
    const auto& D = geometry.direction;  // columns are the image axes in patient space
    float* dst = phase(t);
    for (std::size_t i = 0; i < geometry.voxelsPerPhase(); ++i)
      for (std::size_t k = 0; k < 3; ++k)
        dst[3 * i + k] = float(D[k * 3 + 0] * v[3 * i] + D[k * 3 + 1] * v[3 * i + 1] + D[k * 3 + 2] * v[3 * i + 2]);
  }
  // Voxel i of phase t along the image axes (mm), times `scale` (-1: the reverse).
  std::array<float, 3> inImageAxes(std::size_t t, std::size_t i, double scale = 1) const {
    const auto& D = geometry.direction;
    const float* u = phase(t) + 3 * i;
    std::array<float, 3> v;
    for (std::size_t a = 0; a < 3; ++a) v[a] = float(scale * (D[a] * u[0] + D[3 + a] * u[1] + D[6 + a] * u[2]));
    return v;
  }
  // Every voxel of phase t along the image axes, times `scale`.
  std::vector<float> phaseInImageAxes(std::size_t t, double scale = 1) const {
    std::vector<float> v(3 * geometry.voxelsPerPhase());
    for (std::size_t i = 0; i < geometry.voxelsPerPhase(); ++i) {
      const auto w = inImageAxes(t, i, scale);
      std::copy(w.begin(), w.end(), v.begin() + std::ptrdiff_t(3 * i));
    }
    return v;
  }
  std::array<float, 3> at(std::size_t x, std::size_t y, std::size_t z, std::size_t t) const {
    const auto& s = geometry.size;
    const float* p = phase(t) + (((z * s[1] + y) * s[0]) + x) * 3;
    return {p[0], p[1], p[2]};
  }
};

} // namespace motiontf
