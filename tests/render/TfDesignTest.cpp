#include "Expression.h"
#include "TestData.h"
#include "TfDesign.h"

#include <gtest/gtest.h>

#include <functional>

#include <optional>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>

using namespace motiontf::tf;

namespace {

std::size_t errorAt(const std::string& text) {
  try {
    (void)Expression::parse(text);
  } catch (const ExpressionError& e) {
    return e.position();
  }
  ADD_FAILURE() << "'" << text << "' was accepted";
  return std::string::npos;
}

std::string errorOf(const std::string& text) {
  try {
    (void)Expression::parse(text);
  } catch (const ExpressionError& e) {
    return e.what();
  }
  return "";
}

const std::function<Rgb(double)> kGrey = [](double x) { return Rgb{x, x, x}; };

} // namespace

TEST(Expression, EvaluatesThePapersDesigns) {
  AttributeSample s{0.8, 0.3, 0.5, 0.1, 0.7};
  EXPECT_DOUBLE_EQ(Expression::parse("mu").evaluate(s), 0.5);
  EXPECT_DOUBLE_EQ(Expression::parse("ev*I").evaluate(s), 0.7 * 0.8);
  EXPECT_DOUBLE_EQ(Expression::parse("mu*I").evaluate(s), 0.4);
  EXPECT_DOUBLE_EQ(Expression::parse("gmu").evaluate(s), 0.1);
  EXPECT_DOUBLE_EQ(Expression::parse(" 2 * (I - gI) / (mu + 1) ").evaluate(s), 2 * (0.8 - 0.3) / 1.5);
  EXPECT_DOUBLE_EQ(Expression::parse("clamp(pow(I, 2) + min(mu, gI) - max(0.1, gmu), 0, 1)").evaluate(s), std::clamp(0.64 + 0.3 - 0.1, 0.0, 1.0));
  EXPECT_DOUBLE_EQ(Expression::parse("-I + 1").evaluate(s), 1 - 0.8);
  EXPECT_DOUBLE_EQ(Expression::parse("1e-1 * I").evaluate(s), 0.08);
  const auto c = Expression::parse("mu*lut(I)");
  EXPECT_TRUE(c.isColour());
  const Rgb rgb = c.evaluateColour(s, [](double x) { return Rgb{x, 1 - x, 0.5}; });
  EXPECT_DOUBLE_EQ(rgb[0], 0.5 * 0.8);
  EXPECT_DOUBLE_EQ(rgb[1], 0.5 * (1 - 0.8));
  EXPECT_DOUBLE_EQ(rgb[2], 0.25);
  // A scalar colour expression goes through the map.
  EXPECT_DOUBLE_EQ(Expression::parse("mu").evaluateColour(s, kGrey)[1], 0.5);
}

TEST(Expression, KnowsWhatItReads) {
  EXPECT_EQ(Expression::parse("I").attributes(), unsigned(UsesI));
  EXPECT_EQ(Expression::parse("mu*I").attributes(), unsigned(UsesI | UsesMu));
  EXPECT_EQ(Expression::parse("lut(gmu) * gI").attributes(), unsigned(UsesGMu | UsesGI));
  EXPECT_EQ(Expression::parse("ev*I").attributes(), unsigned(UsesEv | UsesI));
  EXPECT_EQ(Expression::parse("0.5").attributes(), 0u);
}

TEST(Expression, RefusesWithThePositionOfTheOffendingCharacter) {
  EXPECT_EQ(errorAt("mu * foo"), 5u);
  EXPECT_NE(errorOf("mu * foo").find("unknown name 'foo'"), std::string::npos);
  EXPECT_NE(errorOf("mu * foo").find("character 6"), std::string::npos);  // 1-based in the message
  EXPECT_EQ(errorAt("mu * "), 5u);
  EXPECT_EQ(errorAt("(mu + I"), 7u);
  EXPECT_EQ(errorAt("mu I"), 3u);
  EXPECT_EQ(errorAt("I # 2"), 2u);
  EXPECT_EQ(errorAt("min(I)"), 0u);
  EXPECT_EQ(errorAt(""), 0u);
  EXPECT_EQ(errorAt("   "), 0u);
  EXPECT_EQ(errorAt("lut(lut(I))"), 4u);  // lut takes a number
  EXPECT_EQ(errorAt("I / lut(I)"), 4u);   // no division by a colour
  // A character past ASCII is named whole, not as its first byte.
  EXPECT_NE(errorOf("I\u00d72").find("unexpected '\u00d7'"), std::string::npos) << errorOf("I\u00d72");
  EXPECT_NE(errorOf("\u00b5").find("unexpected '\u00b5'"), std::string::npos) << errorOf("\u00b5");
}

