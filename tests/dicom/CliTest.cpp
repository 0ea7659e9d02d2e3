// `motiontf info` as a user runs it: table and JSON on real and synthetic
// series, exit status and one-line messages on bad input, and no patient
// identity anywhere in what it prints.
#include "CineSeriesWriter.h"
#include "SyntheticSeries.h"
#include "TestData.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <fstream>
#include <regex>

#include <sys/stat.h>

using namespace motiontf;
using namespace motiontf::test;
namespace fs = std::filesystem;

namespace {

std::pair<int, std::string> motiontfCli(const std::string& args, const fs::path& cwd = {}) {
  std::string cmd = (cwd.empty() ? "" : "cd " + shellQuote(cwd.string()) + " && ") + shellQuote(MOTIONTF_BINARY) + " " + args + " 2>&1";
  return runCommand(cmd);
}

std::string dumpValue(const fs::path& file, const char* tag) {
  auto [rc, out] = runCommand(std::string(MOTIONTF_DCMDUMP) + " -q +P " + tag + " " + shellQuote(file.string()));
  std::smatch m;
  std::regex re(R"(\[([^\]]*)\])");
  return std::regex_search(out, m, re) ? m[1].str() : std::string();
}

} // namespace

TEST(Cli, InfoJsonOnRealSeriesGivesCountsAndNoIdentity) {
  for (const char* id : {"SCD0000101", "SCD0000301"}) {
    const fs::path dir = sunnybrook(id);
    MOTIONTF_REQUIRE_PATH(dir);
    // Run inside the folder: its name is the patient ID, and must not come from us.
    auto [rc, out] = motiontfCli("info --json --load .", dir);
    ASSERT_EQ(rc, 0) << out;
    auto j = nlohmann::json::parse(out);
    ASSERT_EQ(j["series"].size(), 1u);
    EXPECT_EQ(j["series"][0]["slicePositions"], std::string(id) == "SCD0000101" ? 12 : 10);
    EXPECT_EQ(j["series"][0]["phases"], 20);
    EXPECT_EQ(j["loaded"]["size"]["phases"], 20);
    const std::string name = dumpValue(dir / "1.dcm", "0010,0010");
    const std::string pid = dumpValue(dir / "1.dcm", "0010,0020");
    ASSERT_EQ(name, id);  // the trap: the patient name holds the study code
    EXPECT_EQ(out.find(name), std::string::npos);
    EXPECT_EQ(out.find(pid), std::string::npos);
    auto [rc2, text] = motiontfCli("info --load .", dir);
    ASSERT_EQ(rc2, 0) << text;
    EXPECT_EQ(text.find(name), std::string::npos) << text;
    EXPECT_NE(text.find("yes (selected)"), std::string::npos) << text;
  }
}

TEST(Cli, SyntheticIdentityIsNotPrintedEvenInTheDescription) {
  ScratchDir dir;
  dicom::SeriesWriteOptions opt;
  opt.seriesDescription = "cine for Synthetic";  // repeats the patient's given name
  dicom::writeCineSeries(makeSyntheticCine(), dir.path, opt);
  auto [rc, out] = motiontfCli("info --json " + shellQuote(dir.path.string()));
  ASSERT_EQ(rc, 0) << out;
  auto j = nlohmann::json::parse(out);
  EXPECT_EQ(j["series"][0]["description"], "(withheld)");
  EXPECT_EQ(out.find("Phantom"), std::string::npos);
  EXPECT_EQ(out.find("SYNTHETIC"), std::string::npos);
}

TEST(Cli, NoCineGivesOneLineAndExitStatus2) {
  ScratchDir dir;
  std::ofstream(dir.path / "notes.dcm") << "not dicom";
  auto [rc, out] = motiontfCli("info --load " + shellQuote(dir.path.string()));
  EXPECT_EQ(rc, 2);
  auto last = out.substr(out.rfind("motiontf: "));
  EXPECT_EQ(std::count(last.begin(), last.end(), '\n'), 1) << last;
  EXPECT_NE(last.find("holds no DICOM image series"), std::string::npos) << last;
  auto [rc2, out2] = motiontfCli("info /no/such/folder");
  EXPECT_NE(rc2, 0);
  EXPECT_NE(out2.find("/no/such/folder"), std::string::npos) << out2;
}

