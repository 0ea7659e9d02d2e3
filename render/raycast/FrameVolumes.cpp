#include "FrameVolumes.h"

namespace motiontf::render {

RenderInputs FrameVolumes::inputs() const {
  RenderInputs in;
  in.grid = grid;
  for (std::size_t a = 0; a < kAttributeCount; ++a) in.attributes[a] = attributes[a];
  in.displacementMm = displacementMm;
  in.labels = labels;
  in.heartLabel = heartLabel;
  return in;
}

FrameVolumes frameVolumes(Attributes& attributes, const CineGeometry& geometry, std::size_t phase, AttributeSet uses, const MotionField4D* motion) {
  FrameVolumes f;
  f.grid = geometry.grid();
  for (Attribute a : kAttributes)
    if (uses & attributeBit(a)) f.attributes[std::size_t(a)] = attributes.normalised(a, phase);
  if (motion) {
    const std::size_t n = geometry.voxelsPerPhase() * 3;
    f.displacementMm.assign(motion->phase(phase), motion->phase(phase) + n);
  }
  return f;
}

} // namespace motiontf::render
