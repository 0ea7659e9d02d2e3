#pragma once
// The transfer function's inputs per phase (paper §4): I (intensity
// normalised to [0,1] per study with robust percentiles), gI = |grad I|,
// mu and gmu = |grad mu|, gradients by central differences in physical units;
// ev, the motion's per-voxel evidence in [0, 1] (1 where the field carries
// none: every voxel counts fully, as it does in mu).
// mu = evidence * the speed on both sides of the phase: |v| * (typical
// phase step / the pair's step) of the pair leaving the phase and of the
// pair arriving there (taken at the voxels its tissue arrived at), weighted
// as a rate at the phase is estimated from two steps of unequal length. It
// is mm per typical phase step, a speed smoothed over the two steps round
// the phase, counted only where the voxel is tissue that moved as its flow
// says (flow/MotionEvidence.h). The time each phase pair spans comes from
// the trigger times and the R-R interval, so that the pair across the
// gating gap (last phase to the first) is no spike.
// Computed lazily: only what a consumer asks for is computed; asking for I
// or gI never computes motion. Computed volumes are kept in a cache of
// bounded size: past its budget the least recently used are let go and
// computed again when next asked (from the study and the motion field), so
// that what they hold stays within the budget whatever the study's size.
#include "AttributeSet.h"
#include "Cine4D.h"
#include "MotionField4D.h"

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace motiontf {

// Per phase t: (median phase step) / (time from phase t to t + 1), the last
// step running to the next R wave. All 1 when the trigger times or the R-R
// interval are unknown or inconsistent (a step not positive, or under a
// quarter of the median step).
std::vector<double> phaseStepScale(const Cine4D& cine);

// What the attributes mean, as a number, to be raised whenever what get()
// gives changes: the done-marker key of `motiontf process` includes it, so
// that a cohort study's loops are made again under a new definition.
constexpr int kAttributeDefinition = 2;

// One phase of one attribute; it stays valid after the cache lets it go.
using AttributeVolume = std::shared_ptr<const std::vector<float>>;

class Attributes {
public:
  // 128 MiB, or MOTIONTF_ATTRIBUTE_CACHE_MB where set to a positive number
  // (a machine with memory to spare can keep every phase of every attribute).
  static std::size_t defaultCacheBytes();
  // `motion` is called once, the first time mu, gmu or ev is needed (again
  // only after it threw). A field that does not fit the study (its size,
  // phases or evidence) is refused with std::invalid_argument, every time
  // it is asked for, and `motion` is not called again.
  Attributes(const Cine4D& cine, std::function<const MotionField4D&()> motion, std::size_t cacheBytes = defaultCacheBytes());

  // Voxels of one phase (x fastest), from the cache or computed, in their own
  // units: I normalised to the study's robust window, gI per mm, mu in mm
  // per typical phase step, gmu per mm of that, ev in [0, 1].
  AttributeVolume get(Attribute a, std::size_t phase);
  // The one place the transfer function's inputs are brought into [0,1]:
  // I and ev as get() gives them; gI, mu and gmu divided by their 99th percentile
  // over the whole study (mu and gmu over the voxels that moved, so that
  // empty space does not set the scale), so that a value means the same in
  // every phase. Non-finite values give 0. The first call for an attribute
  // computes it for every phase.
  std::vector<float> normalised(Attribute a, std::size_t phase);
  double studyScale(Attribute a);  // the divisor normalised() uses (1 for I and ev)
  bool isCached(Attribute a, std::size_t phase) const;
  std::size_t cachedCount() const;
  std::size_t cachedBytes() const;
  bool motionRequested() const { return motionField_ != nullptr; }
  double intensityLow() const { return intensityWindow(), low_; }
  double intensityHigh() const { return intensityWindow(), high_; }

private:
  std::vector<float> gradientMagnitude(const std::vector<float>& v) const;
  const MotionField4D& motion();

  const Cine4D& cine_;
  std::function<const MotionField4D&()> motionProvider_;
  const MotionField4D* motionField_ = nullptr;  // set once, under mutex_
  std::string misfit_;                           // why the provider's field cannot be used (then it is not asked again)
  void intensityWindow() const;                  // sets low_ and high_ once
  mutable std::once_flag windowOnce_;
  mutable double low_ = 0, high_ = 1;
  std::vector<double> stepScale_;
  std::array<double, kAttributeCount> scale_{1, 0, 0, 0, 1};  // 0: not yet computed (I and ev: 1)
  mutable std::mutex mutex_;
  std::mutex scaleMutex_;                        // held while a study scale is computed
  struct Entry {
    AttributeVolume volume;
    std::uint64_t lastUse = 0;
  };
  std::size_t cacheBudget_;
  std::size_t cacheBytes_ = 0;                   // under mutex_
  std::uint64_t useClock_ = 0;                   // under mutex_
  std::map<std::pair<int, std::size_t>, Entry> cache_;
};

} // namespace motiontf
