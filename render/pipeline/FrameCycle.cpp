#include "FrameCycle.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace motiontf::render {

std::vector<std::uint8_t> toRgb8(const std::vector<float>& rgba, int w, int h) {
  std::vector<std::uint8_t> out(3 * std::size_t(w) * std::size_t(h));
  for (int y = 0; y < h; ++y) {
    std::uint8_t* line = out.data() + 3 * std::size_t(h - 1 - y) * std::size_t(w);
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) {
        const float v = rgba[4 * (std::size_t(y) * std::size_t(w) + std::size_t(x)) + std::size_t(c)];
        line[3 * x + c] = static_cast<std::uint8_t>(std::lround(255.0f * std::clamp(std::isfinite(v) ? v : 0.0f, 0.0f, 1.0f)));
      }
  }
  return out;
}

void FrameCycle::reset(std::string key, std::size_t phases, ComposeSettings settings, Backend backend) {
  settings.validate();
  key_ = std::move(key);
  settings_ = std::move(settings);
  backend_ = composeOnOpenCL(backend) ? Backend::OpenCL : Backend::Reference;
  frames_.assign(phases, std::nullopt);
  reverse_.assign(phases, std::nullopt);
  composed_.assign(phases, std::nullopt);
}

int FrameCycle::fullHistory() const {
  if (!settings_.chain) return 1;
  return int(std::min<std::size_t>(std::size_t(settings_.history), std::max<std::size_t>(1, frames_.size())));
}

bool FrameCycle::hasBuffers(std::size_t phase) const { return phase < frames_.size() && frames_[phase].has_value(); }

void FrameCycle::put(std::size_t phase, FrameBuffers frame) {
  if (phase >= frames_.size()) throw std::out_of_range("FrameCycle::put: phase " + std::to_string(phase) + " of " + std::to_string(frames_.size()));
  for (const auto& f : frames_)
    if (f && (f->width != frame.width || f->height != frame.height)) throw std::invalid_argument("FrameCycle::put: frames of one cycle must share their size");
  reverse_[phase].reset();
  frames_[phase] = std::move(frame);
}

void FrameCycle::makeReverse(std::size_t phase) {
  if (settings_.chain && hasBuffers(phase) && !reverse_[phase]) reverse_[phase] = reverseMotion(*frames_[phase], settings_.kdeRadiusPx, backend_);
}

int FrameCycle::historyAvailable(std::size_t phase) const {
  const std::size_t T = frames_.size();
  int k = 0;
  while (k < fullHistory() && frames_[(phase + T - std::size_t(k) % T) % T]) ++k;
  return k;
}

std::vector<float> FrameCycle::composeRgba(std::size_t phase, int* history) {
  const int k = phase < frames_.size() ? historyAvailable(phase) : 0;
  if (history) *history = k;
  if (k == 0) return {};
  const std::size_t T = frames_.size();
  std::vector<const FrameBuffers*> f;
  std::vector<const ReverseBuffer*> r;
  for (int i = 0; i < k; ++i) {
    const std::size_t p = (phase + T - std::size_t(i) % T) % T;
    // A frame alone needs no reverse buffer (a frame shown just after an edit).
    if (k > 1) makeReverse(p);
    f.push_back(&*frames_[p]);
    r.push_back(reverse_[p] ? &*reverse_[p] : nullptr);
  }
  return composeChain(f, r, settings_, backend_);
}

std::optional<ComposedFrame> FrameCycle::compose(std::size_t phase) {
  if (phase >= composed_.size()) return std::nullopt;
  if (composed_[phase]) {
    ComposedFrame c = *composed_[phase];
    c.fromCache = true;
    return c;
  }
  if (!frames_[phase]) return std::nullopt;
  ComposedFrame c;
  c.phase = phase;
  c.width = frames_[phase]->width, c.height = frames_[phase]->height;
  c.rgb = toRgb8(composeRgba(phase, &c.history), c.width, c.height);
  if (c.history == fullHistory()) {
    composed_[phase] = c;
    if (complete()) {  // nothing left to compose: the buffers can go
      frames_.assign(frames_.size(), std::nullopt);
      reverse_.assign(reverse_.size(), std::nullopt);
    }
  }
  return c;
}

const ComposedFrame* FrameCycle::cached(std::size_t phase) const { return phase < composed_.size() && composed_[phase] ? &*composed_[phase] : nullptr; }

bool FrameCycle::complete() const {
  return !composed_.empty() && std::all_of(composed_.begin(), composed_.end(), [](const auto& c) { return c.has_value(); });
}

std::optional<std::size_t> FrameCycle::nextToRender(std::size_t from) const {
  const std::size_t T = frames_.size();
  if (T == 0 || complete()) return std::nullopt;
  const std::size_t back = std::size_t(fullHistory() - 1);
  for (std::size_t k = 0; k < T; ++k) {
    const std::size_t p = (from % T + T - back % T + k) % T;
    // A phase is needed while it, or a phase whose history it is, still waits to be composed.
    if (frames_[p]) continue;
    bool needed = !composed_[p];
    for (std::size_t j = 1; j <= back && !needed; ++j) needed = !composed_[(p + j) % T];
    if (needed) return p;
  }
  return std::nullopt;
}

} // namespace motiontf::render
