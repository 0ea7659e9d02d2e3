#pragma once
// The transfer function's inputs and sets of them as bits: what a design
// reads, what a frame needs, what a scale was computed for. The paper's four
// (§4: intensity, its gradient, motion magnitude, its gradient) and ev, the
// per-voxel evidence that the voxel is tissue that moved as its flow says
// (flow/MotionEvidence.h), which mu already carries as a factor.
#include <cstddef>

namespace motiontf {

enum class Attribute { I, gI, mu, gmu, ev };
using AttributeSet = unsigned;

constexpr std::size_t kAttributeCount = 5;
constexpr AttributeSet attributeBit(Attribute a) { return 1u << unsigned(a); }
constexpr AttributeSet kAllAttributes = (1u << kAttributeCount) - 1;
constexpr AttributeSet kMotionAttributes = attributeBit(Attribute::mu) | attributeBit(Attribute::gmu) | attributeBit(Attribute::ev);
constexpr Attribute kAttributes[kAttributeCount] = {Attribute::I, Attribute::gI, Attribute::mu, Attribute::gmu, Attribute::ev};
static_assert(std::size_t(Attribute::ev) + 1 == kAttributeCount, "every attribute has its bit and its slot");

const char* attributeName(Attribute a);

} // namespace motiontf