// A study too large for the memory a study may take here is refused before a
// byte of its pixels is read, in one sentence that says how much it needs and
// where the limit comes from; within the limit it loads.
TEST(Cli, AStudyTooLargeForThisMachineIsRefusedBeforeLoading) {
  ScratchDir dir;
  dicom::writeCineSeries(makeSyntheticCine(), dir.path);  // 24 x 20 x 5 x 6 floats: 57.6 kB, 461 kB with motion and attributes
  auto [rc, out] = runCommand("MOTIONTF_MEMORY_LIMIT_MB=0.4 " + shellQuote(MOTIONTF_BINARY) + " info --load " + shellQuote(dir.path.string()) + " 2>&1");
  EXPECT_EQ(rc, 2) << out;
  const auto last = out.substr(out.rfind("motiontf: "));
  EXPECT_EQ(std::count(last.begin(), last.end(), '\n'), 1) << last;
  EXPECT_NE(last.find("0.00 GiB a study may take here (set by MOTIONTF_MEMORY_LIMIT_MB)"), std::string::npos) << last;
  EXPECT_NE(last.find("for its 4D image, motion and attributes"), std::string::npos) << last;
  auto [rc2, out2] = runCommand("MOTIONTF_MEMORY_LIMIT_MB=0.5 " + shellQuote(MOTIONTF_BINARY) + " info --load " + shellQuote(dir.path.string()) + " 2>&1");
  EXPECT_EQ(rc2, 0) << out2;
}

TEST(Cli, PhantomWritesSeriesAndTruthThatInfoReads) {
  ScratchDir dir;
  const fs::path scene = dir.path / "small.json";
  std::ofstream(scene) << R"({"grid":{"size":[64,48,4],"spacingMm":[5,5,20],"phases":5},"effects":[{"type":"ricianNoise","snr":25}]})";
  auto [rc, out] = motiontfCli("phantom " + shellQuote(scene.string()) + " --out " + shellQuote((dir.path / "ph").string()));
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("effect passes run: ricianNoise"), std::string::npos) << out;
  EXPECT_TRUE(fs::exists(dir.path / "ph" / "truth" / "labels.mha"));
  EXPECT_TRUE(fs::exists(dir.path / "ph" / "truth" / "displacement_t04.mha"));
  auto [rc2, info] = motiontfCli("info --json " + shellQuote((dir.path / "ph" / "dicom").string()));
  ASSERT_EQ(rc2, 0) << info;
  auto j = nlohmann::json::parse(info);
  EXPECT_EQ(j["series"][0]["slicePositions"], 4);
  EXPECT_EQ(j["series"][0]["phases"], 5);
  // Writing again over it is refused, and a bad scene names the key.
  auto [rc3, again] = motiontfCli("phantom " + shellQuote(scene.string()) + " --out " + shellQuote((dir.path / "ph").string()));
  EXPECT_EQ(rc3, 2);
  EXPECT_NE(again.find("not empty"), std::string::npos) << again;
  EXPECT_EQ(again.find("simulating"), std::string::npos) << "refused only after simulating: " << again;  // before any work
  auto [rc5, nowhere] = motiontfCli("phantom " + shellQuote(scene.string()) + " --out " + shellQuote((dir.path / "no-such" / "ph").string()));
  EXPECT_EQ(rc5, 0) << nowhere;  // missing folders on the way are made
  auto [rc6, unwritable] = motiontfCli("phantom " + shellQuote(scene.string()) + " --out /proc/ph");
  EXPECT_EQ(rc6, 2) << unwritable;
  EXPECT_EQ(unwritable.find("simulating"), std::string::npos) << unwritable;
  std::ofstream(dir.path / "bad.json") << R"({"anatomy":{"leftVentricle":{"ejectionFraction":"high"}}})";
  auto [rc4, bad] = motiontfCli("phantom " + shellQuote((dir.path / "bad.json").string()) + " --out " + shellQuote((dir.path / "x").string()));
  EXPECT_EQ(rc4, 2);
  EXPECT_NE(bad.find("'anatomy.leftVentricle.ejectionFraction' must be a number"), std::string::npos) << bad;
  EXPECT_FALSE(fs::exists(dir.path / "x"));
}

