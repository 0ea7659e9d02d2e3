// The real Sunnybrook cine stacks: counts and geometry confirmed by dcmdump
// (a peer no one here wrote), and the traps listed in their SOURCE.md.
#include "CineLoader.h"
#include "SeriesReport.h"
#include "SyntheticSeries.h"
#include "TestData.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dctk.h>

#include <gtest/gtest.h>
#include <itkImage.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <regex>
#include <set>
#include <sstream>

using namespace motiontf;
using namespace motiontf::dicom;
using namespace motiontf::test;
namespace fs = std::filesystem;

namespace {

struct DumpedImage {
  std::string file;
  std::vector<double> ipp, iop;
  double trigger = NAN;
};

std::vector<double> numbers(const std::string& bracketed) {
  std::vector<double> v;
  std::stringstream ss(bracketed);
  std::string tok;
  while (std::getline(ss, tok, '\\')) v.push_back(std::stod(tok));
  return v;
}

// What dcmdump prints of IPP, IOP and Trigger Time for every file.
std::vector<DumpedImage> dumpSeries(const fs::path& dir) {
  std::string cmd = std::string(MOTIONTF_DCMDUMP) + " -q +F +P 0020,0032 +P 0020,0037 +P 0018,1060 " + shellQuote(dir.string()) + "/*.dcm";
  auto [rc, out] = runCommand(cmd);
  EXPECT_EQ(rc, 0);
  std::vector<DumpedImage> v;
  std::regex value(R"(^\((\w{4}),(\w{4})\) \w\w \[([^\]]*)\])");
  std::istringstream in(out);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("# dcmdump", 0) == 0) {
      v.push_back({line.substr(line.find(": ") + 2), {}, {}, NAN});
      continue;
    }
    std::smatch m;
    if (v.empty() || !std::regex_search(line, m, value)) continue;
    std::string tag = m[1].str() + "," + m[2].str();
    if (tag == "0020,0032") v.back().ipp = numbers(m[3]);
    if (tag == "0020,0037") v.back().iop = numbers(m[3]);
    if (tag == "0018,1060") v.back().trigger = std::stod(m[3]);
  }
  return v;
}

struct Expected {
  std::string id;
  size_t positions, phases;
  double pixelMm, sliceMm;
  float maxValue;
};

class RealSeries : public ::testing::TestWithParam<Expected> {};

} // namespace

TEST_P(RealSeries, CountsAndGeometryMatchDcmdump) {
  const auto& E = GetParam();
  const fs::path dir = sunnybrook(E.id);
  MOTIONTF_REQUIRE_PATH(dir);
  ASSERT_TRUE(fs::exists(MOTIONTF_DCMDUMP)) << "dcmdump (Debian package dcmtk) is needed";

  // Independent count from dcmdump's text: positions along the IOP normal.
  auto dumped = dumpSeries(dir);
  ASSERT_EQ(dumped.size(), E.positions * E.phases);
  const auto& o = dumped[0].iop;
  const double n[3] = {o[1] * o[5] - o[2] * o[4], o[2] * o[3] - o[0] * o[5], o[0] * o[4] - o[1] * o[3]};
  std::map<long, std::vector<double>> triggersAt;  // key: position in 0.1 mm
  for (const auto& d : dumped) triggersAt[std::lround((d.ipp[0] * n[0] + d.ipp[1] * n[1] + d.ipp[2] * n[2]) * 10)].push_back(d.trigger);
  ASSERT_EQ(triggersAt.size(), E.positions);
  for (auto& [k, t] : triggersAt) {
    EXPECT_EQ(t.size(), E.phases);
    std::sort(t.begin(), t.end());
  }

  auto scan = scanPath(dir);
  ASSERT_EQ(scan.series.size(), 1u);
  EXPECT_TRUE(scan.problems.empty());
  const auto& L = scan.series[0].layout;
  ASSERT_TRUE(L.usable) << L.problem;
  EXPECT_EQ(size_t(L.slicePositions), E.positions);
  EXPECT_EQ(size_t(L.phases), E.phases);
  EXPECT_NEAR(L.sliceSpacingMm, E.sliceMm, 1e-3);  // IPP along the normal, not Slice Location
  EXPECT_NEAR(L.pixelSpacingMm[0], E.pixelMm, 1e-6);

  Cine4D cine = loadCine(scan.series[0]);
  const auto& g = cine.geometry();
  EXPECT_EQ(g.size[0], 256u);
  EXPECT_EQ(g.size[1], 256u);
  EXPECT_EQ(g.size[2], E.positions);
  EXPECT_EQ(g.size[3], E.phases);
  // Per-slice trigger ranks, as dcmdump lists them, ascending along the normal.
  size_t z = 0;
  for (const auto& [k, t] : triggersAt) {
    for (size_t p = 0; p < E.phases; ++p) EXPECT_NEAR(cine.triggerTimesPerSliceMs[z][p], t[p], 1e-6) << "slice " << z << " phase " << p;
    ++z;
  }
  // Origin: the IPP of the lowest position along the normal.
  double lowest = 1e300;
  std::vector<double> originIpp;
  for (const auto& d : dumped) {
    double a = d.ipp[0] * n[0] + d.ipp[1] * n[1] + d.ipp[2] * n[2];
    if (a < lowest - 1e-6) lowest = a, originIpp = d.ipp;
  }
  for (int d = 0; d < 3; ++d) EXPECT_NEAR(g.originMm[size_t(d)], originIpp[size_t(d)], 1e-4);
  // Pixel range from SOURCE.md (signed storage, no negative values).
  float lo = 1e30f, hi = -1e30f;
  for (size_t i = 0; i < g.voxelsPerPhase() * g.size[3]; ++i) lo = std::min(lo, cine.voxels()[i]), hi = std::max(hi, cine.voxels()[i]);
  EXPECT_EQ(lo, 0.0f);
  EXPECT_EQ(hi, E.maxValue);
  // The study label is a pseudonym: not the patient name/ID the files carry.
  EXPECT_EQ(cine.studyLabel.find(E.id), std::string::npos);
  EXPECT_EQ(cine.studyLabel.rfind("ST-", 0), 0u);
}