TEST(Expression, RefusesDivisionsAndPowersThatCanBeInfinite) {
  EXPECT_EQ(errorAt("I / mu"), 4u);
  EXPECT_NE(errorOf("I / mu").find("can be 0"), std::string::npos);
  EXPECT_EQ(errorAt("I / (mu - 0.5)"), 4u);
  EXPECT_EQ(errorAt("1 / (I - I)"), 4u);
  EXPECT_EQ(errorAt("pow(mu, -1)"), 4u);
  EXPECT_EQ(errorAt("pow(I - 0.5, 0.5)"), 4u);
  EXPECT_EQ(errorAt("pow(10, 100 * I)"), 0u);  // overflows
  // Kept away from zero: accepted, and finite everywhere.
  for (const char* ok : {"I / (mu + 0.1)", "I / max(mu, 0.01)", "gI / (1 + gmu)", "pow(mu, 0.5)", "pow(I - 0.5, 2)", "I / -(mu + 1)"}) {
    const auto e = Expression::parse(ok);
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(0, 1);
    for (int k = 0; k < 2000; ++k) {
      AttributeSample s{u(rng), u(rng), u(rng), u(rng)};
      if (k == 0) s = {0, 0, 0, 0};
      if (k == 1) s = {1, 1, 1, 1};
      const double v = e.evaluate(s);
      ASSERT_TRUE(std::isfinite(v)) << ok;
      const Interval r = e.range();
      ASSERT_GE(v, r.lo - 1e-12) << ok;
      ASSERT_LE(v, r.hi + 1e-12) << ok;
    }
  }
}

TEST(Expression, RangeOverBlocksIsConservative) {
  const auto e = Expression::parse("mu*I - 0.2*gI");
  const std::array<Interval, motiontf::kAttributeCount> in = {Interval{0.2, 0.4}, Interval{0.0, 0.5}, Interval{0.1, 0.3}, Interval{0, 0}, Interval{0.5, 0.6}};
  const Interval r = e.rangeOver(in);
  EXPECT_NEAR(r.lo, 0.2 * 0.1 - 0.1, 1e-12);
  EXPECT_NEAR(r.hi, 0.4 * 0.3, 1e-12);
  const Interval q = Expression::parse("ev*I").rangeOver(in);
  EXPECT_NEAR(q.lo, 0.5 * 0.2, 1e-12);
  EXPECT_NEAR(q.hi, 0.6 * 0.4, 1e-12);
}

