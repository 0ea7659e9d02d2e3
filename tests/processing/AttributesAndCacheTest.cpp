// Lazy attributes (only what is asked is computed; I never triggers motion),
// the motion cache (reused, keyed by series and parameters, no identity in
// it) and the background task (progress, cancel).
#include "Attributes.h"
#include "MotionTask.h"
#include "PhantomSimulator.h"
#include "TestData.h"

#include <gtest/gtest.h>

#include <chrono>

#include <thread>

#include <cmath>
#include <fstream>
#include <set>
#include <string>
#include <vector>

using namespace motiontf;
using namespace motiontf::flow;
namespace fs = std::filesystem;

namespace {
Cine4D smallStudy(int phases = 4) {
  auto s = phantom::parseScene(R"({"grid":{"size":[64,64,6],"spacingMm":[2.8,2.8,8],"phases":)" + std::to_string(phases) + "}}", "s.json");
  return phantom::simulatePhantom(s).image;
}
} // namespace

TEST(Attributes, IntensityAloneNeverComputesMotion) {
  Cine4D c = smallStudy();
  int motionCalls = 0;
  MotionField4D field;
  Attributes a(c, [&]() -> const MotionField4D& {
    ++motionCalls;
    field = estimateMotion(c, FlowParams{}).field;
    return field;
  });
  const auto IVolume = a.get(Attribute::I, 1);
  const auto& I = *IVolume;
  const auto gIVolume = a.get(Attribute::gI, 1);
  const auto& gI = *gIVolume;
  EXPECT_EQ(motionCalls, 0);
  EXPECT_FALSE(a.motionRequested());
  EXPECT_EQ(a.cachedCount(), 2u);
  EXPECT_FALSE(a.isCached(Attribute::I, 0));
  for (float v : I) ASSERT_TRUE(v >= 0 && v <= 1);
  EXPECT_GT(*std::max_element(gI.begin(), gI.end()), 0.0f);
  const auto muVolume = a.get(Attribute::mu, 1);
  const auto& mu = *muVolume;
  (void)a.get(Attribute::gmu, 2);
  (void)a.get(Attribute::mu, 3);
  EXPECT_EQ(motionCalls, 1);  // once, however many phases ask
  // mu is its evidence times the speeds of the two pairs that meet at the
  // phase (MotionEvidenceTest has the exact form): with equal steps, half
  // the speed of the pair leaving it, plus half a speed of the pair behind
  // (at most its fastest), and nothing where the evidence is 0. Neither the
  // pair ahead alone, nor all of it, accounts for it.
  const float* v = field.phase(1);
  const float* w = field.phase(0);
  const float* e = field.evidenceOf(1);
  ASSERT_NE(e, nullptr);
  const double k = phaseStepScale(c)[1], kw = phaseStepScale(c)[0];
  double fastestBehind = 0;
  for (size_t i = 0; i < mu.size(); ++i)
    fastestBehind = std::max(fastestBehind, std::sqrt(double(w[3 * i]) * w[3 * i] + double(w[3 * i + 1]) * w[3 * i + 1] + double(w[3 * i + 2]) * w[3 * i + 2]));
  std::size_t moving = 0, behindAdds = 0, notAheadAlone = 0;
  for (size_t i = 0; i < mu.size(); i += 97) {
    const double ahead = std::sqrt(v[3 * i] * v[3 * i] + v[3 * i + 1] * v[3 * i + 1] + v[3 * i + 2] * v[3 * i + 2]);
    ASSERT_GE(mu[i], 0.5 * k * e[i] * ahead - 1e-5);
    ASSERT_LE(mu[i], e[i] * (0.5 * k * ahead + 0.5 * kw * fastestBehind) + 1e-5);
    if (e[i] == 0) {
      ASSERT_EQ(mu[i], 0.0f);
    }
    moving += mu[i] > 0;
    behindAdds += mu[i] > 0.5 * k * e[i] * ahead + 1e-3;
    notAheadAlone += std::abs(mu[i] - k * e[i] * ahead) > 1e-3;
  }
  EXPECT_GT(behindAdds, 0u);
  EXPECT_GT(notAheadAlone, 0u);
  EXPECT_GT(moving, 0u);
  EXPECT_EQ(a.get(Attribute::mu, 1), muVolume);  // cached, not recomputed
  // ev is the field's evidence itself, already in [0, 1]: normalised() leaves it as it is.
  const auto evVolume = a.get(Attribute::ev, 1);
  ASSERT_EQ(evVolume->size(), mu.size());
  std::size_t partial = 0;
  for (size_t i = 0; i < mu.size(); ++i) {
    ASSERT_EQ((*evVolume)[i], e[i]);
    partial += e[i] > 0 && e[i] < 1;
  }
  EXPECT_GT(partial, 0u);
  EXPECT_DOUBLE_EQ(a.studyScale(Attribute::ev), 1.0);
  EXPECT_EQ(a.normalised(Attribute::ev, 1), *evVolume);
  EXPECT_EQ(motionCalls, 1);
  // A field that carries no evidence counts every voxel fully, as mu does.
  MotionField4D bare = field;
  bare.evidence.clear();
  Attributes b(c, [&]() -> const MotionField4D& { return bare; });
  for (float x : *b.get(Attribute::ev, 2)) ASSERT_EQ(x, 1.0f);
}