INSTANTIATE_TEST_SUITE_P(Sunnybrook, RealSeries,
                         ::testing::Values(Expected{"SCD0000101", 12, 20, 1.367188, 10.0, 1182.f},
                                           Expected{"SCD0000301", 10, 20, 1.2891, 8.0, 852.f}),
                         [](const auto& info) { return info.param.id; });

TEST(RealSeriesTraps, BothPatientsInOneFolderAreTwoSeries) {
  const fs::path dir = sunnybrook("SCD0000101").parent_path();
  MOTIONTF_REQUIRE_PATH(dir);
  auto scan = scanPath(dir);
  ASSERT_EQ(scan.series.size(), 2u);  // Frame of Reference UID differs per file and must not split them
  for (const auto& s : scan.series) EXPECT_TRUE(s.layout.usable) << s.layout.problem;
  EXPECT_NE(scan.series[0].studyLabel, scan.series[1].studyLabel);
}

// A short-axis stack stored one series per slice, as many scanners write it
// (one breath-hold each): made from SCD0000101 by giving each slice its own
// Series Instance UID and number. It must load as the same 4D image.
namespace {

void expectSameCine(const Cine4D& a, const Cine4D& b) {
  const auto &ga = a.geometry(), &gb = b.geometry();
  ASSERT_EQ(ga.size, gb.size);
  for (int k = 0; k < 3; ++k) {
    EXPECT_DOUBLE_EQ(ga.spacingMm[size_t(k)], gb.spacingMm[size_t(k)]);
    EXPECT_DOUBLE_EQ(ga.originMm[size_t(k)], gb.originMm[size_t(k)]);
  }
  for (int k = 0; k < 9; ++k) EXPECT_DOUBLE_EQ(ga.direction[size_t(k)], gb.direction[size_t(k)]);
  EXPECT_EQ(a.triggerTimesMs, b.triggerTimesMs);
  EXPECT_EQ(a.triggerTimesPerSliceMs, b.triggerTimesPerSliceMs);
  EXPECT_DOUBLE_EQ(a.rrIntervalMs, b.rrIntervalMs);
  const std::size_t n = ga.voxelsPerPhase() * ga.size[3];
  std::size_t differ = 0;
  for (std::size_t i = 0; i < n; ++i) differ += a.voxels()[i] != b.voxels()[i];
  EXPECT_EQ(differ, 0u);
}

} // namespace