TEST(Expression, RandomExpressionsStayInsideTheirBoundsOverRandomBlocks) {
  // Property: for random expressions of the language and random sub-boxes of
  // the inputs, every value the expression takes inside the box (dense
  // random samples and the box's corners) lies within rangeOver(box). A bound
  // that is too tight would let the ray caster skip a block that is not empty.
  std::mt19937 rng(20261217);
  std::uniform_real_distribution<double> u(0, 1);
  const char* names[motiontf::kAttributeCount] = {"I", "gI", "mu", "gmu", "ev"};
  std::function<std::string(int)> gen = [&](int depth) -> std::string {
    const int pick = depth <= 0 ? int(u(rng) * 2) : int(u(rng) * 9);
    switch (pick) {
    case 0: return names[int(u(rng) * motiontf::kAttributeCount) % motiontf::kAttributeCount];
    case 1: return std::to_string(std::round(u(rng) * 200) / 100.0 - 0.5).substr(0, 5);
    case 2: return "(" + gen(depth - 1) + " + " + gen(depth - 1) + ")";
    case 3: return "(" + gen(depth - 1) + " - " + gen(depth - 1) + ")";
    case 4: return "(" + gen(depth - 1) + " * " + gen(depth - 1) + ")";
    case 5: return "(" + gen(depth - 1) + " / (" + gen(depth - 1) + " + 1.5))";
    case 6: return "min(" + gen(depth - 1) + ", " + gen(depth - 1) + ")";
    case 7: return "max(" + gen(depth - 1) + ", " + gen(depth - 1) + ")";
    default: return u(rng) < 0.5 ? "clamp(" + gen(depth - 1) + ", 0.1, 0.6)" : std::string("pow(") + names[int(u(rng) * motiontf::kAttributeCount) % motiontf::kAttributeCount] + ", " + std::to_string(1 + int(u(rng) * 3)) + ")";
    }
  };
  int checked = 0, refused = 0;
  for (int k = 0; k < 400; ++k) {
    const std::string text = gen(1 + int(u(rng) * 4));
    std::optional<Expression> e;
    try {
      e = Expression::parse(text);
    } catch (const ExpressionError&) {
      ++refused;  // could be infinite somewhere: refused by design
      continue;
    }
    for (int b = 0; b < 5; ++b) {
      std::array<Interval, motiontf::kAttributeCount> box;
      for (auto& in : box) {
        const double a = u(rng), c = u(rng);
        in = u(rng) < 0.2 ? Interval{a, a} : Interval{std::min(a, c), std::max(a, c)};
      }
      const Interval r = e->rangeOver(box), all = e->range();
      ASSERT_LE(r.lo, r.hi + 1e-12) << text;
      auto check = [&](const AttributeSample& s) {
        const double v = e->evaluate(s);
        ASSERT_TRUE(std::isfinite(v)) << text;
        ASSERT_GE(v, r.lo - 1e-9) << text;
        ASSERT_LE(v, r.hi + 1e-9) << text;
        ASSERT_GE(v, all.lo - 1e-9) << text;
        ASSERT_LE(v, all.hi + 1e-9) << text;
      };
      for (int corner = 0; corner < 32; ++corner)
        check({corner & 1 ? box[0].hi : box[0].lo, corner & 2 ? box[1].hi : box[1].lo, corner & 4 ? box[2].hi : box[2].lo,
               corner & 8 ? box[3].hi : box[3].lo, corner & 16 ? box[4].hi : box[4].lo});
      for (int n = 0; n < 300; ++n) {
        auto at = [&](const Interval& i) { return i.lo + u(rng) * (i.hi - i.lo); };
        check({at(box[0]), at(box[1]), at(box[2]), at(box[3]), at(box[4])});
      }
      ++checked;
    }
  }
  std::printf("%d random blocks over %d expressions checked (%d refused as possibly infinite)\n", checked, checked / 5, refused);
  EXPECT_GT(checked, 1000);
}

TEST(Expression, OpenCLTextNamesOnlyKernelVariables) {
  const auto e = Expression::parse("clamp(mu*I, 0, 0.5) / (gI + 1)");
  const std::string cl = e.toOpenCL("LUT");
  EXPECT_NE(cl.find("a_mu"), std::string::npos);
  EXPECT_NE(cl.find("a_I"), std::string::npos);
  EXPECT_NE(cl.find("(1.0f)"), std::string::npos);
  EXPECT_EQ(Expression::parse("lut(I)").toOpenCL("LUT").rfind("LUT(", 0), 0u);
}

TEST(TfDesign, ColourMapsAndCurveAreData) {
  const auto names = colourMapNames();
  for (const char* want : {"rainbow", "red-green", "greyscale", "viridis"})
    EXPECT_NE(std::find(names.begin(), names.end(), want), names.end()) << want;
  const auto g = colourMap("greyscale");
  EXPECT_DOUBLE_EQ(g.at(0.25)[0], 0.25);
  const auto rg = colourMap("red-green");
  EXPECT_DOUBLE_EQ(rg.at(0)[0], 1.0);
  EXPECT_DOUBLE_EQ(rg.at(1)[1], 1.0);
  // viridis: dark purple to yellow, as matplotlib's.
  const auto v = colourMap("viridis");
  EXPECT_LT(v.at(0)[1], 0.05);
  EXPECT_GT(v.at(1)[0], 0.9);
  EXPECT_THROW(colourMap("jet"), std::invalid_argument);
  OpacityCurve c({{0, 0}, {0.2, 0}, {0.6, 0.8}, {1, 0.4}});
  EXPECT_DOUBLE_EQ(c.at(0.4), 0.4);
  EXPECT_DOUBLE_EQ(c.at(-3), 0.0);
  EXPECT_DOUBLE_EQ(c.maxOver(0.3, 0.9), 0.8);
  EXPECT_DOUBLE_EQ(c.maxOver(0.0, 0.2), 0.0);
  EXPECT_THROW(OpacityCurve({{0.5, 0}, {0.2, 1}}), std::invalid_argument);
  EXPECT_THROW(OpacityCurve({{0, 0}, {1, 1.5}}), std::invalid_argument);
}

