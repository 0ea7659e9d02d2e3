#include "FrameVolumes.h"

#include <algorithm>
#include <cmath>

namespace motiontf::render {

VolumeGrid gridOf(const CineGeometry& g) {
  VolumeGrid v;
  v.size = {g.size[0], g.size[1], g.size[2]};
  v.spacingMm = g.spacingMm;
  v.originMm = g.originMm;
  v.direction = g.direction;
  return v;
}

AttributeScales studyScales(Attributes& attributes, std::size_t phases, unsigned uses) {
  AttributeScales s;
  const Attribute which[4] = {Attribute::I, Attribute::gI, Attribute::mu, Attribute::gmu};
  for (int a = 1; a < 4; ++a) {
    if (!(uses & (1u << a))) continue;
    std::vector<float> sample;
    // Motion counts only where there is some (mu is 0 off tissue): a
    // percentile over the background would let empty space set the scale.
    const bool motionOnly = which[a] == Attribute::mu || which[a] == Attribute::gmu;
    for (std::size_t t = 0; t < phases; ++t) {
      const auto& v = attributes.get(which[a], t);
      // A fixed subsample: deterministic.
      for (std::size_t i = 0; i < v.size(); i += 7)
        if (!motionOnly || v[i] > 0) sample.push_back(v[i]);
    }
    if (sample.empty()) continue;
    const std::size_t k = std::size_t(0.99 * double(sample.size() - 1));
    std::nth_element(sample.begin(), sample.begin() + long(k), sample.end());
    const double p = sample[k];
    s.divisor[size_t(a)] = p > 1e-12 && std::isfinite(p) ? p : 1.0;
  }
  return s;
}

RenderInputs FrameVolumes::inputs() const {
  RenderInputs in;
  in.grid = grid;
  for (int a = 0; a < 4; ++a) in.attributes[size_t(a)] = attributes[size_t(a)];
  in.displacementMm = displacementMm;
  in.labels = labels;
  in.heartLabel = heartLabel;
  return in;
}

FrameVolumes frameVolumes(Attributes& attributes, const CineGeometry& geometry, std::size_t phase, unsigned uses, const AttributeScales& scales,
                          const MotionField4D* motion) {
  FrameVolumes f;
  f.grid = gridOf(geometry);
  const Attribute which[4] = {Attribute::I, Attribute::gI, Attribute::mu, Attribute::gmu};
  for (int a = 0; a < 4; ++a) {
    if (!(uses & (1u << a))) continue;
    const auto& v = attributes.get(which[a], phase);
    const float inv = float(1.0 / scales.divisor[size_t(a)]);
    auto& out = f.attributes[size_t(a)];
    out.resize(v.size());
    for (std::size_t i = 0; i < v.size(); ++i) out[i] = std::isfinite(v[i]) ? std::clamp(v[i] * inv, 0.0f, 1.0f) : 0.0f;
  }
  if (motion) {
    const std::size_t n = geometry.voxelsPerPhase() * 3;
    f.displacementMm.assign(motion->phase(phase), motion->phase(phase) + n);
  }
  return f;
}

} // namespace motiontf::render