TEST(RealSeriesTraps, ASlicePerSeriesIsReadAsOneStack) {
  const fs::path src = sunnybrook("SCD0000101");
  MOTIONTF_REQUIRE_PATH(src);
  ScratchDir tmp;
  const auto copies = copyAsSeriesPerSlice(src, tmp.path, true);
  ASSERT_EQ(copies.size(), 12u);
  const ScanResult original = scanPath(src), scan = scanPath(tmp.path);
  ASSERT_EQ(scan.series.size(), 13u) << scanToText(scan);  // twelve as stored, and the stack
  const SeriesScan* best = scan.bestCine();
  ASSERT_TRUE(best && best->isStack());
  EXPECT_TRUE(best->layout.usable) << best->layout.problem;
  EXPECT_EQ(best->layout.slicePositions, 12);
  EXPECT_EQ(best->layout.phases, 20);
  EXPECT_EQ(best->stackOf.size(), 12u);
  EXPECT_EQ(best->folders.size(), 12u);
  EXPECT_EQ(seriesLabel(*best), "100-111");
  EXPECT_EQ(seriesName(*best), "the stack of series 100-111");
  EXPECT_EQ(scan.find("100-111"), best);
  EXPECT_EQ(scan.find(best->seriesInstanceUid), best);
  for (const auto& s : scan.series) {
    if (&s == best) continue;
    EXPECT_TRUE(best->hasMember(s)) << seriesName(s);
  }
  const std::string text = scanToText(scan);
  EXPECT_NE(text.find("Scanned 240 files, 12 image series, 1 stack of single-slice series"), std::string::npos) << text;
  EXPECT_NE(text.find("100-111"), std::string::npos) << text;

  const Cine4D stack = loadCine(*best), asStored = loadCine(*original.bestCine());
  expectSameCine(stack, asStored);
  EXPECT_EQ(stack.studyLabel, asStored.studyLabel);

  // Two parallel single slices are no stack (as often a view taken again).
  ScratchDir two;
  for (std::size_t k : {0u, 1u})
    for (const auto& f : copies[k]) fs::copy_file(f, two.path / (std::to_string(k) + "-" + f.filename().string()));
  const ScanResult pair = scanPath(two.path);
  EXPECT_EQ(pair.series.size(), 2u);
  for (const auto& s : pair.series) EXPECT_FALSE(s.isStack());
}

