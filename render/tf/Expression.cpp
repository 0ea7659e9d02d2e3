// Recursive-descent parser, interval analysis, evaluation and OpenCL C
// emission for the transfer-function language (see Expression.h).
//   expr  := term (('+' | '-') term)*
//   term  := unary (('*' | '/') unary)*
//   unary := '-' unary | primary
//   primary := number | attribute | function '(' expr (',' expr)* ')' | '(' expr ')'
#include "Expression.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <functional>
#include <vector>

namespace motiontf::tf {

ExpressionError::ExpressionError(std::size_t position, const std::string& message)
    : std::invalid_argument("character " + std::to_string(position + 1) + ": " + message), position_(position), detail_(message) {}

enum class Op { Number, Attr, Neg, Add, Sub, Mul, Div, Min, Max, Clamp, Pow, Lut };

struct Node {
  Op op;
  double value = 0;       // Number
  int attr = 0;           // Attr: 0 I, 1 gI, 2 mu, 3 gmu, 4 ev
  bool colour = false;    // RGB-valued
  std::size_t pos = 0;    // where it starts in the text
  int depth = 1;          // of the tree below and including it
  std::vector<std::shared_ptr<const Node>> args;
};

namespace {

using NodeP = std::shared_ptr<const Node>;
constexpr double kHuge = 1e30;   // a range beyond this is refused as an overflow risk
// Parsing and every later walk of the tree recurse once per level: a bound
// far past any transfer function keeps them off the end of the stack.
constexpr int kMaxDepth = 100;

std::string fmt(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

Interval mul(Interval a, Interval b) {
  const double p[4] = {a.lo * b.lo, a.lo * b.hi, a.hi * b.lo, a.hi * b.hi};
  return {*std::min_element(p, p + 4), *std::max_element(p, p + 4)};
}

// Interval of a node; throws where a value could be non-finite.
Interval rangeOf(const Node& n, const std::array<Interval, kAttributeCount>& in, bool check) {
  auto r = [&](std::size_t k) { return rangeOf(*n.args[k], in, check); };
  Interval out;
  switch (n.op) {
    case Op::Number: out = {n.value, n.value}; break;
    case Op::Attr: out = in[size_t(n.attr)]; break;
    case Op::Neg: { auto a = r(0); out = {-a.hi, -a.lo}; break; }
    case Op::Add: { auto a = r(0), b = r(1); out = {a.lo + b.lo, a.hi + b.hi}; break; }
    case Op::Sub: { auto a = r(0), b = r(1); out = {a.lo - b.hi, a.hi - b.lo}; break; }
    case Op::Mul: out = mul(r(0), r(1)); break;
    case Op::Div: {
      auto a = r(0), b = r(1);
      if (b.lo <= 0 && b.hi >= 0) {
        if (check)
          throw ExpressionError(n.args[1]->pos, "division by a value that can be 0 (its range is [" + fmt(b.lo) + ", " + fmt(b.hi) +
                                                    "]); keep the divisor away from zero, e.g. max(x, 0.01) or x + 0.1");
        out = {-kHuge, kHuge};
        break;
      }
      out = mul(a, {1.0 / b.hi, 1.0 / b.lo});
      break;
    }
    case Op::Min: { auto a = r(0), b = r(1); out = {std::min(a.lo, b.lo), std::min(a.hi, b.hi)}; break; }
    case Op::Max: { auto a = r(0), b = r(1); out = {std::max(a.lo, b.lo), std::max(a.hi, b.hi)}; break; }
    case Op::Clamp: {
      auto x = r(0), lo = r(1), hi = r(2);
      if (check && lo.hi > hi.lo) throw ExpressionError(n.args[1]->pos, "clamp's lower bound can exceed its upper bound");
      out = {std::min(std::max(x.lo, lo.lo), hi.lo), std::min(std::max(x.hi, lo.hi), hi.hi)};
      out.lo = std::min(out.lo, out.hi);
      break;
    }
    case Op::Pow: {
      auto b = r(0), e = r(1);
      const bool intExp = n.args[1]->op == Op::Number && std::floor(n.args[1]->value) == n.args[1]->value;
      if (check && b.lo < 0 && !intExp)
        throw ExpressionError(n.args[0]->pos, "pow of a base that can be negative (range [" + fmt(b.lo) + ", " + fmt(b.hi) +
                                                  "]) with a non-integer exponent is undefined");
      if (check && b.lo <= 0 && b.hi >= 0 && e.lo < 0)
        throw ExpressionError(n.args[0]->pos, "pow of a base that can be 0 with a negative exponent is infinite");
      // Monotone pieces: evaluate at the corners (and 0 / 1 inside the base range).
      std::vector<double> vals;
      std::vector<double> bs = {b.lo, b.hi}, es = {e.lo, e.hi};
      if (b.lo < 0 && b.hi > 0) bs.push_back(0.0);
      if (b.lo < 1 && b.hi > 1) bs.push_back(1.0);
      if (b.lo < -1 && b.hi > -1) bs.push_back(-1.0);
      if (e.lo < 0 && e.hi > 0) es.push_back(0.0);
      for (double x : bs)
        for (double y : es) {
          if (x == 0 && y < 0) continue;
          const double v = std::pow(x, y);
          if (std::isfinite(v)) vals.push_back(v);
          else vals.push_back(v > 0 ? kHuge * 10 : -kHuge * 10);
        }
      if (intExp && b.lo < 0) {  // sign alternates: take the magnitude both ways
        const double m = std::max(std::abs(b.lo), std::abs(b.hi));
        const double v = std::pow(m, e.hi);
        vals.push_back(v), vals.push_back(-v);
      }
      out = {*std::min_element(vals.begin(), vals.end()), *std::max_element(vals.begin(), vals.end())};
      break;
    }
    case Op::Lut: (void)r(0); out = {0, 1}; break;  // its argument is checked like any other
  }
  if (check && (!(std::abs(out.lo) < kHuge) || !(std::abs(out.hi) < kHuge)))
    throw ExpressionError(n.pos, "this can overflow to infinity (range [" + fmt(out.lo) + ", " + fmt(out.hi) + "])");
  return out;
}

// The character at byte i: the whole of a UTF-8 sequence that starts there.
std::string characterAt(const std::string& s, std::size_t i) {
  std::size_t n = 1;
  while (i + n < s.size() && n < 4 && (static_cast<unsigned char>(s[i + n]) & 0xC0) == 0x80) ++n;
  return s.substr(i, n);
}

class Parser {
public:
  explicit Parser(const std::string& t) : s_(t) {}

  NodeP parseAll() {
    skip();
    if (i_ >= s_.size()) throw ExpressionError(0, "the expression is empty");
    NodeP n = expr();
    skip();
    if (i_ < s_.size()) throw ExpressionError(i_, "unexpected '" + characterAt(s_, i_) + "'");
    return n;
  }

private:
  void skip() {
    while (i_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[i_]))) ++i_;
  }
  bool eat(char c) {
    skip();
    if (i_ < s_.size() && s_[i_] == c) {
      ++i_;
      return true;
    }
    return false;
  }
  static NodeP make(Op op, std::size_t pos, std::vector<NodeP> args, bool colour = false) {
    auto n = std::make_shared<Node>();
    n->op = op, n->pos = pos, n->args = std::move(args), n->colour = colour;
    for (const NodeP& a : n->args) n->depth = std::max(n->depth, a->depth + 1);
    if (n->depth > kMaxDepth)
      throw ExpressionError(pos, "the expression is more than " + std::to_string(kMaxDepth) + " operations deep (nested, or chained like a+b+c+...)");
    return n;
  }
  // Counts the unary() frames on the stack (every recursion of the grammar passes one).
  struct Nesting {
    explicit Nesting(Parser& p) : p_(p) {
      if (++p_.nesting_ > 2 * kMaxDepth)
        throw ExpressionError(p_.i_, "the expression nests more than " + std::to_string(kMaxDepth) + " levels deep");
    }
    ~Nesting() { --p_.nesting_; }
    Parser& p_;
  };
  NodeP binary(Op op, std::size_t pos, NodeP a, NodeP b) {
    if (op == Op::Div && b->colour) throw ExpressionError(b->pos, "cannot divide by a colour");
    (void)pos;  // a binary node starts where its left operand starts
    return make(op, a->pos, {a, b}, a->colour || b->colour);
  }
  NodeP expr() {
    NodeP a = term();
    for (;;) {
      skip();
      const std::size_t p = i_;
      if (eat('+')) a = binary(Op::Add, p, a, term());
      else if (eat('-')) a = binary(Op::Sub, p, a, term());
      else return a;
    }
  }
  NodeP term() {
    NodeP a = unary();
    for (;;) {
      skip();
      const std::size_t p = i_;
      if (eat('*')) a = binary(Op::Mul, p, a, unary());
      else if (eat('/')) a = binary(Op::Div, p, a, unary());
      else return a;
    }
  }
  NodeP unary() {
    const Nesting guard(*this);
    skip();
    const std::size_t p = i_;
    if (eat('-')) {
      NodeP a = unary();
      return make(Op::Neg, p, {a}, a->colour);
    }
    if (eat('+')) return unary();
    return primary();
  }
  NodeP primary() {
    skip();
    const std::size_t p = i_;
    if (i_ >= s_.size()) throw ExpressionError(i_, "the expression ends where a value was expected");
    const char c = s_[i_];
    if (std::isdigit(static_cast<unsigned char>(c)) || c == '.') {
      std::size_t used = 0;
      double v = 0;
      try {
        v = std::stod(s_.substr(i_), &used);
      } catch (...) {
        throw ExpressionError(p, "not a number");
      }
      if (!std::isfinite(v) || std::abs(v) >= kHuge) throw ExpressionError(p, "number out of range");
      i_ += used;
      auto n = std::make_shared<Node>();
      n->op = Op::Number, n->value = v, n->pos = p;
      return n;
    }
    if (eat('(')) {
      NodeP a = expr();
      if (!eat(')')) throw ExpressionError(i_, "missing ')' to close the '(' at character " + std::to_string(p + 1));
      auto wrapped = std::make_shared<Node>(*a);  // starts at its '('
      wrapped->pos = p;
      return wrapped;
    }
    if (std::isalpha(static_cast<unsigned char>(c)) || c == '_') {
      std::size_t e = i_;
      while (e < s_.size() && (std::isalnum(static_cast<unsigned char>(s_[e])) || s_[e] == '_')) ++e;
      const std::string name = s_.substr(i_, e - i_);
      i_ = e;
      for (int k = 0; k < int(kAttributeCount); ++k)
        if (name == attributeName(Attribute(k))) {
          auto n = std::make_shared<Node>();
          n->op = Op::Attr, n->attr = k, n->pos = p;
          return n;
        }
      struct Fn { const char* name; Op op; int arity; };
      static const Fn fns[] = {{"min", Op::Min, 2}, {"max", Op::Max, 2}, {"clamp", Op::Clamp, 3}, {"pow", Op::Pow, 2}, {"lut", Op::Lut, 1}};
      for (const Fn& f : fns) {
        if (name != f.name) continue;
        if (!eat('(')) throw ExpressionError(i_, std::string(f.name) + " needs '(' and " + std::to_string(f.arity) + " argument(s)");
        std::vector<NodeP> args;
        args.push_back(expr());
        while (eat(',')) args.push_back(expr());
        if (!eat(')')) throw ExpressionError(i_, "missing ')' after the arguments of " + std::string(f.name));
        if (int(args.size()) != f.arity)
          throw ExpressionError(p, std::string(f.name) + " takes " + std::to_string(f.arity) + " argument(s), got " + std::to_string(args.size()));
        for (const NodeP& a : args)
          if (a->colour) throw ExpressionError(a->pos, std::string(f.name) + " takes numbers; lut(...) gives a colour");
        return make(f.op, p, args, f.op == Op::Lut);
      }
      throw ExpressionError(p, "unknown name '" + name + "' (attributes: I, gI, mu, gmu, ev; functions: min, max, clamp, pow, lut)");
    }
    throw ExpressionError(p, "unexpected '" + characterAt(s_, p) + "'");
  }