// The cache stays within its budget: the least recently used volumes go,
// come back equal when asked again, and a volume handed out stays valid.
TEST(Attributes, CacheStaysWithinItsBudget) {
  Cine4D c = smallStudy(6);
  const std::size_t volume = c.geometry().voxelsPerPhase() * sizeof(float);
  Attributes a(c, nullptr, 2 * volume);
  Attributes unbounded(c, nullptr, std::size_t(1) << 40);
  const auto first = a.get(Attribute::gI, 0);  // I of phase 0 is computed for it
  const std::vector<float> firstCopy = *first;
  for (std::size_t t = 1; t < 6; ++t) {
    (void)a.get(Attribute::I, t);
    ASSERT_LE(a.cachedBytes(), 2 * volume);
  }
  EXPECT_EQ(a.cachedCount(), 2u);
  EXPECT_TRUE(a.isCached(Attribute::I, 5));
  EXPECT_TRUE(a.isCached(Attribute::I, 4));
  EXPECT_FALSE(a.isCached(Attribute::gI, 0));
  EXPECT_EQ(*first, firstCopy);                              // still valid after it was let go
  EXPECT_EQ(*a.get(Attribute::gI, 0), *unbounded.get(Attribute::gI, 0));  // computed again, the same
  EXPECT_EQ(a.studyScale(Attribute::gI), unbounded.studyScale(Attribute::gI));
  EXPECT_LE(a.cachedBytes(), 2 * volume);
}

// mu's study scale (the divisor of its normalised form) is the 99th
// percentile of its moving voxels' values over every phase, read here from
// the whole volumes get() makes; the scale is found without keeping them.
TEST(Attributes, MotionScaleIsThePercentileOfTheWholeVolumes) {
  Cine4D c = smallStudy(4);
  const MotionField4D field = estimateMotion(c, FlowParams{}).field;
  Attributes a(c, [&]() -> const MotionField4D& { return field; });
  const double scale = a.studyScale(Attribute::mu);
  EXPECT_EQ(a.cachedCount(), 0u);
  std::vector<float> sample;
  for (std::size_t t = 0; t < 4; ++t) {
    const auto mu = a.get(Attribute::mu, t);
    for (std::size_t i = 0; i < mu->size(); i += 7)
      if ((*mu)[i] > 0) sample.push_back((*mu)[i]);
  }
  ASSERT_GT(sample.size(), 100u);
  std::sort(sample.begin(), sample.end());
  EXPECT_EQ(scale, double(sample[std::size_t(0.99 * double(sample.size() - 1))]));
  const auto n = a.normalised(Attribute::mu, 2);
  const auto mu2 = a.get(Attribute::mu, 2);
  for (std::size_t i = 0; i < n.size(); i += 13) ASSERT_NEAR(n[i], std::min(1.0, (*mu2)[i] / scale), 1e-6);
}

