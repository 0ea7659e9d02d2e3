#pragma once
// One phase's inputs for the ray caster, owned: the attribute volumes a
// design reads, each normalised to [0,1] per study (I by robust intensity
// percentiles, as Attributes gives it; gI, mu and gmu divided by their
// 99th percentile over the whole study, so a colour means the same in
// every phase), the displacement field for the motion buffer, and labels.
#include "Attributes.h"
#include "RayCaster.h"

#include <array>
#include <vector>

namespace motiontf::render {

VolumeGrid gridOf(const CineGeometry& g);

// Divisors that bring gI, mu, gmu into [0,1] for a whole study (I: 1).
struct AttributeScales {
  std::array<double, 4> divisor{1, 1, 1, 1};
};
// Reads the attributes in `uses` (AttributeBit mask) for every phase.
AttributeScales studyScales(Attributes& attributes, std::size_t phases, unsigned uses);

struct FrameVolumes {
  VolumeGrid grid;
  std::array<std::vector<float>, 4> attributes;  // I, gI, mu, gmu; empty when not asked for
  std::vector<float> displacementMm;             // empty when not asked for
  std::vector<std::uint8_t> labels;
  std::uint8_t heartLabel = 1;
  RenderInputs inputs() const;                   // spans into this object
};

// `uses` selects attributes; with `motion` the displacement of the phase is copied too.
FrameVolumes frameVolumes(Attributes& attributes, const CineGeometry& geometry, std::size_t phase, unsigned uses,
                          const AttributeScales& scales, const MotionField4D* motion = nullptr);

} // namespace motiontf::render
