// What both compose implementations share: settings, weights, where a
// vector lands, the KDE window, and the choice of backend.
#include "Compose.h"

#include "ComposeDetail.h"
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

std::int32_t opacityWeight(float alpha) { return std::isfinite(alpha) ? std::int32_t(std::lround(std::clamp(alpha, 0.0f, 1.0f) * float(kFixedScale))) : 0; }

void checkOpacity(std::span<const float> opacity, std::size_t pixels) {
  if (!opacity.empty() && opacity.size() != pixels) throw std::invalid_argument("reverseMotion: the opacity must hold 1 value per pixel");
}

} // namespace detail

double kdeRadiusForFlowWindow(const Camera& cam, const VolumeGrid& g, const std::array<int, 3>& windowVoxels) {
  const double halfMm = 0.5 * std::max(double(windowVoxels[0]) * g.spacingMm[0], double(windowVoxels[1]) * g.spacingMm[1]);
  const double r = halfMm * pixelsPerMm(cam, gridCentre(g));
  return std::isfinite(r) ? std::clamp(r, 1.0, detail::kMaxKdeRadius) : detail::kMaxKdeRadius;
}

bool composeOnOpenCL(Backend backend) {
  const bool can = ocl::Context::shared() && detail::openCLComposeAvailable();
  if (backend == Backend::OpenCL && !can) throw std::runtime_error("compose: no OpenCL device with 64-bit integer atomics");
  return backend == Backend::OpenCL || (backend == Backend::Auto && can);
}

ReverseBuffer reverseMotion(const FrameBuffers& frame, double radiusPx, Backend backend) {
  const std::size_t N = std::size_t(frame.width) * std::size_t(frame.height);
  std::vector<float> none;
  const std::vector<float>& motion = frame.motion.size() == 2 * N ? frame.motion : (none.assign(2 * N, 0.0f), none);
  const std::span<const float> opacity = frame.opacity.size() == N ? std::span<const float>(frame.opacity) : std::span<const float>();
  return composeOnOpenCL(backend) ? reverseMotionOpenCL(motion, frame.width, frame.height, radiusPx, opacity)
                                  : reverseMotionReference(motion, frame.width, frame.height, radiusPx, opacity);
}

std::vector<float> composeChain(const std::vector<const FrameBuffers*>& frames, const std::vector<const ReverseBuffer*>& reverse, const ComposeSettings& s,
                                Backend backend) {
  if (frames.empty()) return {};
  if (!s.chain || frames.size() == 1) return frames.front()->colour;
  const auto w = chainWeights(s, frames.size());
  return composeOnOpenCL(backend) ? motionChainOpenCL(frames, reverse, w, s.holdEmpty) : motionChainReference(frames, reverse, w, s.holdEmpty);
}

} // namespace motiontf::render
