#pragma once
// The transfer function's inputs per phase (paper §4): I (intensity
// normalised to [0,1] per study with robust percentiles), gI = |grad I|,
// mu = |v| (mm per phase) and gmu = |grad mu|, gradients by central
// differences in physical units. Computed lazily: only what a consumer asks
// for is computed, once per phase; asking for I or gI never computes motion.
#include "Cine4D.h"
#include "MotionField4D.h"

#include <functional>
#include <map>
#include <mutex>
#include <vector>

namespace motiontf {

enum class Attribute { I, gI, mu, gmu };
const char* attributeName(Attribute a);

class Attributes {
public:
  // `motion` is called at most once, the first time mu or gmu is needed.
  Attributes(const Cine4D& cine, std::function<const MotionField4D&()> motion);

  // Voxels of one phase (x fastest), computed on first request.
  const std::vector<float>& get(Attribute a, std::size_t phase);
  bool isComputed(Attribute a, std::size_t phase) const;
  std::size_t computedCount() const;
  bool motionRequested() const { return motionField_ != nullptr; }
  double intensityLow() const { return low_; }
  double intensityHigh() const { return high_; }

private:
  std::vector<float> gradientMagnitude(const std::vector<float>& v) const;
  const MotionField4D& motion();

  const Cine4D& cine_;
  std::function<const MotionField4D&()> motionProvider_;
  const MotionField4D* motionField_ = nullptr;
  double low_ = 0, high_ = 1;
  mutable std::mutex mutex_;
  std::map<std::pair<int, std::size_t>, std::vector<float>> cache_;
};

} // namespace motiontf