// What is neither a folder nor a regular file (a FIFO would block the read
// for ever, a device never end) is refused in one sentence, as is a folder
// given where a scene file must be.
TEST(Cli, AFifoADeviceOrAFolderForASceneIsRefused) {
  ScratchDir dir;
  const fs::path fifo = dir.path / "fifo";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  for (const std::string& args : {"render " + shellQuote(fifo.string()) + " --size 64 64 --out " + shellQuote((dir.path / "a.png").string()),
                                  "export " + shellQuote(fifo.string()) + " --design fig3a-intensity --out " + shellQuote((dir.path / "a.mp4").string()),
                                  std::string("render /dev/null --out ") + shellQuote((dir.path / "b.png").string())}) {
    auto [rc, out] = runCommand("timeout 60 " + shellQuote(MOTIONTF_BINARY) + " " + args + " 2>&1");
    EXPECT_EQ(rc, 2) << args << ": " << out;
    EXPECT_NE(out.find("neither a folder nor a regular file"), std::string::npos) << out;
    EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
  }
  auto [rc, out] = motiontfCli("phantom " + shellQuote(dir.path.string()) + " --out " + shellQuote((dir.path / "ph").string()));
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("a folder, not a scene file"), std::string::npos) << out;
}

// An output that cannot be what it must (a folder where a file goes, a file
// where a folder goes) is refused in one sentence, exit 2, before any work;
// and an input that names nothing leaves a finished result as it was.
TEST(Cli, OutputsOfTheWrongKindAreRefusedBeforeAnyWork) {
  ScratchDir dir;
  fs::create_directories(dir.path / "dir.mp4");
  fs::create_directories(dir.path / "dir.mha");
  std::ofstream(dir.path / "empty");
  const std::string d = shellQuote(dir.path.string()) + "/";
  for (const auto& [args, expected] : std::vector<std::pair<std::string, std::string>>{
           {"export clean --design fig3a-intensity --size 64 64 --out " + d + "dir.mp4", "dir.mp4 is a folder; give the name of a file."},
           {"render clean --size 64 64 --out " + d + "a.png --motion-out " + d + "dir.mha", "dir.mha is a folder; give the name of a file."},
           {"flow clean --out " + d + "empty", "empty is a file, not a folder; choose a new folder."},
           {"phantom clean --out " + d + "empty", "empty is a file, not a folder; choose a new folder."},
           {"batch " + d + "dir.mp4 --design fig3a-intensity --out " + d + "empty", "empty is a file, not a folder for the studies' results"},
           {"render clean --size 64 64 --cine " + d + "empty", "empty is a file, not a folder; choose a new folder."}}) {
    auto [rc, out] = motiontfCli(args);
    EXPECT_EQ(rc, 2) << args << ": " << out;
    EXPECT_NE(out.find(expected), std::string::npos) << args << ": " << out;
    EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << args << ": " << out;  // no progress: refused before the work
  }
  auto [rcDemo, demo] = runCommand("env -u DISPLAY -u WAYLAND_DISPLAY " + shellQuote(MOTIONTF_BINARY) + " --demo --demo-image " + d + "no-such/demo.png 2>&1");
  EXPECT_EQ(rcDemo, 2) << demo;
  EXPECT_EQ(std::count(demo.begin(), demo.end(), '\n'), 1) << demo;

  // A finished result, then the same --out with a mistyped input: left as it was.
  const std::string scene = d + "small.json";
  std::ofstream(dir.path / "small.json") << R"({"grid":{"size":[48,40,4],"spacingMm":[5,5,20],"phases":4}})";
  auto [rc1, first] = motiontfCli("process " + scene + " --design fig3a-intensity --size 64 64 --out " + d + "result");
  ASSERT_EQ(rc1, 0) << first;
  const auto before = fs::last_write_time(dir.path / "result" / "summary.json");
  auto [rc2, typo] = motiontfCli("process " + d + "smal.json --design fig3a-intensity --size 64 64 --out " + d + "result");
  EXPECT_EQ(rc2, 2) << typo;
  EXPECT_NE(typo.find("no such folder or file"), std::string::npos) << typo;
  EXPECT_TRUE(fs::exists(dir.path / "result" / ".motiontf-done.json"));
  EXPECT_EQ(fs::last_write_time(dir.path / "result" / "summary.json"), before);
}