  const std::string& s_;
  std::size_t i_ = 0;
  int nesting_ = 0;
};

double attrOf(const AttributeSample& s, int k) { return k == 0 ? s.I : k == 1 ? s.gI : k == 2 ? s.mu : k == 3 ? s.gmu : s.ev; }

// Evaluates per component (c = 0, 1, 2); scalars ignore c.
double eval(const Node& n, const AttributeSample& s, const std::function<Rgb(double)>* lut, int c) {
  auto a = [&](std::size_t k) { return eval(*n.args[k], s, lut, c); };
  switch (n.op) {
    case Op::Number: return n.value;
    case Op::Attr: return attrOf(s, n.attr);
    case Op::Neg: return -a(0);
    case Op::Add: return a(0) + a(1);
    case Op::Sub: return a(0) - a(1);
    case Op::Mul: return a(0) * a(1);
    case Op::Div: return a(0) / a(1);
    case Op::Min: return std::min(a(0), a(1));
    case Op::Max: return std::max(a(0), a(1));
    case Op::Clamp: return std::min(std::max(a(0), a(1)), a(2));
    case Op::Pow: return std::pow(a(0), a(1));
    case Op::Lut: {
      const double x = std::clamp(a(0), 0.0, 1.0);
      return lut ? (*lut)(x)[size_t(c)] : x;
    }
  }
  return 0;
}

std::string emit(const Node& n, const std::string& lutName) {
  auto a = [&](std::size_t k) { return emit(*n.args[k], lutName); };
  auto num = [](double v) {
    char b[40];
    std::snprintf(b, sizeof b, "%.9g", v);
    std::string t = b;
    if (t.find_first_of(".eEn") == std::string::npos) t += ".0";
    return "(" + t + "f)";
  };
  switch (n.op) {
    case Op::Number: return num(n.value);
    case Op::Attr: return std::string("a_") + attributeName(Attribute(n.attr));
    case Op::Neg: return "(-" + a(0) + ")";
    case Op::Add: return "(" + a(0) + " + " + a(1) + ")";
    case Op::Sub: return "(" + a(0) + " - " + a(1) + ")";
    case Op::Mul: return "(" + a(0) + " * " + a(1) + ")";
    case Op::Div: return "(" + a(0) + " / " + a(1) + ")";
    case Op::Min: return "fmin(" + a(0) + ", " + a(1) + ")";
    case Op::Max: return "fmax(" + a(0) + ", " + a(1) + ")";
    case Op::Clamp: return "fmin(fmax(" + a(0) + ", " + a(1) + "), " + a(2) + ")";
    case Op::Pow: return "pow(" + a(0) + ", " + a(1) + ")";
    case Op::Lut: return lutName + "(clamp(" + a(0) + ", 0.0f, 1.0f))";
  }
  return "0.0f";
}

// Postfix, operands first; returns the stack depth the node needs.
int program(const Node& n, std::vector<Expression::Instruction>& out) {
  using P = Expression::ProgramOp;
  int depth = 0, k = 0;
  for (const auto& a : n.args) depth = std::max(depth, k++ + program(*a, out));
  P op = P::Number;
  switch (n.op) {
    case Op::Number: op = P::Number; break;
    case Op::Attr: op = P(int(P::I) + n.attr); break;
    case Op::Neg: op = P::Neg; break;
    case Op::Add: op = P::Add; break;
    case Op::Sub: op = P::Sub; break;
    case Op::Mul: op = P::Mul; break;
    case Op::Div: op = P::Div; break;
    case Op::Min: op = P::Min; break;
    case Op::Max: op = P::Max; break;
    case Op::Clamp: op = P::Clamp; break;
    case Op::Pow: op = P::Pow; break;
    case Op::Lut: op = P::Lut; break;
  }
  out.push_back({op, n.op == Op::Number ? float(n.value) : 0.0f});
  return std::max(depth, 1);
}

unsigned usesOf(const Node& n) {
  unsigned m = n.op == Op::Attr ? (1u << n.attr) : 0u;
  for (const auto& a : n.args) m |= usesOf(*a);
  return m;
}

const std::array<Interval, kAttributeCount> kUnit = {Interval{0, 1}, Interval{0, 1}, Interval{0, 1}, Interval{0, 1}, Interval{0, 1}};

} // namespace

