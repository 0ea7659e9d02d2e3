// The plain C++ twin of resources/kernels/compose.cl, and the queue.
#include "Compose.h"

#include "ComposeDetail.h"
#include "RaySetup.h"
#include "OpenCLContext.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace motiontf::render {

void ComposeSettings::validate() const {
  if (history < 1 || history > 16) throw std::invalid_argument("compose setting history must be 1..16, got " + std::to_string(history));
  if (!weights.empty()) {
    if (int(weights.size()) != history) throw std::invalid_argument("compose setting weights must have one weight per queued frame (" + std::to_string(history) + ")");
    double sum = 0;
    for (double w : weights) {
      if (!(w >= 0 && std::isfinite(w))) throw std::invalid_argument("compose setting weights must be finite and non-negative");
      sum += w;
    }
    if (!(sum > 0) || !(weights[0] > 0)) throw std::invalid_argument("compose setting weights: the newest frame's weight must be positive");
  }
  if (!(kdeRadiusPx >= 0 && kdeRadiusPx <= detail::kMaxKdeRadius))
    throw std::invalid_argument("compose setting kdeRadiusPx must be in [0, " + std::to_string(int(detail::kMaxKdeRadius)) + "]");
}

std::vector<double> chainWeights(const ComposeSettings& s, std::size_t k) {
  k = std::max<std::size_t>(1, std::min<std::size_t>(k, std::size_t(s.history)));
  std::vector<double> w(k);
  for (std::size_t i = 0; i < k; ++i) w[i] = s.weights.empty() ? std::pow(0.5, double(i)) : s.weights[i];
  double sum = 0;
  for (double v : w) sum += v;
  for (double& v : w) v /= sum;
  return w;
}