// In a log (stderr not a terminal) progress comes as whole lines, a few a
// stage, never as a line that rewrites itself with carriage returns.
TEST(Cli, ProgressInALogIsWholeLines) {
  ScratchDir dir;
  auto [rc, out] = motiontfCli("phantom distractors --out " + shellQuote((dir.path / "ph").string()));
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(out.find('\r'), std::string::npos) << out;
  const std::regex line(R"(simulating phantom (\d+)%)");
  std::vector<int> percents;
  for (auto it = std::sregex_iterator(out.begin(), out.end(), line); it != std::sregex_iterator(); ++it) percents.push_back(std::stoi((*it)[1]));
  ASSERT_GE(percents.size(), 2u) << out;
  EXPECT_LE(percents.size(), 11u) << out;
  EXPECT_TRUE(std::is_sorted(percents.begin(), percents.end())) << out;
}

TEST(Cli, FlowOnASceneWritesFieldsAndComparesWithTruth) {
  ScratchDir dir;
  const fs::path scene = dir.path / "small.json";
  std::ofstream(scene) << R"({"grid":{"size":[64,64,6],"spacingMm":[2.8,2.8,8],"phases":4}})";
  const std::string env = "MOTIONTF_CACHE_DIR=" + shellQuote((dir.path / "cache").string()) + " ";
  auto [rc, out] = runCommand(env + shellQuote(MOTIONTF_BINARY) + " flow " + shellQuote(scene.string()) + " --out " +
                              shellQuote((dir.path / "flow").string()) + " 2>&1");
  ASSERT_EQ(rc, 0) << out;
  EXPECT_TRUE(fs::exists(dir.path / "flow" / "displacement_t03.mha"));
  // The error it reports against the truth, beside no motion's: well below it.
  double error = -1, none = -1;
  const auto at = out.find("myocardium end-point error median ");
  ASSERT_NE(at, std::string::npos) << out;
  ASSERT_EQ(std::sscanf(out.c_str() + at, "myocardium end-point error median %lf mm (no motion: %lf mm)", &error, &none), 2) << out;
  EXPECT_GT(none, 0.2) << out << " (the scene moves)";
  EXPECT_GE(error, 0) << out;
  EXPECT_LT(error, 0.6 * none) << out;  // 0.50 of it on this coarse grid, with four phases to the beat
  auto [rc2, again] = runCommand(env + shellQuote(MOTIONTF_BINARY) + " flow " + shellQuote(scene.string()) + " --out " +
                                 shellQuote((dir.path / "flow2").string()) + " 2>&1");
  ASSERT_EQ(rc2, 0) << again;
  EXPECT_NE(again.find("from the cache"), std::string::npos) << again;
  // Another flow setting is another cache entry.
  auto [rc5, solvesZ] = runCommand(env + shellQuote(MOTIONTF_BINARY) + " flow " + shellQuote(scene.string()) + " --finest-solves-z --out " +
                                   shellQuote((dir.path / "flow3").string()) + " 2>&1");
  ASSERT_EQ(rc5, 0) << solvesZ;
  EXPECT_EQ(solvesZ.find("from the cache"), std::string::npos) << solvesZ;
  auto [rc6, iterated] = runCommand(env + shellQuote(MOTIONTF_BINARY) + " flow " + shellQuote(scene.string()) + " --through-plane-iterations 0 --out " +
                                    shellQuote((dir.path / "flow4").string()) + " 2>&1");
  ASSERT_EQ(rc6, 0) << iterated;
  EXPECT_EQ(iterated.find("from the cache"), std::string::npos) << iterated;
  auto [rc7, badIterations] = motiontfCli("flow " + shellQuote(scene.string()) + " --through-plane-iterations -2 --out " + shellQuote((dir.path / "y").string()));
  EXPECT_EQ(rc7, 2);
  EXPECT_NE(badIterations.find("throughPlaneIterations must be 0..50"), std::string::npos) << badIterations;
  auto [rc3, bad] = motiontfCli("flow " + shellQuote(scene.string()) + " --window 4 4 3 --out " + shellQuote((dir.path / "x").string()));
  EXPECT_EQ(rc3, 2);
  EXPECT_NE(bad.find("windowVoxels[0] must be odd"), std::string::npos) << bad;
  auto [rc8, both] = motiontfCli("flow " + shellQuote(scene.string()) + " --window 13 13 3 --window-mm 20 --out " + shellQuote((dir.path / "z").string()));
  EXPECT_EQ(rc8, 2);
  EXPECT_NE(both.find("give one of the two"), std::string::npos) << both;
  auto [rc4, dev] = motiontfCli("info --device");
  EXPECT_EQ(rc4, 0);
  EXPECT_TRUE(dev.find("OpenCL device:") != std::string::npos || dev.find("OpenCL: none.") != std::string::npos) << dev;
}