TEST(Attributes, GradientIsInPhysicalUnits) {
  CineGeometry g;
  g.size = {16, 12, 5, 2};
  g.spacingMm = {0.5, 2.0, 8.0};
  // I = the voxel index along one axis at a time: |grad I| = 1 / (the
  // normalisation's range * that axis's spacing) per mm, each axis by its own spacing.
  for (int axis = 0; axis < 3; ++axis) {
    SCOPED_TRACE(axis);
    Cine4D c(g);
    for (size_t t = 0; t < 2; ++t)
      for (size_t z = 0; z < 5; ++z)
        for (size_t y = 0; y < 12; ++y)
          for (size_t x = 0; x < 16; ++x) c.phase(t)[(z * 12 + y) * 16 + x] = float(axis == 0 ? x : axis == 1 ? y : z);
    Attributes a(c, nullptr);
    const auto gIVolume = a.get(Attribute::gI, 0);
    const auto& gI = *gIVolume;
    const double range = a.intensityHigh() - a.intensityLow();  // percentiles of the indices
    EXPECT_NEAR(gI[(2 * 12 + 6) * 16 + 8], 1.0 / range / g.spacingMm[size_t(axis)], 1e-5);
    EXPECT_THROW(a.get(Attribute::mu, 0), std::logic_error);
  }
}

// A motion field that does not fit the study (another phase count, or
// values missing) is refused with a sentence that gives both sizes, before
// any voxel of it is read.
TEST(Attributes, AFieldThatDoesNotFitTheStudyIsRefused) {
  Cine4D c = smallStudy(4);
  CineGeometry other = c.geometry();
  other.size[3] = 5;
  const MotionField4D longer(other);
  Attributes a(c, [&]() -> const MotionField4D& { return longer; });
  try {
    (void)a.get(Attribute::mu, 0);
    FAIL() << "a field of 5 phases was used for a study of 4";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("5 phases"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("4 phases ("), std::string::npos) << e.what();
  }
  MotionField4D shortOfEvidence(c.geometry());
  shortOfEvidence.evidence.assign(10, 1.0f);
  int asked = 0;
  Attributes b(c, [&]() -> const MotionField4D& { return ++asked, shortOfEvidence; });
  EXPECT_THROW((void)b.get(Attribute::ev, 1), std::invalid_argument);
  EXPECT_THROW((void)b.get(Attribute::mu, 2), std::invalid_argument);
  EXPECT_EQ(asked, 1);  // refused again without asking for the field again
}

