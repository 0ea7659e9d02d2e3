// `motiontf anonymise` on a copy of a real series that carries an injected
// name, ID, birth date and more (in plain attributes, a sequence and a
// private tag): none of those strings is left in any output byte, dciodvfy
// finds no error the input did not have, the study loads with the same
// geometry and voxels, UIDs stay consistent across the study, and two runs
// agree only when they share a mapping file.
#include "CineLoader.h"
#include "TestData.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dcdeftag.h>
#include <dcmtk/dcmdata/dcfilefo.h>
#include <dcmtk/dcmdata/dcitem.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>

using namespace motiontf;
using namespace motiontf::test;
namespace fs = std::filesystem;

namespace {

const char* const kIdentity[] = {"DOE^JANE^Q", "DOE", "JANE", "MRN-4711-0815", "19610223", "St Elsewhere", "HOUSE^GREGORY", "SCD0000301"};

std::string value(DcmItem& item, const DcmTagKey& tag) {
  OFString v;
  return item.findAndGetOFStringArray(tag, v).good() ? std::string(v.c_str()) : std::string();
}

// The real series with identity put back in, the way a scanner writes it.
void injectIdentity(const fs::path& in, const fs::path& out) {
  fs::create_directories(out);
  for (const auto& e : fs::directory_iterator(in)) {
    DcmFileFormat ff;
    ASSERT_TRUE(ff.loadFile(e.path().c_str()).good()) << e.path();
    DcmDataset& ds = *ff.getDataset();
    ds.putAndInsertOFStringArray(DCM_PatientName, "DOE^JANE^Q");
    ds.putAndInsertOFStringArray(DCM_PatientID, "MRN-4711-0815");
    ds.putAndInsertOFStringArray(DCM_PatientBirthDate, "19610223");
    ds.putAndInsertOFStringArray(DCM_InstitutionName, "St Elsewhere General");
    ds.putAndInsertOFStringArray(DCM_ReferringPhysicianName, "HOUSE^GREGORY");
    DcmItem* other = nullptr;
    ds.findOrCreateSequenceItem(DCM_OtherPatientIDsSequence, other, -2);
    ASSERT_NE(other, nullptr);
    other->putAndInsertOFStringArray(DCM_PatientID, "MRN-4711-0815");
    ds.putAndInsertOFStringArray(DcmTag(0x0029, 0x0010, EVR_LO), "ACME SCANNER");
    ds.putAndInsertOFStringArray(DcmTag(0x0029, 0x1001, EVR_LO), "DOE^JANE^Q 19610223");
    ASSERT_TRUE(ff.saveFile((out / e.path().filename()).c_str(), ds.getOriginalXfer()).good());
  }
}

std::string bytesOf(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::vector<fs::path> filesBelow(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

// Instance number -> (file, its UIDs), over a folder.
struct Instance {
  fs::path file;
  std::string study, series, sop, frameOfReference;
};
std::map<int, Instance> instances(const fs::path& dir) {
  std::map<int, Instance> m;
  for (const auto& f : filesBelow(dir)) {
    DcmFileFormat ff;
    if (ff.loadFile(f.c_str()).bad()) continue;
    DcmDataset& ds = *ff.getDataset();
    m[std::stoi(value(ds, DCM_InstanceNumber))] = {f, value(ds, DCM_StudyInstanceUID), value(ds, DCM_SeriesInstanceUID),
                                                   value(ds, DCM_SOPInstanceUID), value(ds, DCM_FrameOfReferenceUID)};
  }
  return m;
}

// dciodvfy's errors about a file, without the values they quote.
std::set<std::string> errors(const fs::path& file) {
  auto [rc, out] = runCommand("dciodvfy " + shellQuote(file.string()) + " 2>&1");
  // It ran and read the file: it always names the IOD it checked against.
  if (rc == 127 || out.find("MR") == std::string::npos) throw std::runtime_error("dciodvfy did not check " + file.string() + ": " + out);
  std::set<std::string> e;
  std::istringstream lines(out);
  for (std::string line; std::getline(lines, line);)
    if (line.rfind("Error", 0) == 0) e.insert(std::regex_replace(line, std::regex(R"(<[^>]*>|\[[^\]]*\]|"[^"]*")"), "_"));
  return e;
}

std::pair<int, std::string> anonymise(const fs::path& in, const fs::path& out, const std::string& extra = "") {
  return runCommand(shellQuote(MOTIONTF_BINARY) + " anonymise " + shellQuote(in.string()) + " --out " + shellQuote(out.string()) + extra + " 2>&1");
}

} // namespace

TEST(Anonymise, NoIdentityLeftAndTheStudyStillLoadsTheSame) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000301"));
  ScratchDir dir;
  const fs::path in = dir.path / "identified", out = dir.path / "anonymised";
  injectIdentity(sunnybrook("SCD0000301"), in);
  // The trap is set: the strings are in the input's bytes.
  const std::string sample = bytesOf(in / "1.dcm");
  for (const char* s : kIdentity) {
    if (std::string(s) == "SCD0000301") continue;  // replaced by the injected name and ID
    ASSERT_NE(sample.find(s), std::string::npos) << s;
  }

  auto [rc, msg] = anonymise(in, out);
  ASSERT_EQ(rc, 0) << msg;
  for (const char* s : kIdentity) EXPECT_EQ(msg.find(s), std::string::npos) << s;
  const auto files = filesBelow(out);
  ASSERT_EQ(files.size(), 200u);
  for (const auto& f : files) {
    const std::string bytes = bytesOf(f);
    for (const char* s : kIdentity) EXPECT_EQ(bytes.find(s), std::string::npos) << s << " in " << f;
    for (const auto& p : f.lexically_relative(out)) EXPECT_EQ(p.string().find("SCD"), std::string::npos) << f;
  }

  // Same geometry, same voxels.
  const Cine4D a = dicom::loadCineFromPath(in), b = dicom::loadCineFromPath(out);
  EXPECT_EQ(a.geometry().size, b.geometry().size);
  EXPECT_EQ(a.geometry().spacingMm, b.geometry().spacingMm);
  EXPECT_EQ(a.geometry().originMm, b.geometry().originMm);
  EXPECT_EQ(a.geometry().direction, b.geometry().direction);
  const std::size_t n = a.geometry().voxelsPerPhase() * a.geometry().size[3];
  ASSERT_EQ(n, b.geometry().voxelsPerPhase() * b.geometry().size[3]);
  EXPECT_EQ(std::memcmp(a.voxels(), b.voxels(), n * sizeof(float)), 0);

  // And as `motiontf info --load` reports them.
  auto [rcA, jsonA] = runCommand(shellQuote(MOTIONTF_BINARY) + " info --json --load " + shellQuote(in.string()));
  auto [rcB, jsonB] = runCommand(shellQuote(MOTIONTF_BINARY) + " info --json --load " + shellQuote(out.string()));
  ASSERT_EQ(rcA, 0) << jsonA;
  ASSERT_EQ(rcB, 0) << jsonB;
  const auto la = nlohmann::json::parse(jsonA).at("loaded"), lb = nlohmann::json::parse(jsonB).at("loaded");
  for (const char* k : {"size", "spacingMm", "originMm", "direction", "triggerTimesMs", "rrIntervalMs", "intensityRange"}) EXPECT_EQ(la.at(k), lb.at(k)) << k;

  // UIDs: all new, one study, one series and as many frames of reference as before.
  const auto before = instances(in), after = instances(out);
  ASSERT_EQ(before.size(), after.size());
  std::set<std::string> studies, series, sops, frames, framesBefore;
  for (const auto& [k, i] : after) {
    const Instance& o = before.at(k);
    EXPECT_NE(i.study, o.study);
    EXPECT_NE(i.sop, o.sop);
    EXPECT_NE(i.frameOfReference, o.frameOfReference);
    EXPECT_EQ(i.sop.rfind("2.25.", 0), 0u) << i.sop;
    studies.insert(i.study), series.insert(i.series), sops.insert(i.sop), frames.insert(i.frameOfReference);
    framesBefore.insert(o.frameOfReference);
  }
  EXPECT_EQ(studies.size(), 1u);
  EXPECT_EQ(series.size(), 1u);
  EXPECT_EQ(sops.size(), after.size());
  EXPECT_EQ(frames.size(), framesBefore.size());

  // Recorded as de-identified.
  DcmFileFormat ff;
  ASSERT_TRUE(ff.loadFile(after.begin()->second.file.c_str()).good());
  EXPECT_EQ(value(*ff.getDataset(), DCM_PatientIdentityRemoved), "YES");
  EXPECT_NE(value(*ff.getDataset(), DCM_DeidentificationMethod).find("PS3.15"), std::string::npos);
  EXPECT_EQ(value(*ff.getDataset(), DCM_PatientName).rfind("ANON-", 0), 0u);

  // `info` says which copy still carries identity, in one sentence that names none of it.
  auto [rcIn, infoIn] = runCommand(shellQuote(MOTIONTF_BINARY) + " info " + shellQuote(in.string()) + " 2>&1");
  auto [rcOut, infoOut] = runCommand(shellQuote(MOTIONTF_BINARY) + " info " + shellQuote(out.string()) + " 2>&1");
  ASSERT_EQ(rcIn, 0) << infoIn;
  ASSERT_EQ(rcOut, 0) << infoOut;
  EXPECT_NE(infoIn.find("still carries a patient name or ID"), std::string::npos) << infoIn;
  EXPECT_EQ(infoOut.find("still carries"), std::string::npos) << infoOut;
  for (const char* s : kIdentity) EXPECT_EQ(infoIn.find(s), std::string::npos) << s;

  // dciodvfy (a peer): no error that the input did not have, on a few instances.
  for (int k : {1, 57, 200}) {
    const auto e0 = errors(before.at(k).file), e1 = errors(after.at(k).file);
    for (const auto& e : e1) EXPECT_TRUE(e0.count(e)) << "new dciodvfy error on instance " << k << ": " << e;
  }
}

TEST(Anonymise, RunsAgreeOnlyWhenTheyShareAMappingFile) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000301"));
  ScratchDir dir;
  const fs::path mapping = dir.path / "mapping.json";
  auto run = [&](const std::string& name, const std::string& extra) {
    auto [rc, out] = anonymise(sunnybrook("SCD0000301"), dir.path / name, extra);
    EXPECT_EQ(rc, 0) << out;
    return instances(dir.path / name);
  };
  const auto a = run("a", ""), b = run("b", "");
  const auto c = run("c", " --mapping " + shellQuote(mapping.string())), d = run("d", " --mapping " + shellQuote(mapping.string()));
  ASSERT_EQ(a.size(), 200u);
  ASSERT_EQ(c.size(), 200u);
  ASSERT_EQ(d.size(), 200u);
  EXPECT_NE(a.begin()->second.study, b.begin()->second.study);
  for (const auto& [k, i] : c) {
    EXPECT_EQ(i.study, d.at(k).study);
    EXPECT_EQ(i.sop, d.at(k).sop);
    EXPECT_EQ(i.frameOfReference, d.at(k).frameOfReference);
  }
  // Folders of the same run agree with themselves too (same names).
  EXPECT_EQ(c.begin()->second.file.lexically_relative(dir.path / "c"), d.begin()->second.file.lexically_relative(dir.path / "d"));
}

// The mapping file keeps each patient's pseudonym under a keyed hash of the
// ID: runs that share it agree on the pseudonym, and no name, ID or birth
// date is in it. A mapping that holds IDs themselves (without a key) keeps
// its pseudonyms and is written back keyed.
TEST(Anonymise, TheMappingFileHoldsNoIdentityYetKeepsThePseudonym) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000301"));
  ScratchDir dir;
  injectIdentity(sunnybrook("SCD0000301"), dir.path / "in");
  auto pseudonymOf = [](const fs::path& folder) {
    std::set<std::string> ids;
    for (const auto& [k, i] : instances(folder)) {
      DcmFileFormat ff;
      EXPECT_TRUE(ff.loadFile(i.file.c_str()).good());
      ids.insert(value(*ff.getDataset(), DCM_PatientID));
    }
    EXPECT_EQ(ids.size(), 1u);
    return ids.empty() ? std::string() : *ids.begin();
  };
  const fs::path mapping = dir.path / "mapping.json";
  for (const char* out : {"a", "b"}) {
    auto [rc, text] = anonymise(dir.path / "in", dir.path / out, " --mapping " + shellQuote(mapping.string()));
    ASSERT_EQ(rc, 0) << text;
  }
  const std::string alias = pseudonymOf(dir.path / "a");
  EXPECT_EQ(alias.rfind("ANON-", 0), 0u) << alias;
  EXPECT_EQ(pseudonymOf(dir.path / "b"), alias);
  const std::string written = bytesOf(mapping);
  EXPECT_NE(written.find(alias), std::string::npos);
  for (const char* id : kIdentity) EXPECT_EQ(written.find(id), std::string::npos) << "the mapping file holds " << id;

  const fs::path legacy = dir.path / "legacy.json";
  std::ofstream(legacy) << R"({"uids": {}, "patients": {"MRN-4711-0815": "ANON-0badc0de"}})";
  auto [rc, text] = anonymise(dir.path / "in", dir.path / "c", " --mapping " + shellQuote(legacy.string()));
  ASSERT_EQ(rc, 0) << text;
  EXPECT_EQ(pseudonymOf(dir.path / "c"), "ANON-0badc0de");
  const std::string rewritten = bytesOf(legacy);
  EXPECT_NE(rewritten.find("ANON-0badc0de"), std::string::npos);
  EXPECT_EQ(rewritten.find("MRN-4711-0815"), std::string::npos) << rewritten.substr(0, 400);
}

TEST(Anonymise, AFolderWithoutDicomIsOneSentence) {
  ScratchDir dir;
  std::ofstream(dir.path / "notes.txt") << "not DICOM\n";
  auto [rc, out] = anonymise(dir.path, dir.path / "out");
  EXPECT_EQ(rc, 2);
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
  EXPECT_FALSE(fs::exists(dir.path / "out"));
}
