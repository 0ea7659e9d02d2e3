// Layout analysis on hand-built records: the sorting rules of the importer
// without any file I/O.
#include "CineLayout.h"

#include <algorithm>

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

using namespace motiontf::dicom;

namespace {

// A short-axis-like stack: normal = row x col; positions along it.
struct Stack {
  std::array<double, 6> iop{0.6, 0.8, 0.0, -0.4, 0.3, std::sqrt(0.75)};
  std::array<double, 3> normal() const {
    return {iop[1] * iop[5] - iop[2] * iop[4], iop[2] * iop[3] - iop[0] * iop[5], iop[0] * iop[4] - iop[1] * iop[3]};
  }
  std::vector<ImageRecord> make(int slices, int phases, double spacing = 8.0) const {
    std::vector<ImageRecord> v;
    auto n = normal();
    for (int z = 0; z < slices; ++z)
      for (int t = 0; t < phases; ++t) {
        ImageRecord r;
        r.path = "img" + std::to_string(z * phases + t);
        r.format.rows = 8;
        r.format.columns = 10;
        r.pixelSpacingMm = std::array<double, 2>{1.5, 1.25};
        r.orientation = iop;
        r.positionMm = std::array<double, 3>{10 + n[0] * spacing * z, -20 + n[1] * spacing * z, 5 + n[2] * spacing * z};
        r.triggerTimeMs = 15.0 + t * 40.0;
        // Instance numbers run against the geometry: sorting must not use them.
        r.instanceNumber = 1000 - (z * phases + t);
        v.push_back(r);
      }
    return v;
  }
};

} // namespace

TEST(CineLayout, SortsPositionsAlongNormalNotByInstanceNumber) {
  Stack s;
  auto recs = s.make(4, 3);
  std::reverse(recs.begin(), recs.end());
  auto L = analyseCine(recs);
  ASSERT_TRUE(L.usable) << L.problem;
  EXPECT_EQ(L.slicePositions, 4);
  EXPECT_EQ(L.phases, 3);
  EXPECT_NEAR(L.sliceSpacingMm, 8.0, 1e-9);
  for (int z = 0; z < 4; ++z)
    for (int t = 0; t < 3; ++t) EXPECT_EQ(recs[size_t(L.recordIndex[size_t(z)][size_t(t)])].path, "img" + std::to_string(z * 3 + t));
}

TEST(CineLayout, OrientationJitterInSixthDecimalIsOneStack) {
  Stack s;
  auto recs = s.make(3, 2);
  (*recs[2].orientation)[3] += 1e-6;  // as SCD0000301: -0.307716 vs -0.307715
  auto L = analyseCine(recs);
  EXPECT_TRUE(L.usable) << L.problem;
  EXPECT_EQ(L.slicePositions, 3);
}

TEST(CineLayout, PhaseIsTriggerRankWithinEachSlice) {
  Stack s;
  auto recs = s.make(2, 3);
  // Slice 1 triggers on a faster beat: its phase k is earlier than slice 0's.
  for (auto& r : recs)
    if (r.path.string() >= "img3") r.triggerTimeMs = *r.triggerTimeMs * 0.9;
  auto L = analyseCine(recs);
  ASSERT_TRUE(L.usable);
  EXPECT_EQ(L.phases, 3);
  EXPECT_NEAR(L.triggerTimeMs[1][2], 95.0 * 0.9, 1e-9);
  EXPECT_EQ(recs[size_t(L.recordIndex[1][2])].path, "img5");
}

TEST(CineLayout, MissingPhaseIsRefusedNamingThePosition) {
  Stack s;
  auto recs = s.make(3, 4);
  recs.erase(recs.begin() + 5);  // slice 1, phase 1
  auto L = analyseCine(recs);
  EXPECT_FALSE(L.usable);
  EXPECT_EQ(L.slicePositions, 3);
  EXPECT_EQ(L.phases, 4);
  EXPECT_NE(L.problem.find("slice position 2 of 3"), std::string::npos) << L.problem;
  EXPECT_NE(L.problem.find("has 3 phases where the others have 4"), std::string::npos) << L.problem;
  EXPECT_NE(L.problem.find("img4"), std::string::npos) << L.problem;
}

TEST(CineLayout, UnevenSpacingIsRefusedNamingFiles) {
  Stack s;
  auto recs = s.make(4, 2);
  auto n = s.normal();
  for (auto& r : recs)  // slices 2 and 3 shifted by one more slice: a gap
    if (r.path.string() >= "img4")
      for (int d = 0; d < 3; ++d) (*r.positionMm)[size_t(d)] += 8.0 * n[size_t(d)];
  auto L = analyseCine(recs);
  EXPECT_FALSE(L.usable);
  EXPECT_NE(L.problem.find("unevenly spaced"), std::string::npos) << L.problem;
  EXPECT_NE(L.problem.find("16.00 mm between img2 and img4"), std::string::npos) << L.problem;
}

TEST(CineLayout, SingleSliceTakesSpacingFromHeader) {
  Stack s;
  auto recs = s.make(1, 5);
  for (auto& r : recs) r.spacingBetweenSlicesMm = 6.5;
  auto L = analyseCine(recs);
  ASSERT_TRUE(L.usable) << L.problem;
  EXPECT_EQ(L.slicePositions, 1);
  EXPECT_TRUE(L.sliceSpacingFromHeader);
  EXPECT_DOUBLE_EQ(L.sliceSpacingMm, 6.5);
}