// What a study that is not one cine says: a single DICOM file is refused as
// one image (not as a scene file that is bad JSON); a stack with a gap names
// the file refused on the way; a folder of two cine series uses the larger
// and says which it used and which it left.
TEST(Cli, OneFileAGapAndTwoSeriesAreSaidAsWhatTheyAre) {
  ScratchDir dir;
  const auto written = dicom::writeCineSeries(makeSyntheticCine(), dir.path / "study");
  const std::string env = "MOTIONTF_CACHE_DIR=" + shellQuote((dir.path / "cache").string()) + " ";
  auto [rc, out] = runCommand(env + shellQuote(MOTIONTF_BINARY) + " flow " + shellQuote(written.files[0].string()) + " --out " +
                              shellQuote((dir.path / "f1").string()) + " 2>&1");
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("a single image, not a cine"), std::string::npos) << out;
  EXPECT_EQ(out.find("JSON"), std::string::npos) << out;

  fs::copy(dir.path / "study", dir.path / "gap", fs::copy_options::recursive);
  const fs::path damaged = dir.path / "gap" / written.files[7].filename();
  std::ofstream(damaged, std::ios::binary | std::ios::trunc) << std::string(4096, '\0');
  std::tie(rc, out) = runCommand(env + shellQuote(MOTIONTF_BINARY) + " flow " + shellQuote((dir.path / "gap").string()) + " --out " +
                                 shellQuote((dir.path / "f2").string()) + " 2>&1");
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("One file was refused: " + damaged.string()), std::string::npos) << out;

  dicom::SeriesWriteOptions other;
  other.seriesNumber = 7;
  other.filePrefix = "B";
  Cine4D small = makeSyntheticCine();
  CineGeometry g = small.geometry();
  g.size[3] = 4;  // fewer phases: the smaller cine
  Cine4D fewer(g);
  for (std::size_t t = 0; t < 4; ++t) std::copy(small.phase(t), small.phase(t) + g.voxelsPerPhase(), fewer.phase(t));
  fewer.triggerTimesMs.assign(small.triggerTimesMs.begin(), small.triggerTimesMs.begin() + 4);
  fewer.rrIntervalMs = small.rrIntervalMs;
  dicom::writeCineSeries(fewer, dir.path / "study", other);
  std::tie(rc, out) = runCommand(env + shellQuote(MOTIONTF_BINARY) + " render " + shellQuote((dir.path / "study").string()) +
                                 " --design fig3a-intensity --size 32 32 --out " + shellQuote((dir.path / "two.png").string()) + " 2>&1");
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("the folder holds 2 cine series; series 1"), std::string::npos) << out;
  EXPECT_NE(out.find("was used, not series 7"), std::string::npos) << out;
}

