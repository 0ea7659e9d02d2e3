// The transfer-function language: any text either parses into an expression
// whose every value over [0,1]^5 is finite and inside its own interval, or is
// refused with an ExpressionError that points inside the text.
#include "Expression.h"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace motiontf::tf;
  const std::string text(reinterpret_cast<const char*>(data), size);
  std::optional<Expression> parsed;
  try {
    parsed = Expression::parse(text);
  } catch (const ExpressionError& error) {
    if (error.position() > text.size()) __builtin_trap();
    return 0;
  }
  const Expression& e = *parsed;
  const Interval range = e.range();
  if (!std::isfinite(range.lo) || !std::isfinite(range.hi) || range.lo > range.hi) __builtin_trap();
  const std::function<Rgb(double)> lut = [](double x) { return Rgb{x, 1 - x, 0.5}; };
  const double corners[] = {0.0, 0.37, 1.0};
  for (double i : corners)
    for (double m : corners)
      for (double ev : corners) {
        const AttributeSample s{i, 1 - i, m, 1 - m, ev};
        const double v = e.evaluate(s, &lut);
        const bool outside = !e.isColour() && (v < range.lo - 1e-9 * (1 + std::abs(range.lo)) || v > range.hi + 1e-9 * (1 + std::abs(range.hi)));
        if (!std::isfinite(v) || outside) {
          std::fprintf(stderr, "value %.17g at I=%g mu=%g ev=%g, range [%.17g, %.17g]\n", v, i, m, ev, range.lo, range.hi);
          __builtin_trap();
        }
      }
  (void)e.toOpenCL("lut");
  return 0;
}
