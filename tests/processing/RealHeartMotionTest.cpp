// Real hearts as the judge: on each shared Sunnybrook patient, the expert
// endocardial contours carried through our default fields (end-diastole to
// end-systole and back) must land closer to the expert contours than
// OpenCV's Farneback and DIS flows (per slice, on the same normalised
// phases) carry them, and mu must concentrate in the epicardium at least
// three times as much as intensity. The ranking must hold on the same series
// with coarser pixels too (2 x 2 binned, as a lower-resolution scan gives
// them), and mu's concentration with half the phases (twice the motion per
// step; where end-diastole is the last phase, the step leaving it spans the
// gating gap and one phase more). Skips when ../shared/data is absent.
#include "Attributes.h"
#include "FlowPeers.h"
#include "MotionEstimation.h"
#include "SunnybrookContours.h"
#include "TestData.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

using namespace motiontf;

namespace {

struct Outcome {
  double meanContourMm = 0;
  double muConcentration = 0;
};

double meanDistance(const bench::ContouredStudy& s, const MotionField4D& field) {
  const auto& g = s.cine.geometry();
  const auto fields = bench::imageAxisFields(field);
  double sum = 0;
  for (const auto& c : s.slices) {
    sum += bench::compareContours(bench::propagate(bench::onSlice(c.edInner, c.slice), c.edPhase, c.esPhase, fields, g), c.esInner, g).meanMm;
    sum += bench::compareContours(bench::propagate(bench::onSlice(c.esInner, c.slice), c.esPhase, c.edPhase, fields, g), c.edInner, g).meanMm;
  }
  return sum / double(2 * s.slices.size());
}

double concentration(const bench::ContouredStudy& s, Attributes& a, Attribute which) {
  double sum = 0;
  int n = 0;
  for (const auto& c : s.slices)
    if (!c.outer.empty()) sum += bench::massConcentration(*a.get(which, c.outerPhase), s.cine.geometry(), c.slice, c.outer), ++n;
  return n ? sum / n : 0;
}

// mu must find the heart better than either of its parts does alone: the
// evidence (ev) and the speed without the evidence (mu of the same field
// with no evidence) are each measured the same way, and mu must beat both
// by a tenth. A mu that dropped either part would then fail.
void expectMuBeatsItsParts(const bench::ContouredStudy& study, const MotionField4D& field, double cMu, const std::string& what) {
  Attributes withEvidence(study.cine, [&]() -> const MotionField4D& { return field; });
  MotionField4D speedOnly = field;
  speedOnly.evidence.clear();
  Attributes withoutEvidence(study.cine, [&]() -> const MotionField4D& { return speedOnly; });
  const double cEv = concentration(study, withEvidence, Attribute::ev), cSpeed = concentration(study, withoutEvidence, Attribute::mu);
  std::printf("%s: mass concentration in the epicardium: ev alone %.2f, speed alone %.2f, mu %.2f\n", what.c_str(), cEv, cSpeed, cMu);
  EXPECT_GT(cMu, 1.1 * cEv) << what << ": mu finds the heart no better than its evidence alone";
  EXPECT_GT(cMu, 1.1 * cSpeed) << what << ": mu finds the heart no better than the speed alone";
}

struct Distances {
  double none = 0, ours = 0, farneback = 0, dis = 0;
};

// Ours (the defaults) and the peers per slice on the same normalised phases, as the benchmark runs them.
Distances contourDistances(const bench::ContouredStudy& study, MotionField4D* oursOut = nullptr) {
  auto ours = flow::estimateMotion(study.cine, flow::FlowParams{});
  const auto& g = study.cine.geometry();
  const auto scale = flow::robustScale(study.cine);
  MotionField4D farneback(g), dis(g);
  for (std::size_t t = 0; t < g.size[3]; ++t) {
    const auto a = flow::phaseVolume(study.cine, t, scale), b = flow::phaseVolume(study.cine, (t + 1) % g.size[3], scale);
    farneback.setPhaseFromImageAxes(t, bench::opencvFarnebackPerSlice(a, b));
    dis.setPhaseFromImageAxes(t, bench::opencvDisPerSlice(a, b));
  }
  Distances d{meanDistance(study, MotionField4D(g)), meanDistance(study, ours.field), meanDistance(study, farneback), meanDistance(study, dis)};
  if (oursOut) *oursOut = std::move(ours.field);
  return d;
}

} // namespace

