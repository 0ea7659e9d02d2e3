// The plain C++ twin of resources/kernels/compose.cl.
#include "Compose.h"

#include "ComposeDetail.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace motiontf::render {

ReverseBuffer reverseMotionReference(const std::vector<float>& motion, int width, int height, double radiusPx, std::span<const float> opacity) {
  using namespace detail;
  ReverseBuffer out = emptyReverse(motion, width, height, radiusPx);
  const std::size_t N = std::size_t(width) * std::size_t(height);
  if (N == 0) return out;
  checkOpacity(opacity, N);
  std::vector<std::int64_t> sum(2 * N, 0);
  std::vector<std::int32_t> count(N, 0);  // the sum of the landing weights
  Landing L;
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      if (land(motion, width, height, x, y, L)) {
        const std::int32_t w = opacity.empty() ? 1 : opacityWeight(opacity[std::size_t(y) * std::size_t(width) + std::size_t(x)]);
        if (w == 0) continue;
        sum[2 * L.pixel] -= L.fx * w, sum[2 * L.pixel + 1] -= L.fy * w;
        count[L.pixel] += w;
      }
  std::vector<float> avg(2 * N, 0.0f);
  for (std::size_t l = 0; l < N; ++l)
    if (count[l]) {
      out.filled[l] = 1;
      for (int c = 0; c < 2; ++c) avg[2 * l + size_t(c)] = float(double(sum[2 * l + size_t(c)]) / (double(kFixedScale) * count[l]));
    }
  // Holes: the Epanechnikov-weighted mean of the filled neighbours within the radius.
  const int R = int(std::floor(out.radiusPx));
  const double h = out.radiusPx;
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const std::size_t i = std::size_t(y) * std::size_t(width) + std::size_t(x);
      if (out.filled[i]) {
        out.r[2 * i] = avg[2 * i], out.r[2 * i + 1] = avg[2 * i + 1];
        continue;
      }
      double ks = 0, sx = 0, sy = 0;
      for (int dy = -R; dy <= R; ++dy)
        for (int dx = -R; dx <= R; ++dx) {
          const int qx = x + dx, qy = y + dy;
          if (qx < 0 || qy < 0 || qx >= width || qy >= height) continue;
          const std::size_t q = std::size_t(qy) * std::size_t(width) + std::size_t(qx);
          if (!out.filled[q]) continue;
          const double u2 = double(dx * dx + dy * dy) / (h * h);
          if (u2 >= 1) continue;
          const double k = 0.75 * (1 - u2);
          ks += k, sx += k * avg[2 * q], sy += k * avg[2 * q + 1];
        }
      if (ks > 0) out.r[2 * i] = float(sx / ks), out.r[2 * i + 1] = float(sy / ks);
    }
  return out;
}

namespace {

// Bilinear sample of `comps` values per pixel at continuous pixel coordinates, clamped to the edge.
void bilinear(const std::vector<float>& buf, int comps, int w, int h, double x, double y, double* out) {
  x = std::clamp(x, 0.0, double(w - 1)), y = std::clamp(y, 0.0, double(h - 1));
  const int x0 = std::min(int(std::floor(x)), w - 1), y0 = std::min(int(std::floor(y)), h - 1);
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const double tx = x - x0, ty = y - y0;
  for (int c = 0; c < comps; ++c) {
    auto at = [&](int px, int py) { return double(buf[(std::size_t(py) * std::size_t(w) + std::size_t(px)) * std::size_t(comps) + std::size_t(c)]); };
    out[c] = (1 - ty) * ((1 - tx) * at(x0, y0) + tx * at(x1, y0)) + ty * ((1 - tx) * at(x0, y1) + tx * at(x1, y1));
  }
}

} // namespace

std::vector<float> motionChainReference(const std::vector<const FrameBuffers*>& frames, const std::vector<const ReverseBuffer*>& reverse,
                                        const std::vector<double>& weights, bool holdEmpty) {
  if (frames.empty()) return {};
  const int w = frames[0]->width, h = frames[0]->height;
  const std::size_t N = std::size_t(w) * std::size_t(h);
  const std::size_t k = std::min({frames.size(), reverse.size(), weights.size()});
  std::vector<float> out(frames[0]->colour.begin(), frames[0]->colour.end());
  if (N == 0 || k <= 1) return out;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const std::size_t p = std::size_t(y) * std::size_t(w) + std::size_t(x);
      double px = x, py = y, wsum = weights[0];
      double acc[4] = {0, 0, 0, 0};  // sum of w_i (C_i - C_0): exactly C_0 when the past agrees
      const float* c0 = &frames[0]->colour[4 * p];
      std::size_t steps = 1;
      for (std::size_t i = 1; i < k; ++i) {
        double r[2] = {0, 0};
        const int qx = std::clamp(int(std::lrint(px)), 0, w - 1), qy = std::clamp(int(std::lrint(py)), 0, h - 1);
        if (!holdEmpty || frames[i - 1]->colour[4 * (std::size_t(qy) * std::size_t(w) + std::size_t(qx)) + 3] > 0.0f) bilinear(reverse[i]->r, 2, w, h, px, py, r);
        px += r[0], py += r[1];
        if (!(px >= -0.5 && py >= -0.5 && px <= w - 0.5 && py <= h - 0.5)) break;  // the chain left the image
        double c[4];
        bilinear(frames[i]->colour, 4, w, h, px, py, c);
        for (int j = 0; j < 4; ++j) acc[j] += weights[i] * (c[j] - double(c0[j]));
        wsum += weights[i];
        ++steps;
      }
      if (steps > 1)
        for (int j = 0; j < 4; ++j) out[4 * p + size_t(j)] = float(double(c0[j]) + acc[j] / wsum);
    }
  return out;
}

} // namespace motiontf::render