TEST(RealSeriesTraps, AStackTakesARepeatedSliceAndLeavesOutWhatDoesNotFit) {
  const fs::path src = sunnybrook("SCD0000101");
  MOTIONTF_REQUIRE_PATH(src);
  const ScanResult original = scanPath(src);
  const Cine4D asStored = loadCine(*original.bestCine());

  // Slice 5 acquired again later (series 200), its pixels one grey level brighter.
  ScratchDir tmp;
  const auto copies = copyAsSeriesPerSlice(src, tmp.path, false);
  ASSERT_EQ(copies.size(), 12u);
  const fs::path again = tmp.path / "again";
  fs::create_directories(again);
  char uid[100];
  const std::string repeatUid = dcmGenerateUniqueIdentifier(uid, SITE_SERIES_UID_ROOT);
  for (const auto& f : copies[5]) {
    const fs::path copy = again / f.filename();
    fs::copy_file(f, copy);
    editDicomFile(copy, [&](DcmDataset& d) {
      char sop[100];
      d.putAndInsertString(DCM_SOPInstanceUID, dcmGenerateUniqueIdentifier(sop, SITE_INSTANCE_UID_ROOT));
      d.putAndInsertString(DCM_SeriesInstanceUID, repeatUid.c_str());
      d.putAndInsertString(DCM_SeriesNumber, "200");
      const Uint16* px = nullptr;
      unsigned long count = 0;
      ASSERT_TRUE(d.findAndGetUint16Array(DCM_PixelData, px, &count).good());
      std::vector<Uint16> brighter(px, px + count);
      for (auto& v : brighter) v = Uint16(v + 1);
      d.putAndInsertUint16Array(DCM_PixelData, brighter.data(), count);
    });
  }
  {
    const ScanResult scan = scanPath(tmp.path);
    const SeriesScan* best = scan.bestCine();
    ASSERT_TRUE(best && best->isStack() && best->layout.usable) << (best ? best->layout.problem : "no cine");
    EXPECT_EQ(best->stackOf.size(), 12u);
    EXPECT_NE(std::find(best->stackOf.begin(), best->stackOf.end(), repeatUid), best->stackOf.end());
    ASSERT_EQ(best->layout.warnings.size(), 1u);
    EXPECT_EQ(best->layout.warnings[0], "series 105 is at the slice position of series 200, a later acquisition, and was left out.");
    EXPECT_EQ(seriesLabel(*best), "100-104,106-111,200");
    // Exactly one slice differs from the series as stored, by one grey level, in every phase.
    const Cine4D stack = loadCine(*best);
    const auto& g = stack.geometry();
    ASSERT_EQ(g.size, asStored.geometry().size);
    std::set<std::size_t> slices;
    std::size_t differ = 0, byOne = 0;
    for (std::size_t i = 0; i < g.voxelsPerPhase() * g.size[3]; ++i)
      if (stack.voxels()[i] != asStored.voxels()[i]) {
        ++differ;
        byOne += stack.voxels()[i] == asStored.voxels()[i] + 1;
        slices.insert(i / (g.size[0] * g.size[1]) % g.size[2]);
      }
    EXPECT_EQ(slices.size(), 1u);
    EXPECT_EQ(differ, byOne);
    EXPECT_GT(differ, g.size[0] * g.size[1] * g.size[3] / 2);  // most of the slice (the masked background is 0 + 1 too)
  }
  // Without series numbers to tell which take is the later (the same number,
  // or none), the stack is not one.
  for (const auto& f : fs::directory_iterator(again)) editDicomFile(f.path(), [](DcmDataset& d) { d.putAndInsertString(DCM_SeriesNumber, "105"); });
  {
    const ScanResult scan = scanPath(tmp.path);
    const auto stack = std::find_if(scan.series.begin(), scan.series.end(), [](const SeriesScan& s) { return s.isStack(); });
    ASSERT_NE(stack, scan.series.end());
    EXPECT_FALSE(stack->layout.usable);
    EXPECT_NE(stack->layout.problem.find("do not tell which was acquired later"), std::string::npos) << stack->layout.problem;
  }
  for (const auto& f : fs::directory_iterator(again)) editDicomFile(f.path(), [](DcmDataset& d) { d.findAndDeleteElement(DCM_SeriesNumber); });
  {
    const ScanResult scan = scanPath(tmp.path);
    const auto stack = std::find_if(scan.series.begin(), scan.series.end(), [](const SeriesScan& s) { return s.isStack(); });
    ASSERT_NE(stack, scan.series.end());
    EXPECT_FALSE(stack->layout.usable);
    EXPECT_NE(stack->layout.problem.find("are at one slice position, and their series numbers do not tell which was acquired later"), std::string::npos)
        << stack->layout.problem;
    fs::remove_all(again);
  }

  // An end slice tilted by 2 degrees is another plane: the stack leaves it out.
  for (const auto& f : copies[11])
    editDicomFile(f, [](DcmDataset& d) {
      OFString iop;
      d.findAndGetOFStringArray(DCM_ImageOrientationPatient, iop);
      auto v = numbers(iop.c_str());
      const double c = std::cos(2 * M_PI / 180), s = std::sin(2 * M_PI / 180);
      // The column direction turned towards the normal (row x column): the plane tilts about its rows.
      const std::array<double, 3> n{v[1] * v[5] - v[2] * v[4], v[2] * v[3] - v[0] * v[5], v[0] * v[4] - v[1] * v[3]};
      std::array<double, 6> r{};
      for (int k = 0; k < 3; ++k) r[size_t(k)] = v[size_t(k)], r[size_t(k + 3)] = c * v[size_t(k + 3)] + s * n[size_t(k)];
      char text[256];
      std::snprintf(text, sizeof text, "%.6f\\%.6f\\%.6f\\%.6f\\%.6f\\%.6f", r[0], r[1], r[2], r[3], r[4], r[5]);
      d.putAndInsertString(DCM_ImageOrientationPatient, text);
    });
  {
    const ScanResult scan = scanPath(tmp.path);
    const SeriesScan* best = scan.bestCine();
    ASSERT_TRUE(best && best->isStack() && best->layout.usable) << (best ? best->layout.problem : "no cine");
    EXPECT_EQ(best->layout.slicePositions, 11);
    EXPECT_EQ(seriesLabel(*best), "100-110");
  }

  // A slice missing in the middle: the stack is there, said not to be one, and why.
  for (const auto& f : copies[5]) fs::remove(f);
  {
    const ScanResult scan = scanPath(tmp.path);
    const auto stack = std::find_if(scan.series.begin(), scan.series.end(), [](const SeriesScan& s) { return s.isStack(); });
    ASSERT_NE(stack, scan.series.end());
    EXPECT_FALSE(stack->layout.usable);
    EXPECT_NE(stack->layout.problem.find("unevenly spaced"), std::string::npos) << stack->layout.problem;
    const SeriesScan* best = scan.bestCine();
    ASSERT_TRUE(best);
    EXPECT_FALSE(best->isStack());
    const std::string text = scanToText(scan);
    EXPECT_NE(text.find("the stack of series 100-104,106-110 does not make one stack: the slice positions are unevenly spaced"), std::string::npos) << text;
  }
}