class RealHeartMotion : public ::testing::TestWithParam<const char*> {};

TEST_P(RealHeartMotion, BeatsFarnebackAndDisOnExpertContoursAndMuFindsTheHeart) {
  const std::filesystem::path data = std::filesystem::path(MOTIONTF_SHARED_DATA) / "sunnybrook_scd_sax/final_data";
  if (!std::filesystem::is_directory(data)) GTEST_SKIP() << "shared data not found at " << data;
  const auto study = bench::loadContouredStudy(data, GetParam());
  ASSERT_GE(study.slices.size(), 6u);

  MotionField4D ours;
  const Distances d = contourDistances(study, &ours);
  std::printf("%s: mean contour distance no motion %.3f, motiontf %.3f, Farneback %.3f, DIS %.3f mm\n", GetParam(), d.none, d.ours, d.farneback, d.dis);
  EXPECT_LT(d.ours, d.farneback);
  EXPECT_LT(d.ours, d.dis);
  EXPECT_LT(d.ours, 0.5 * d.none);

  Attributes a(study.cine, [&]() -> const MotionField4D& { return ours; });
  Attributes still(study.cine, nullptr);
  const double cMu = concentration(study, a, Attribute::mu), cI = concentration(study, still, Attribute::I);
  std::printf("%s: mass concentration in the epicardium: mu %.2f, I %.2f\n", GetParam(), cMu, cI);
  EXPECT_GT(cMu, 3 * cI);
  // And at least twice the concentration of a window-averaged speed
  // normalised over every voxel (9.35 and 2.97 on these patients): the bar
  // that mu's evidence and normalisation over moving tissue must clear.
  const double before = std::string(GetParam()) == "SCD0000101" ? 9.35 : 2.97;
  EXPECT_GE(cMu, 2 * before);
  expectMuBeatsItsParts(study, ours, cMu, GetParam());
}

TEST_P(RealHeartMotion, WithCoarserPixelsStillBeatsFarnebackAndDis) {
  const std::filesystem::path data = std::filesystem::path(MOTIONTF_SHARED_DATA) / "sunnybrook_scd_sax/final_data";
  if (!std::filesystem::is_directory(data)) GTEST_SKIP() << "shared data not found at " << data;
  bench::Degradation binned;
  binned.binInPlane = 2;
  const auto study = bench::degradeStudy(bench::loadContouredStudy(data, GetParam()), binned);
  ASSERT_EQ(study.cine.geometry().size[0], 128u);
  const Distances d = contourDistances(study);
  std::printf("%s, 2 x 2 binned: mean contour distance no motion %.3f, motiontf %.3f, Farneback %.3f, DIS %.3f mm\n", GetParam(), d.none, d.ours, d.farneback,
              d.dis);
  EXPECT_LT(d.ours, d.farneback);
  EXPECT_LT(d.ours, d.dis);
}

TEST_P(RealHeartMotion, WithHalfThePhasesMuStillFindsTheHeart) {
  const std::filesystem::path data = std::filesystem::path(MOTIONTF_SHARED_DATA) / "sunnybrook_scd_sax/final_data";
  if (!std::filesystem::is_directory(data)) GTEST_SKIP() << "shared data not found at " << data;
  bench::Degradation halved;
  halved.dropPhases = true;
  const auto study = bench::degradeStudy(bench::loadContouredStudy(data, GetParam()), halved);
  ASSERT_EQ(study.cine.geometry().size[3], 11u);
  const auto ours = flow::estimateMotion(study.cine, flow::FlowParams{});
  Attributes a(study.cine, [&]() -> const MotionField4D& { return ours.field; });
  Attributes still(study.cine, nullptr);
  const double cMu = concentration(study, a, Attribute::mu), cI = concentration(study, still, Attribute::I);
  std::printf("%s, half the phases: mass concentration in the epicardium: mu %.2f, I %.2f\n", GetParam(), cMu, cI);
  EXPECT_GT(cMu, 3 * cI);
  expectMuBeatsItsParts(study, ours.field, cMu, std::string(GetParam()) + ", half the phases");
}

INSTANTIATE_TEST_SUITE_P(Sunnybrook, RealHeartMotion, ::testing::Values("SCD0000101", "SCD0000301"));
