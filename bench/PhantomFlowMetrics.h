#pragma once
// Flow against a phantom's true displacement, per phase pair: the figures
// of bench/flow_accuracy (docs/BENCHMARKS.md) and the regression bounds the
// tests hold them to, computed in one place.
#include "HeartModel.h"
#include "MotionEstimation.h"
#include "MotionEvidence.h"
#include "PhantomSimulator.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace motiontf::bench {

struct PhantomFlowMetrics {
  double myoMedian, myoP95, myoInPlaneMedian, outsideMedian, outsideP95, staticMedian;
};

inline double percentileOf(std::vector<double> v, double p) {
  if (v.empty()) return NAN;
  const size_t k = size_t(p * double(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + long(k), v.end());
  return v[k];
}

// est: 3 per voxel, mm along the image axes, for the pair t -> t + 1.
inline PhantomFlowMetrics measurePhantomFlow(const std::vector<float>& est, const phantom::PhantomResult& ph, size_t t) {
  const float* u = ph.displacement.phase(t);
  const std::uint8_t* lab = ph.labelsOf(t);
  std::vector<double> myo, myoXY, out, stat;
  for (size_t i = 0; i < ph.labels.size() / ph.image.geometry().size[3]; ++i) {
    const double ex = est[3 * i] - u[3 * i], ey = est[3 * i + 1] - u[3 * i + 1], ez = est[3 * i + 2] - u[3 * i + 2];
    const double e = std::sqrt(ex * ex + ey * ey + ez * ez);
    if (lab[i] == phantom::Myocardium) myo.push_back(e), myoXY.push_back(std::hypot(ex, ey));
    else if (lab[i] != phantom::Background) out.push_back(e);
    if (lab[i] == phantom::StaticTissue) stat.push_back(std::sqrt(double(est[3 * i]) * est[3 * i] + double(est[3 * i + 1]) * est[3 * i + 1] + double(est[3 * i + 2]) * est[3 * i + 2]));
  }
  return {percentileOf(myo, 0.5), percentileOf(myo, 0.95), percentileOf(myoXY, 0.5), percentileOf(out, 0.5), percentileOf(out, 0.95), percentileOf(stat, 0.5)};
}

// The benchmark's pairs of a 25-phase scene: mid-systole and early filling.
inline const std::vector<size_t>& benchmarkPairs() {
  static const std::vector<size_t> p{4, 13};
  return p;
}

// The scene's noise scale in the units of the normalised phases, as
// estimateMotion gives it to each pair.
inline double normalisedNoise(const Cine4D& cine, const flow::IntensityScale& scale) {
  return flow::estimateNoise(cine).sigma / (scale.high - scale.low);
}

} // namespace motiontf::bench
