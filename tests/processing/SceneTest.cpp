// Scene files: every shipped scene parses; anything wrong is refused with a
// message that names the key.
#include "Scene.h"

#include <gtest/gtest.h>

using namespace motiontf::phantom;

namespace {
std::string refusal(const std::string& json) {
  try {
    parseScene(json, "test.json");
  } catch (const SceneError& e) {
    return e.what();
  }
  return "(accepted)";
}
} // namespace

TEST(Scene, ShippedScenesParse) {
  auto names = builtInSceneNames();
  for (const char* want : {"clean", "noisy", "strain-intensity", "distractors", "through-plane", "hard"})
    EXPECT_NE(std::find(names.begin(), names.end(), want), names.end()) << want;
  for (const auto& n : names) {
    Scene s = loadScene(n);
    EXPECT_EQ(s.name, n);
    EXPECT_EQ(s.grid.size[0], 256);
    EXPECT_EQ(s.grid.size[2], 12);
    EXPECT_EQ(s.grid.phases, 25);
  }
  EXPECT_TRUE(loadScene("clean").effects.empty());
  EXPECT_EQ(loadScene("hard").effects.size(), 5u);
}

TEST(Scene, DefaultsAreCmrLike) {
  Scene s = parseScene("{}", "empty.json");
  EXPECT_EQ(s.grid.size, (std::array<int, 3>{256, 256, 12}));
  EXPECT_EQ(s.grid.spacingMm, (std::array<double, 3>{1.4, 1.4, 8.0}));
  EXPECT_EQ(s.grid.phases, 25);
  EXPECT_TRUE(s.effects.empty());
}

TEST(Scene, UnknownKeysAreRefusedByName) {
  EXPECT_NE(refusal(R"({"anatomy":{"leftVentricle":{"ejectionFractoin":0.5}}})").find("'anatomy.leftVentricle.ejectionFractoin' is not a known key"),
            std::string::npos);
  EXPECT_NE(refusal(R"({"gird":{}})").find("'gird' is not a known key"), std::string::npos);
  EXPECT_NE(refusal(R"({"effects":[{"type":"ricianNoise","snr":20,"colour":1}]})").find("'effects[0].colour'"), std::string::npos);
}

TEST(Scene, WrongTypesAndRangesAreRefusedByName) {
  EXPECT_NE(refusal(R"({"grid":{"phases":"25"}})").find("'grid.phases' must be an integer"), std::string::npos);
  EXPECT_NE(refusal(R"({"grid":{"phases":2.5}})").find("'grid.phases' must be an integer"), std::string::npos);
  EXPECT_NE(refusal(R"({"grid":{"size":[256,256]}})").find("'grid.size' must be an array of 3"), std::string::npos);
  EXPECT_NE(refusal(R"({"grid":{"spacingMm":[1.4,-1,8]}})").find("'grid.spacingMm[1]' must lie in"), std::string::npos);
  EXPECT_NE(refusal(R"({"anatomy":{"leftVentricle":{"ejectionFraction":1.5}}})").find("'anatomy.leftVentricle.ejectionFraction' must lie in [0.05, 0.85], got 1.5"),
            std::string::npos);
  EXPECT_NE(refusal(R"({"grid":{"size":[1024,1024,256],"phases":100}})").find("'grid'"), std::string::npos);
  EXPECT_NE(refusal(R"({"anatomy":{"distractors":[{"kind":"kidney"}]}})").find("'anatomy.distractors[0].kind' must be one of"), std::string::npos);
  EXPECT_NE(refusal(R"({"anatomy":{"leftVentricle":{"baseAboveCentreMm":50}}})").find("baseAboveCentreMm"), std::string::npos);
}

TEST(Scene, EffectsAreChecked) {
  EXPECT_NE(refusal(R"({"effects":[{"type":"blur"}]})").find("'effects[0].type' must be one of ricianNoise"), std::string::npos);
  EXPECT_NE(refusal(R"({"effects":[{"snr":3}]})").find("'effects[0].type' is required"), std::string::npos);
  EXPECT_NE(refusal(R"({"effects":[{"type":"ricianNoise"}]})").find("'effects[0].sigma' or 'snr' must be given"), std::string::npos);
  EXPECT_NE(refusal(R"({"effects":[{"type":"ricianNoise","snr":5},{"type":"ricianNoise","snr":6}]})").find("a second time"), std::string::npos);
  EXPECT_NE(refusal(R"({"effects":[{"type":"breathingDrift","amplitudeMm":30}]})").find("'effects[0].amplitudeMm'"), std::string::npos);
  EXPECT_NE(refusal(R"({"effects":[{"type":"sliceProfile"}]})").find("'effects[0].thicknessMm' is required"), std::string::npos);
  EXPECT_NE(refusal("{\"grid\": {").find("not valid JSON"), std::string::npos);
  EXPECT_NE(refusal("[1,2]").find("must be a JSON object"), std::string::npos);
  EXPECT_THROW(loadScene("/no/such/scene.json"), SceneError);
}