TEST(CineLayout, NoTriggerTimeFallsBackToInstanceNumberAndSaysSo) {
  Stack s;
  auto recs = s.make(2, 3);
  for (auto& r : recs) r.triggerTimeMs.reset();
  auto L = analyseCine(recs);
  ASSERT_TRUE(L.usable) << L.problem;
  EXPECT_FALSE(L.triggerTimesPresent);
  ASSERT_EQ(L.warnings.size(), 1u);
  EXPECT_NE(L.warnings[0].find("Instance Number"), std::string::npos);
  // Instance numbers decrease with t in make(): phase 0 is the last written.
  EXPECT_EQ(recs[size_t(L.recordIndex[0][0])].path, "img2");
}

TEST(CineLayout, ATriggerTimeOutsideAnyCycleIsNotUsedAndNamed) {
  // A damaged Trigger Time (1.7e308 ms, before the R wave, or a day) is not
  // used: the phases are ordered by instance number, and the file is named.
  for (const double bad : {1.7e308, -40.0, 86400000.0}) {
    Stack s;
    auto recs = s.make(2, 3);
    recs[5].triggerTimeMs = bad;
    auto L = analyseCine(recs);
    ASSERT_TRUE(L.usable) << L.problem;
    EXPECT_FALSE(L.triggerTimesPresent);
    EXPECT_FALSE(L.triggerMaxMs.has_value());
    const bool named = std::any_of(L.warnings.begin(), L.warnings.end(), [](const std::string& w) {
      return w.find("the Trigger Time of img5 is ") != std::string::npos && w.find("outside any cardiac cycle") != std::string::npos;
    });
    EXPECT_TRUE(named) << (L.warnings.empty() ? std::string("no warning") : L.warnings[0]);
    EXPECT_EQ(recs[size_t(L.recordIndex[0][0])].path, "img2");  // ordered by instance number instead
  }
}

TEST(CineLayout, DuplicateTriggerTimeIsAmbiguous) {
  Stack s;
  auto recs = s.make(2, 3);
  recs[1].triggerTimeMs = recs[0].triggerTimeMs;
  auto L = analyseCine(recs);
  EXPECT_FALSE(L.usable);
  EXPECT_NE(L.problem.find("ambiguous"), std::string::npos) << L.problem;
}

TEST(CineLayout, MixedSizesAndOrientationsAreRefused) {
  Stack s;
  auto recs = s.make(2, 2);
  recs[3].format.rows = 9;
  EXPECT_NE(analyseCine(recs).problem.find("mixes image sizes"), std::string::npos);
  recs = s.make(2, 2);
  recs[3].orientation = std::array<double, 6>{1, 0, 0, 0, 1, 0};
  EXPECT_NE(analyseCine(recs).problem.find("mixes slice orientations"), std::string::npos);
}

TEST(CineLayout, ShearedStackIsRefused) {
  Stack s;
  auto recs = s.make(3, 2);
  for (auto& r : recs)
    if (r.path.string() >= "img4") (*r.positionMm)[0] += 5.0;
  auto L = analyseCine(recs);
  EXPECT_FALSE(L.usable);
  EXPECT_NE(L.problem.find("not stacked"), std::string::npos) << L.problem;
}

TEST(CineLayout, MemoryLimitIsEnforced) {
  Stack s;
  auto recs = s.make(2, 2);
  LayoutLimits tiny;
  tiny.maxVoxelBytes = 1000;  // 10 x 8 x 2 x 2 floats = 1280 bytes
  auto L = analyseCine(recs, tiny);
  EXPECT_FALSE(L.usable);
  EXPECT_NE(L.problem.find("limit"), std::string::npos);
}

TEST(CineLayout, StaticVolumeIsNotACine) {
  Stack s;
  auto L = analyseCine(s.make(5, 1));
  EXPECT_FALSE(L.usable);
  EXPECT_EQ(L.slicePositions, 5);
  EXPECT_NE(L.problem.find("static volume"), std::string::npos);
}

TEST(CineLayout, TheStudyMustFitTheMachinesMemoryWithItsMotionAndAttributes) {
  // The default: three quarters of the machine's memory (or its control group's).
  const MemoryLimit machine = studyMemoryLimit();
  std::ifstream meminfo("/proc/meminfo");
  std::string key;
  std::uint64_t kb = 0;
  meminfo >> key >> kb;
  ASSERT_EQ(key, "MemTotal:");
  EXPECT_GT(machine.bytes, 0u);
  EXPECT_LE(machine.bytes, kb * 1024 / 4 * 3 + 1);
  EXPECT_NE(machine.why.find("three quarters"), std::string::npos) << machine.why;
  // 10 x 8 x 2 positions x 2 phases of floats is 1280 bytes; with its motion and attributes 8 times that.
  Stack s;
  auto recs = s.make(2, 2);
  LayoutLimits fits, tooSmall;
  fits.memory = {1280 * kStudyBytesPerImageByte, "a test"};
  tooSmall.memory = {1280 * kStudyBytesPerImageByte - 1, "a test"};
  EXPECT_TRUE(analyseCine(recs, fits).usable) << analyseCine(recs, fits).problem;
  const auto L = analyseCine(recs, tooSmall);
  EXPECT_FALSE(L.usable);
  EXPECT_NE(L.problem.find("for its 4D image, motion and attributes, more than the"), std::string::npos) << L.problem;
  EXPECT_NE(L.problem.find("(a test)"), std::string::npos) << L.problem;
}