Expression Expression::parse(const std::string& text) {
  if (text.size() > 4096) throw ExpressionError(4096, "the expression is longer than 4096 characters");
  Expression e;
  e.text_ = text;
  Parser p(e.text_);
  e.root_ = p.parseAll();
  (void)rangeOf(*e.root_, kUnit, true);
  return e;
}

bool Expression::isColour() const { return root_ && root_->colour; }
unsigned Expression::attributes() const { return root_ ? usesOf(*root_) : 0u; }
Interval Expression::range() const { return rangeOf(*root_, kUnit, false); }
Interval Expression::rangeOver(const std::array<Interval, kAttributeCount>& in) const { return rangeOf(*root_, in, false); }

double Expression::evaluate(const AttributeSample& s, const std::function<Rgb(double)>* lut) const {
  if (!root_->colour) return eval(*root_, s, nullptr, 0);
  double m = 0;
  for (int c = 0; c < 3; ++c) m += eval(*root_, s, lut, c);
  return m / 3;
}

Rgb Expression::evaluateColour(const AttributeSample& s, const std::function<Rgb(double)>& lut) const {
  if (!root_->colour) return lut(std::clamp(eval(*root_, s, nullptr, 0), 0.0, 1.0));
  Rgb out;
  for (int c = 0; c < 3; ++c) out[size_t(c)] = std::clamp(eval(*root_, s, &lut, c), 0.0, 1.0);
  return out;
}

std::string Expression::toOpenCL(const std::string& lutName) const {
  // A colour expression's scalars broadcast against float3 in OpenCL C.
  return emit(*root_, lutName);
}

std::vector<Expression::Instruction> Expression::toProgram() const {
  std::vector<Instruction> out;
  const int depth = program(*root_, out);
  if (depth > kMaxStack || out.size() > std::size_t(kMaxProgram)) return {};
  return out;
}

Expression::Expression(const Expression&) = default;
Expression& Expression::operator=(const Expression&) = default;
Expression::Expression(Expression&&) noexcept = default;
Expression& Expression::operator=(Expression&&) noexcept = default;
Expression::~Expression() = default;

} // namespace motiontf::tf
