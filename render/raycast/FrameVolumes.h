#pragma once
// One phase's inputs for the ray caster, owned: the attribute volumes a
// design reads, each in [0,1] as Attributes::normalised gives it, the
// displacement field for the motion buffer, and labels. Front ends get
// them from FramePipeline (render/pipeline), not from here.
#include "Attributes.h"
#include "RayCaster.h"

#include <array>
#include <vector>

namespace motiontf::render {

struct FrameVolumes {
  VolumeGrid grid;
  std::array<std::vector<float>, kAttributeCount> attributes;  // I, gI, mu, gmu, ev; empty when not asked for
  std::vector<float> displacementMm;             // empty when not asked for
  std::vector<std::uint8_t> labels;
  std::uint8_t heartLabel = 1;
  RenderInputs inputs() const;                   // spans into this object
};

// `uses` selects attributes; with `motion` the displacement of the phase is copied too.
FrameVolumes frameVolumes(Attributes& attributes, const CineGeometry& geometry, std::size_t phase, AttributeSet uses,
                          const MotionField4D* motion = nullptr);

} // namespace motiontf::render