TEST(TfDesign, PresetsCoverThePapersFigures) {
  const auto names = presetNames();
  ASSERT_GE(names.size(), 10u);
  std::set<std::string> opacities, colours;
  for (const auto& n : names) {
    const TfDesign d = preset(n);
    EXPECT_EQ(d.name, n);
    opacities.insert(d.opacity.text());
    colours.insert(d.colour.text());
  }
  // Figures 3 and 8: I, gI, mu, mu*I to opacity; 9: mu, mu*I, mu*lut(I) to colour;
  // 10: DVR and mu with a red/green map; 11: gmu.
  for (const char* o : {"I", "gI", "mu", "mu*I", "gmu"}) EXPECT_TRUE(opacities.count(o)) << o;
  for (const char* c : {"lut(I)", "mu", "mu*I", "mu*lut(I)", "lut(mu)", "lut(gmu)"}) EXPECT_TRUE(colours.count(c)) << c;
  EXPECT_EQ(preset("fig10-motion-red-green").colourMap.name(), "red-green");
  EXPECT_TRUE(preset("fig3c-motion").usesMotion());
  EXPECT_TRUE(preset("evidence-times-intensity").usesMotion());  // ev comes with the motion
  EXPECT_FALSE(preset("fig10-standard-dvr").usesMotion());
}

TEST(TfDesign, JsonRoundTripAndClearRefusals) {
  motiontf::test::ScratchDir dir;
  TfDesign d = preset("fig8c-motion-times-intensity");
  d.name = "mine";
  d.curve = OpacityCurve({{0, 0}, {0.3, 0.1}, {1, 0.9}});
  const auto path = (dir.path / "mine.json").string();
  saveDesign(d, path);
  // Written whole under a temporary name and renamed: nothing else is left beside it.
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path), std::filesystem::directory_iterator{}), 1);
  const TfDesign back = loadDesign(path);
  EXPECT_EQ(back.key(), d.key());
  EXPECT_EQ(back.name, "mine");

  auto refused = [](const std::string& json) {
    try {
      (void)parseDesign(json, "d.json");
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(refused(R"({"version":1,"opacity":"mu * fo"})").find("d.json: opacity expression 'mu * fo', character 6: unknown name 'fo'"), std::string::npos);
  EXPECT_NE(refused(R"({"version":1,"colour":"I / gI"})").find("colour expression"), std::string::npos);
  EXPECT_NE(refused(R"J({"version":1,"opacity":"lut(I)"})J").find("must be a number"), std::string::npos);
  EXPECT_NE(refused(R"({"version":2})").find("version 2 is not supported"), std::string::npos);
  EXPECT_NE(refused(R"({"opacity":"I"})").find("'version' is missing"), std::string::npos);
  EXPECT_NE(refused(R"({"version":1,"opacty":"I"})").find("unknown key 'opacty'"), std::string::npos);
  EXPECT_NE(refused(R"({"version":1,"colourMap":"jet"})").find("unknown colour map 'jet'"), std::string::npos);
  EXPECT_NE(refused(R"({"version":1,"opacityCurve":[[0,0],[0.5]]})").find("opacityCurve"), std::string::npos);
  EXPECT_NE(refused("{ not json").find("d.json: not valid JSON"), std::string::npos);
  EXPECT_THROW(loadDesign((dir.path / "absent.json").string()), std::invalid_argument);
}
