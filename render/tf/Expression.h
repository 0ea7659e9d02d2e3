#pragma once
// The transfer-function language (paper §4): an expression over the
// attributes I, gI, mu, gmu (each normalised to [0,1] per study) and ev (the
// motion's evidence, in [0,1]; AttributeSet.h), numbers,
// + - * /, min, max, clamp, pow, and lut(x) for the colour map.
//
//   opacity  mu*I          colour  lut(I)          colour  mu*lut(I)
//
// A parsed expression knows which attributes it reads, its range over all
// inputs (interval arithmetic), and turns itself into C++ evaluation (the
// reference caster) or OpenCL C (the generated ray-casting kernel). Anything
// that could produce Inf or NaN for some input in [0,1] is refused when it is
// parsed, with the character it happens at.
#include "AttributeSet.h"

#include <array>
#include <cstddef>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace motiontf::tf {

// Bits of an AttributeSet, by the names the language uses.
enum AttributeBit : AttributeSet {
  UsesI = attributeBit(Attribute::I),
  UsesGI = attributeBit(Attribute::gI),
  UsesMu = attributeBit(Attribute::mu),
  UsesGMu = attributeBit(Attribute::gmu),
  UsesEv = attributeBit(Attribute::ev)
};

// A refused expression: `position` is the 0-based character the message is
// about; what() reads "character N: ...".
class ExpressionError : public std::invalid_argument {
public:
  ExpressionError(std::size_t position, const std::string& message);
  std::size_t position() const { return position_; }
  const std::string& detail() const { return detail_; }

private:
  std::size_t position_;
  std::string detail_;
};

struct Interval {
  double lo = 0, hi = 0;
};

// The values the expression reads at one sample, each in [0,1].
struct AttributeSample {
  double I = 0, gI = 0, mu = 0, gmu = 0, ev = 0;
};

using Rgb = std::array<double, 3>;

struct Node;

class Expression {
public:
  // Throws ExpressionError. An empty or all-blank text is refused.
  static Expression parse(const std::string& text);

  const std::string& text() const { return text_; }
  bool isColour() const;              // contains lut(...) at the top: RGB-valued
  unsigned attributes() const;        // AttributeBit mask of what it reads
  // Range over every input in [0,1] (per component for a colour).
  Interval range() const;
  // Range when each attribute lies in the given interval (block skipping).
  Interval rangeOver(const std::array<Interval, kAttributeCount>& inputs) const;

  // Scalar value; for a colour expression, its mean of R, G, B.
  double evaluate(const AttributeSample& s, const std::function<Rgb(double)>* lut = nullptr) const;
  // RGB value: a scalar expression s gives lut(s); a colour one is itself.
  Rgb evaluateColour(const AttributeSample& s, const std::function<Rgb(double)>& lut) const;

  // OpenCL C: a float expression (scalar) or float3 (colour), reading
  // variables a_I, a_gI, a_mu, a_gmu, a_ev and calling `lutName(x)` for lut.
  std::string toOpenCL(const std::string& lutName) const;

  // The same steps as a postfix program for the ray caster's interpreter
  // (resources/kernels/raycast.cl, run_program): one instruction per node,
  // operands first; the opcodes' numbers are the kernel's. Empty when it
  // needs more than kMaxProgram instructions or kMaxStack stack entries.
  enum class ProgramOp : int { Number = 0, I, gI, mu, gmu, ev, Neg, Add, Sub, Mul, Div, Min, Max, Clamp, Pow, Lut };
  struct Instruction {
    ProgramOp op;
    float value;  // Number's constant
  };
  static constexpr int kMaxProgram = 128, kMaxStack = 16;
  std::vector<Instruction> toProgram() const;

  Expression(const Expression&);
  Expression& operator=(const Expression&);
  Expression(Expression&&) noexcept;
  Expression& operator=(Expression&&) noexcept;
  ~Expression();

private:
  Expression() = default;
  std::string text_;
  std::shared_ptr<const Node> root_;
};

} // namespace motiontf::tf