// anonymise on damaged input: no parser chatter, the files it left out
// named; a mapping that cannot be written leaves no copy.
TEST(Cli, AnonymiseNamesWhatItLeftOutAndWritesAllOrNothing) {
  ScratchDir dir;
  const auto written = dicom::writeCineSeries(makeSyntheticCine(), dir.path / "study");
  std::ofstream(dir.path / "study" / "zeros.dcm", std::ios::binary) << std::string(8192, '\0');
  auto [rc, out] = motiontfCli("anonymise " + shellQuote((dir.path / "study").string()) + " --out " + shellQuote((dir.path / "anon").string()));
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("Anonymised " + std::to_string(written.files.size()) + " instances"), std::string::npos) << out;
  EXPECT_NE(out.find("left out 1 file that is not a DICOM instance, e.g. " + (dir.path / "study" / "zeros.dcm").string()), std::string::npos) << out;
  EXPECT_EQ(out.find("W: "), std::string::npos) << "DCMTK's own warnings reached the console:\n" << out;
  EXPECT_EQ(out.find("E: "), std::string::npos) << "DCMTK's own errors reached the console:\n" << out;
  std::tie(rc, out) = motiontfCli("anonymise " + shellQuote((dir.path / "study").string()) + " --out " + shellQuote((dir.path / "anon2").string()) +
                                  " --mapping " + shellQuote((dir.path / "nowhere" / "map.json").string()));
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("nowhere does not exist"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(dir.path / "anon2"));
}

// Options that take numbers refuse anything else in one line, exit 2: a
// word, and "1e3" (which must not be read as 1).
TEST(Cli, SizeAndPhaseTakeWholeNumbersOrAreRefused) {
  ScratchDir dir;
  const std::string out = " --out " + shellQuote((dir.path / "f.png").string());
  for (const char* size : {"abc 5", "1e3 5", "5x 5", "99999999999 5", "0 5", "64 -3"}) {
    SCOPED_TRACE(size);
    auto [rc, text] = motiontfCli(std::string("render clean --size ") + size + out);
    EXPECT_EQ(rc, 2) << text;
    EXPECT_NE(text.find("give the width and height as two whole numbers of pixels"), std::string::npos) << text;
    EXPECT_EQ(text.find("terminate called"), std::string::npos) << text;
  }
  auto [rc, text] = motiontfCli("render clean --phase -1" + out);
  EXPECT_EQ(rc, 2) << text;
  EXPECT_NE(text.find("give the phase as a whole number"), std::string::npos) << text;
  std::tie(rc, text) = motiontfCli("render clean --azimuth nan" + out);
  EXPECT_EQ(rc, 2) << text;
  EXPECT_NE(text.find("give the angle as a number of degrees"), std::string::npos) << text;
  std::tie(rc, text) = motiontfCli("render clean --no-such-option" + out);
  EXPECT_EQ(rc, 2) << text;
  EXPECT_FALSE(fs::exists(dir.path / "f.png"));
  std::tie(rc, text) = motiontfCli("render --help");
  EXPECT_EQ(rc, 0) << text;
}
