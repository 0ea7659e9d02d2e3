#pragma once
// The Compose stage (paper §5.2, Algorithm 1): a fixed-size queue of the
// last n {colour, motion} buffer pairs; per frame the reverse motion buffer
// (each pixel's motion vector, negated, stored where it lands; collisions
// averaged; holes filled by Epanechnikov kernel density estimation) and the
// motion chain that follows the reverse vectors back through the queue,
// blending the past colour buffers with weights that favour recent frames.
// Two implementations of the same steps:
//   ComposeOpenCL.cpp + resources/kernels/compose.cl   (the default)
//   ComposeReference.cpp                                (plain loops; tests compare)
// Compose.cpp holds what both share, Composer.cpp the queue.
// Buffers are rows bottom-up, as the ray caster writes them.
#include "Backend.h"
#include "RayCaster.h"

#include <cstdint>
#include <deque>
#include <span>
#include <string>
#include <vector>

namespace motiontf::render {

struct ComposeSettings {
  int history = 4;                   // n: buffer pairs in the queue (paper: 4), 1..16
  std::vector<double> weights;       // omega_0 (newest) .. omega_{n-1}; empty: 0.5^i, normalised
  double kdeRadiusPx = 0;            // Epanechnikov window radius; 0: from the largest vector of each frame
                                     // (FramePipeline sets it from the flow window: fixed per study and view)
  bool chain = true;                 // false: the composed frame is the raw colour buffer
  bool holdEmpty = true;             // a chain step does not move from a pixel where the newer frame shows
                                     // nothing (motionChainReference)
  void validate() const;             // throws std::invalid_argument naming the field
};

// The weights for k queued frames (k <= history), renormalised to sum 1.
std::vector<double> chainWeights(const ComposeSettings& s, std::size_t k);

// What must not change between queued frames; any change resets the queue.
struct FrameKey {
  std::string study, design, camera;  // identity texts (e.g. the design's key())
  std::size_t phase = 0, phases = 1;  // a frame follows the last when phase == last + 1 (mod phases)
  bool follows(const FrameKey& last) const;
};

// The reverse buffer of one motion buffer (2 floats per pixel, pixels per
// frame): at p + v the vector -v. Landing pixels are rounded; sums are kept
// in 64-bit fixed point (1/256 px) so the result is independent of order.
// Holes are filled from neighbours within `radiusPx` (0: from the largest
// vector), weighted by the Epanechnikov kernel; no neighbour: 0. Non-finite
// vectors and vectors that leave the image are dropped. With `opacity` (one
// per pixel, the frame's composited alpha) each vector counts by its pixel's
// opacity, in 1/256 steps: empty background (alpha 0, motion 0) lands on
// itself but does not dilute the vectors of the tissue that lands there.
struct ReverseBuffer {
  std::vector<float> r;              // 2 per pixel
  std::vector<std::uint8_t> filled;  // 1 where at least one vector landed
  double radiusPx = 0;               // the window used
};
ReverseBuffer reverseMotionReference(const std::vector<float>& motion, int width, int height, double radiusPx, std::span<const float> opacity = {});

// Algorithm 1 over frames (newest first) and their reverse buffers
// (reverse[i] is built from frames[i]'s motion and lives in frame i-1's
// pixels; reverse[0] is unused). Premultiplied RGBA out. A chain step that
// leaves the image ends the chain; the weights are renormalised over the
// steps taken. With `holdEmpty`, a step from a pixel where frame i-1 shows
// nothing (alpha 0 at the nearest pixel) does not move: motion is the motion
// of what a pixel shows, and the vectors there are the hole filling's, spread
// from tissue nearby; followed, they would carry that tissue's past colour
// into empty background. The step then reads the older frame in place, as a
// blend does.
std::vector<float> motionChainReference(const std::vector<const FrameBuffers*>& frames, const std::vector<const ReverseBuffer*>& reverse,
                                        const std::vector<double>& weights, bool holdEmpty = true);

// The KDE window for motion that comes from our flow (paper §5.2.1: "the
// optical flow window size"): the in-plane half-window projected to pixels
// at the grid's centre, clamped to [1, 32].
double kdeRadiusForFlowWindow(const Camera& cam, const VolumeGrid& grid, const std::array<int, 3>& windowVoxels);

// Auto resolved: whether compose runs in OpenCL (a device with 64-bit
// integer atomics); OpenCL asked for and not available throws.
bool composeOnOpenCL(Backend backend);
// A frame's reverse buffer, weighted by its opacity (a missing motion buffer counts as 0).
ReverseBuffer reverseMotion(const FrameBuffers& frame, double radiusPx, Backend backend);
// Algorithm 1 with the settings' weights for frames.size() (newest first);
// the newest frame's colour when the chain is off or there is one frame.
std::vector<float> composeChain(const std::vector<const FrameBuffers*>& frames, const std::vector<const ReverseBuffer*>& reverse, const ComposeSettings& s,
                                Backend backend);

// The queue and the composition, OpenCL or reference.
class Composer {
public:
  using Backend = motiontf::Backend;
  explicit Composer(ComposeSettings s = {}, Backend backend = Backend::Auto);
  ~Composer();
  Composer(const Composer&) = delete;
  Composer& operator=(const Composer&) = delete;

  // Queues the frame (resetting first when its key breaks the sequence)
  // and returns the composed RGBA.
  std::vector<float> push(FrameBuffers frame, const FrameKey& key);
  void reset();
  std::size_t queued() const { return frames_.size(); }
  std::size_t resets() const { return resets_; }
  const ComposeSettings& settings() const { return settings_; }

private:
  ComposeSettings settings_;
  Backend backend_;
  std::deque<FrameBuffers> frames_;          // newest first
  std::deque<ReverseBuffer> reverse_;        // reverse_[i] from frames_[i].motion
  FrameKey last_;
  bool haveLast_ = false;
  std::size_t resets_ = 0;
};

// OpenCL twins (used by Composer; exposed for tests).
ReverseBuffer reverseMotionOpenCL(const std::vector<float>& motion, int width, int height, double radiusPx, std::span<const float> opacity = {});
std::vector<float> motionChainOpenCL(const std::vector<const FrameBuffers*>& frames, const std::vector<const ReverseBuffer*>& reverse,
                                     const std::vector<double>& weights, bool holdEmpty = true);

} // namespace motiontf::render