namespace detail {

std::int64_t toFixed(float v) { return std::llround(double(v) * kFixedScale); }

// floor(a / b) for b > 0.
std::int64_t floorDiv(std::int64_t a, std::int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

bool land(const std::vector<float>& motion, int width, int height, int x, int y, Landing& out) {
  const std::size_t i = std::size_t(y) * std::size_t(width) + std::size_t(x);
  const float vx = motion[2 * i], vy = motion[2 * i + 1];
  if (!landable(vx, vy)) return false;
  out.fx = toFixed(vx), out.fy = toFixed(vy);
  const std::int64_t lx = x + floorDiv(out.fx + kFixedScale / 2, kFixedScale), ly = y + floorDiv(out.fy + kFixedScale / 2, kFixedScale);
  if (lx < 0 || ly < 0 || lx >= width || ly >= height) return false;
  out.pixel = std::size_t(ly) * std::size_t(width) + std::size_t(lx);
  return true;
}

double kdeRadius(const std::vector<float>& motion, int width, int height, double radiusPx) {
  if (radiusPx > 0) return std::min(radiusPx, kMaxKdeRadius);
  // The largest vector that lands inside the image (the paper's rule for motion of unknown origin).
  std::int64_t best = 0;
  Landing l;
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      if (land(motion, width, height, x, y, l)) best = std::max(best, l.fx * l.fx + l.fy * l.fy);
  const double len = std::sqrt(double(best)) / double(kFixedScale);
  return std::clamp(std::ceil(len), 1.0, kMaxKdeRadius);
}

ReverseBuffer emptyReverse(const std::vector<float>& motion, int width, int height, double radiusPx) {
  if (width < 0 || height < 0 || motion.size() != std::size_t(width) * std::size_t(height) * 2)
    throw std::invalid_argument("reverseMotion: the motion buffer must hold 2 values per pixel");
  const std::size_t N = std::size_t(width) * std::size_t(height);
  ReverseBuffer out;
  out.r.assign(2 * N, 0.0f);
  out.filled.assign(N, 0);
  if (N) out.radiusPx = kdeRadius(motion, width, height, radiusPx);
  return out;
}

bool landable(float vx, float vy) { return std::isfinite(vx) && std::isfinite(vy) && std::abs(vx) < kMaxVectorPx && std::abs(vy) < kMaxVectorPx; }

} // namespace detail

ReverseBuffer reverseMotionReference(const std::vector<float>& motion, int width, int height, double radiusPx) {
  using namespace detail;
  ReverseBuffer out = emptyReverse(motion, width, height, radiusPx);
  const std::size_t N = std::size_t(width) * std::size_t(height);
  if (N == 0) return out;
  std::vector<std::int64_t> sum(2 * N, 0);
  std::vector<std::int32_t> count(N, 0);
  Landing L;
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      if (land(motion, width, height, x, y, L)) {
        sum[2 * L.pixel] -= L.fx, sum[2 * L.pixel + 1] -= L.fy;
        ++count[L.pixel];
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
                                        const std::vector<double>& weights) {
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
        double r[2];
        bilinear(reverse[i]->r, 2, w, h, px, py, r);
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

double kdeRadiusForFlowWindow(const Camera& cam, const VolumeGrid& g, const std::array<int, 3>& windowVoxels) {
  const auto PV = detail::multiply(cam.projection, cam.view);
  double c[3];
  for (int r = 0; r < 3; ++r) {
    c[r] = g.originMm[size_t(r)];
    for (int d = 0; d < 3; ++d) c[r] += g.direction[size_t(3 * r + d)] * 0.5 * double(g.size[size_t(d)] > 1 ? g.size[size_t(d)] - 1 : 0) * g.spacingMm[size_t(d)];
  }
  const double halfMm = 0.5 * std::max(double(windowVoxels[0]) * g.spacingMm[0], double(windowVoxels[1]) * g.spacingMm[1]);
  // The camera's right axis in world space is the view matrix's first row.
  const double q[3] = {c[0] + halfMm * cam.view[0], c[1] + halfMm * cam.view[1], c[2] + halfMm * cam.view[2]};
  auto px = [&](const double* p, double& x, double& y) {
    double v[4];
    for (int i = 0; i < 4; ++i) v[i] = PV[size_t(4 * i)] * p[0] + PV[size_t(4 * i + 1)] * p[1] + PV[size_t(4 * i + 2)] * p[2] + PV[size_t(4 * i + 3)];
    x = v[0] / v[3] * 0.5 * cam.width, y = v[1] / v[3] * 0.5 * cam.height;
  };
  double ax, ay, bx, by;
  px(c, ax, ay);
  px(q, bx, by);
  const double r = std::hypot(bx - ax, by - ay);
  return std::isfinite(r) ? std::clamp(r, 1.0, detail::kMaxKdeRadius) : detail::kMaxKdeRadius;
}

Composer::Composer(ComposeSettings s, Backend backend) : settings_(std::move(s)) {
  settings_.validate();
  openCL_ = backend == Backend::OpenCL || (backend == Backend::Auto && ocl::Context::shared() && detail::openCLComposeAvailable());
  if (backend == Backend::OpenCL && !(ocl::Context::shared() && detail::openCLComposeAvailable()))
    throw std::runtime_error("compose: no OpenCL device with 64-bit integer atomics");
}

Composer::~Composer() = default;

void Composer::reset() {
  frames_.clear();
  reverse_.clear();
  haveLast_ = false;
  ++resets_;
}

std::vector<float> Composer::push(FrameBuffers frame, const FrameKey& key) {
  const bool follows = haveLast_ && key.study == last_.study && key.design == last_.design && key.camera == last_.camera && key.phases == last_.phases &&
                       key.phases > 0 && key.phase == (last_.phase + 1) % key.phases;
  const bool sameSize = frames_.empty() || (frames_.front().width == frame.width && frames_.front().height == frame.height);
  if (haveLast_ && (!follows || !sameSize)) reset();
  last_ = key;
  haveLast_ = true;
  if (frame.motion.size() != std::size_t(frame.width) * std::size_t(frame.height) * 2) frame.motion.assign(std::size_t(frame.width) * std::size_t(frame.height) * 2, 0.0f);
  ReverseBuffer rev = openCL_ ? reverseMotionOpenCL(frame.motion, frame.width, frame.height, settings_.kdeRadiusPx)
                              : reverseMotionReference(frame.motion, frame.width, frame.height, settings_.kdeRadiusPx);
  frames_.push_front(std::move(frame));
  reverse_.push_front(std::move(rev));
  while (frames_.size() > std::size_t(settings_.history)) frames_.pop_back(), reverse_.pop_back();
  if (!settings_.chain || frames_.size() == 1) return frames_.front().colour;
  std::vector<const FrameBuffers*> f;
  std::vector<const ReverseBuffer*> r;
  for (std::size_t i = 0; i < frames_.size(); ++i) f.push_back(&frames_[i]), r.push_back(&reverse_[i]);
  const auto w = chainWeights(settings_, frames_.size());
  return openCL_ ? motionChainOpenCL(f, r, w) : motionChainReference(f, r, w);
}

} // namespace motiontf::render
