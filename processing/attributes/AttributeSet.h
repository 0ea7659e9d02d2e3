#pragma once
// The transfer function's four inputs (paper §4) and sets of them as bits:
// what a design reads, what a frame needs, what a scale was computed for.
namespace motiontf {

enum class Attribute { I, gI, mu, gmu };
using AttributeSet = unsigned;

constexpr AttributeSet attributeBit(Attribute a) { return 1u << unsigned(a); }
constexpr AttributeSet kAllAttributes = 15u;
constexpr AttributeSet kMotionAttributes = attributeBit(Attribute::mu) | attributeBit(Attribute::gmu);
constexpr Attribute kAttributes[4] = {Attribute::I, Attribute::gI, Attribute::mu, Attribute::gmu};

const char* attributeName(Attribute a);

} // namespace motiontf
