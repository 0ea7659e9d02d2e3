#include "CycleClosure.h"

#include "Trilinear.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <thread>
#include <vector>

namespace motiontf::flow {
void closeCycle(MotionField4D& field, Progress& progress) {
  const auto& g = field.geometry;
  const std::size_t nt = g.size[3], n = g.voxelsPerPhase();
  if (nt < 2 || n == 0) return;
  const std::array<std::size_t, 3> size{g.size[0], g.size[1], g.size[2]};
  const auto& D = g.direction;  // columns are the image axes in LPS
  // The uncorrected fields in voxel index units along the image axes.
  std::vector<float> w;
  w.reserve(field.data.size());
  for (std::size_t t = 0; t < nt; ++t) {
    const auto v = field.phaseInImageAxes(t);
    for (std::size_t i = 0; i < v.size(); ++i) w.push_back(float(v[i] / g.spacingMm[i % 3]));
  }
  const unsigned threads = std::max(1u, std::min(8u, std::thread::hardware_concurrency()));
  for (std::size_t t = 0; t < nt; ++t) {
    progress.checkCancelled();
    progress.report(double(t) / double(nt), "closing the cycle: phase " + std::to_string(t + 1) + " of " + std::to_string(nt));
    float* u = field.phase(t);
    auto work = [&](std::size_t begin, std::size_t end) {
      // Blocks of voxels, each carried one step at a time through all of
      // them: independent samples the processor can overlap, where one
      // trajectory's steps wait on each other (the same sums per voxel).
      constexpr std::size_t kBlock = 1024;
      std::vector<double> P(3 * kBlock);
      for (std::size_t b = begin; b < end; b += kBlock) {
        const std::size_t e = std::min(end, b + kBlock);
        auto start = [&](std::size_t i, double* p) {
          p[0] = double(i % size[0]), p[1] = double((i / size[0]) % size[1]), p[2] = double(i / (size[0] * size[1]));
        };
        for (std::size_t i = b; i < e; ++i) start(i, &P[3 * (i - b)]);
        for (std::size_t k = 0; k < nt; ++k) {
          const float* f = w.data() + 3 * n * ((t + k) % nt);
          for (std::size_t i = b; i < e; ++i) {
            double* p = &P[3 * (i - b)];
            double v[3];
            sampleTrilinear<3>(f, size, p[0], p[1], p[2], v);
            p[0] += v[0], p[1] += v[1], p[2] += v[2];
          }
        }
        for (std::size_t i = b; i < e; ++i) {
          double p0[3];
          start(i, p0);
          const double* p = &P[3 * (i - b)];
          // Drift in mm along the image axes, then to patient axes.
          const double d[3] = {(p[0] - p0[0]) * g.spacingMm[0], (p[1] - p0[1]) * g.spacingMm[1], (p[2] - p0[2]) * g.spacingMm[2]};
          for (int k = 0; k < 3; ++k)
            u[3 * i + size_t(k)] -= float((D[size_t(k) * 3] * d[0] + D[size_t(k) * 3 + 1] * d[1] + D[size_t(k) * 3 + 2] * d[2]) / double(nt));
        }
      }
    };
    std::vector<std::jthread> pool;  // joined when it goes out of scope, also on an exception
    for (unsigned k = 0; k < threads; ++k) pool.emplace_back(work, n * k / threads, n * (k + 1) / threads);
  }
}

} // namespace motiontf::flow
