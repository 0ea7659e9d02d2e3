// The real Sunnybrook cine stacks: counts and geometry confirmed by dcmdump
// (a peer no one here wrote), and the traps listed in their SOURCE.md.
#include "CineLoader.h"
#include "TestData.h"

#include <gtest/gtest.h>
#include <itkImage.h>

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
