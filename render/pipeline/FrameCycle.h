#pragma once
// One view's cardiac cycle of frames: per phase the colour + motion buffer
// pair and its reverse buffer, and the composed frame once its full history
// (the n - 1 phases before it; the cycle is periodic, so phase 0's history
// is the last phases) is in. Playback composes from here, so every frame it
// shows has its history whatever the speed; a phase whose history is only
// partly in is composed from the consecutive part that is. Bounded: once
// every phase is composed, the buffers are let go and only the composed
// images (8-bit RGB) stay.
#include "Compose.h"

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace motiontf::render {

struct ComposedFrame {
  std::size_t phase = 0;
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  // 3 bytes per pixel, top row first (premultiplied RGBA over black)
  int history = 0;                // frames the chain followed (1: the raw frame)
  bool fromCache = false;         // composed earlier, shown again from the cycle
};

// Premultiplied RGBA over black, rows bottom-up (as the ray caster writes
// them) to 8-bit RGB, top row first.
std::vector<std::uint8_t> toRgb8(const std::vector<float>& rgba, int width, int height);

class FrameCycle {
public:
  // Forgets everything; `key` names what every frame of the cycle shares
  // (study, design, camera, size, motion, compose settings).
  void reset(std::string key, std::size_t phases, ComposeSettings settings, Backend backend);
  const std::string& key() const { return key_; }
  std::size_t phases() const { return frames_.size(); }
  const ComposeSettings& settings() const { return settings_; }
  // The history a phase composes with once complete: min(n, phases); 1 with the chain off.
  int fullHistory() const;

  bool hasBuffers(std::size_t phase) const;
  void put(std::size_t phase, FrameBuffers frame);  // its reverse buffer is made when a composition first needs it
  void makeReverse(std::size_t phase);               // ... or now (no-op without the chain or once made)
  // Consecutive phases ending at `phase` whose buffers are in (at most fullHistory()).
  int historyAvailable(std::size_t phase) const;

  // The composed frame: from the cache when it was composed with its full
  // history before, else from the history available (and cached when full).
  // nullopt when the phase itself has not been rendered.
  std::optional<ComposedFrame> compose(std::size_t phase);
  // The same in floating point, premultiplied RGBA rows bottom-up, never cached.
  std::vector<float> composeRgba(std::size_t phase, int* history = nullptr);
  const ComposedFrame* cached(std::size_t phase) const;

  // The phase to render next so that `from` and the phases after it get
  // their history soonest (from - n + 1 first, then onwards round the
  // cycle); nullopt when nothing is missing.
  std::optional<std::size_t> nextToRender(std::size_t from) const;
  bool complete() const;  // every phase composed with its full history

private:
  std::string key_;
  ComposeSettings settings_;
  Backend backend_ = Backend::Reference;
  std::vector<std::optional<FrameBuffers>> frames_;
  std::vector<std::optional<ReverseBuffer>> reverse_;
  std::vector<std::optional<ComposedFrame>> composed_;
};

} // namespace motiontf::render