TEST(MotionCache, SecondRequestComesFromTheCacheAndHoldsNoIdentity) {
  test::ScratchDir dir;
  MotionCache cache(dir.path);
  Cine4D c = smallStudy();
  c.seriesInstanceUid = "1.2.3.4.5.6.7";
  bool hit = true;
  const auto first = cachedMotion(c, FlowParams{}, Progress::none(), &hit, cache);
  EXPECT_FALSE(hit);
  const auto second = cachedMotion(c, FlowParams{}, Progress::none(), &hit, cache);
  EXPECT_TRUE(hit);
  EXPECT_EQ(first.field.data, second.field.data);
  // The evidence behind mu travels with the field.
  ASSERT_FALSE(first.field.evidence.empty());
  EXPECT_EQ(first.field.evidence, second.field.evidence);
  // Other parameters are another entry.
  FlowParams other;
  other.levels = 3;
  (void)cachedMotion(c, other, Progress::none(), &hit, cache);
  EXPECT_FALSE(hit);
  // Nothing in the cache names the series.
  for (const auto& e : fs::recursive_directory_iterator(dir.path)) {
    EXPECT_EQ(e.path().string().find("1.2.3.4.5.6.7"), std::string::npos);
    if (e.path().extension() == ".json") {
      std::ifstream in(e.path());
      std::string text((std::istreambuf_iterator<char>(in)), {});
      EXPECT_EQ(text.find("1.2.3.4.5.6.7"), std::string::npos);
    }
  }
  // Other pixels under the same UID (an edited or re-exported series) are another entry.
  Cine4D edited = c;
  edited.phase(3)[1234] += 1.0f;
  (void)cachedMotion(edited, FlowParams{}, Progress::none(), &hit, cache);
  EXPECT_FALSE(hit) << "stale motion for changed pixels";
  (void)cachedMotion(c, FlowParams{}, Progress::none(), &hit, cache);
  EXPECT_TRUE(hit);
  // A damaged entry is recomputed, never trusted.
  std::ofstream(cache.entry(c, FlowParams{}) / "field.f32", std::ios::trunc) << "junk";
  (void)cachedMotion(c, FlowParams{}, Progress::none(), &hit, cache);
  EXPECT_FALSE(hit);
  // So is one with bytes to spare.
  (void)cachedMotion(c, FlowParams{}, Progress::none(), &hit, cache);
  std::ofstream(cache.entry(c, FlowParams{}) / "field.f32", std::ios::app | std::ios::binary) << "more";
  (void)cachedMotion(c, FlowParams{}, Progress::none(), &hit, cache);
  EXPECT_FALSE(hit);
  // So is one with a byte changed in place (the same size: only the checksum can tell).
  (void)cachedMotion(c, FlowParams{}, Progress::none(), &hit, cache);
  {
    std::fstream f(cache.entry(c, FlowParams{}) / "field.f32", std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(4 * 1000 + 1);
    const char b = char(f.get());
    f.seekp(4 * 1000 + 1);
    f.put(char(b ^ 0x10));
  }
  (void)cachedMotion(c, FlowParams{}, Progress::none(), &hit, cache);
  EXPECT_FALSE(hit) << "a damaged field was trusted";
  // So is an entry whose evidence was cut short.
  std::ofstream(cache.entry(c, FlowParams{}) / "evidence.f32", std::ios::trunc) << "junk";
  (void)cachedMotion(c, FlowParams{}, Progress::none(), &hit, cache);
  EXPECT_FALSE(hit);
}

// The cache holds at most its limit: the least recently used entry goes
// first, an entry just read counts as used, and the entry just stored stays.
TEST(MotionCache, StaysWithinItsLimitDroppingTheLeastRecentlyUsed) {
  test::ScratchDir dir;
  Cine4D a = smallStudy(), b = smallStudy(), c = smallStudy();
  b.phase(1)[100] += 1.0f, c.phase(2)[200] += 1.0f;  // three studies, three entries
  std::uint64_t one = 0;
  {
    MotionCache unbounded(dir.path / "measure", std::uint64_t(1) << 40);
    (void)cachedMotion(a, FlowParams{}, Progress::none(), nullptr, unbounded);
    for (const auto& f : fs::recursive_directory_iterator(dir.path / "measure")) one += f.is_regular_file() ? f.file_size() : 0;
  }
  ASSERT_GT(one, 0u);
  MotionCache cache(dir.path / "cache", 2 * one + one / 2);  // room for two entries
  bool hit = false;
  (void)cachedMotion(a, FlowParams{}, Progress::none(), &hit, cache);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  (void)cachedMotion(b, FlowParams{}, Progress::none(), &hit, cache);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  (void)cachedMotion(a, FlowParams{}, Progress::none(), &hit, cache);  // a read: a is now the more recent
  EXPECT_TRUE(hit);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  (void)cachedMotion(c, FlowParams{}, Progress::none(), &hit, cache);  // past the limit: b goes
  EXPECT_FALSE(fs::exists(cache.entry(b, FlowParams{}))) << "the least recently used entry was kept";
  EXPECT_TRUE(fs::exists(cache.entry(a, FlowParams{})));
  EXPECT_TRUE(fs::exists(cache.entry(c, FlowParams{})));
  std::uint64_t total = 0;
  for (const auto& f : fs::recursive_directory_iterator(dir.path / "cache")) total += f.is_regular_file() ? f.file_size() : 0;
  EXPECT_LE(total, 2 * one + one / 2);
  // An entry larger than the whole limit is still kept once stored (it is in use).
  MotionCache tiny(dir.path / "tiny", 1);
  (void)cachedMotion(a, FlowParams{}, Progress::none(), &hit, tiny);
  EXPECT_TRUE(fs::exists(tiny.entry(a, FlowParams{})));
  (void)cachedMotion(b, FlowParams{}, Progress::none(), &hit, tiny);
  EXPECT_FALSE(fs::exists(tiny.entry(a, FlowParams{})));
  EXPECT_TRUE(fs::exists(tiny.entry(b, FlowParams{})));
}

// A part of the work reports within its share of the whole and is
// cancelled with it.
TEST(Progress, APartReportsWithinItsShareAndStopsWithTheWhole) {
  std::vector<double> seen;
  Progress whole([&](double f, const std::string&) { seen.push_back(f); });
  Progress part(whole, 0.84, 0.96);
  part.report(0, "start");
  part.report(0.5, "half");
  part.report(1, "end");
  ASSERT_EQ(seen.size(), 3u);
  EXPECT_DOUBLE_EQ(seen[0], 0.84);
  EXPECT_DOUBLE_EQ(seen[1], 0.90);
  EXPECT_DOUBLE_EQ(seen[2], 0.96);
  EXPECT_FALSE(part.cancelled());
  whole.cancel();
  EXPECT_TRUE(part.cancelled());
  EXPECT_THROW(part.checkCancelled(), Cancelled);
}

TEST(MotionTask, ReportsProgressAndCanBeCancelled) {
  test::ScratchDir dir;
  Cine4D c = smallStudy(8);
  c.seriesInstanceUid = "task-test";
  {
    // The flow the task runs reports as it goes: rising fractions between
    // 0 and 1, each with a sentence of what runs.
    std::vector<std::pair<double, std::string>> seen;
    Progress p([&](double f, const std::string& what) { seen.emplace_back(f, what); });
    (void)flow::estimateMotion(c, FlowParams{}, p);
    std::set<double> inside;
    for (std::size_t i = 0; i < seen.size(); ++i) {
      if (i) {
        EXPECT_GE(seen[i].first, seen[i - 1].first) << seen[i].second;
      }
      EXPECT_FALSE(seen[i].second.empty());
      if (seen[i].first > 0 && seen[i].first < 1) inside.insert(seen[i].first);
    }
    EXPECT_GE(inside.size(), 7u) << "one report or more per phase pair of 8";
  }
  {
    MotionTask task(c, FlowParams{}, MotionCache(dir.path));
    auto r = task.result();
    EXPECT_EQ(r->field.geometry.size[3], 8u);
    EXPECT_DOUBLE_EQ(task.fraction(), 1.0);
  }
  // The result came before its cache entry was written (in the background); once written, the entry is whole.
  MotionCache::waitForPendingWrites();
  {
    MotionTask again(c, FlowParams{}, MotionCache(dir.path));
    (void)again.result();
    EXPECT_TRUE(again.fromCache());
  }
  Cine4D d = smallStudy(8);
  d.seriesInstanceUid = "task-cancel";
  MotionTask task(d, FlowParams{}, MotionCache(dir.path));
  task.cancel();
  EXPECT_THROW(task.result(), Cancelled);
  EXPECT_FALSE(fs::exists(MotionCache(dir.path).entry(d, FlowParams{})));
}
