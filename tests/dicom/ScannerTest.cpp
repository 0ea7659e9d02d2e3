// A folder of broken and unusual files is scanned without a crash; each bad
// file is named with its reason, and the good series beside them still loads.
#include "StudyLabel.h"
#include "CineLoader.h"
#include "SeriesReport.h"
#include "SyntheticSeries.h"
#include "TestData.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dctk.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <fstream>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

using namespace motiontf;
using namespace motiontf::dicom;
using namespace motiontf::test;
namespace fs = std::filesystem;

namespace {

void writeText(const fs::path& p, const std::string& text) {
  std::ofstream o(p, std::ios::binary);
  o << text;
}

// A single MR image data set, to be broken in different ways.
void writeImage(const fs::path& p, const std::function<void(DcmDataset&)>& edit, bool withPixels = true) {
  DcmFileFormat ff;
  DcmDataset& d = *ff.getDataset();
  d.putAndInsertString(DCM_SOPClassUID, UID_MRImageStorage);
  d.putAndInsertString(DCM_SOPInstanceUID, ("1.2.3.4." + std::to_string(std::hash<std::string>{}(p.string()) % 1000000)).c_str());
  d.putAndInsertString(DCM_StudyInstanceUID, "1.2.3.4.1");
  d.putAndInsertString(DCM_SeriesInstanceUID, ("1.2.3.4.2." + p.filename().string().substr(0, 3)).c_str());
  d.putAndInsertString(DCM_Modality, "MR");
  d.putAndInsertUint16(DCM_Rows, 4);
  d.putAndInsertUint16(DCM_Columns, 4);
  d.putAndInsertUint16(DCM_BitsAllocated, 16);
  d.putAndInsertUint16(DCM_BitsStored, 16);
  d.putAndInsertUint16(DCM_HighBit, 15);
  d.putAndInsertUint16(DCM_SamplesPerPixel, 1);
  d.putAndInsertUint16(DCM_PixelRepresentation, 0);
  d.putAndInsertString(DCM_PhotometricInterpretation, "MONOCHROME2");
  if (withPixels) {
    Uint16 px[16] = {};
    d.putAndInsertUint16Array(DCM_PixelData, px, 16);
  }
  edit(d);
  ASSERT_TRUE(ff.saveFile(OFFilename(p.c_str()), EXS_LittleEndianExplicit).good());
}

std::string reasonFor(const ScanResult& scan, const std::string& name) {
  for (const auto& p : scan.problems)
    if (p.path.filename() == name) return p.reason;
  for (const auto& p : scan.skipped)
    if (p.path.filename() == name) return "SKIPPED: " + p.reason;
  return "(not reported)";
}

} // namespace

TEST(Scanner, BrokenFilesAreNamedWithTheirReason) {
  ScratchDir dir;
  Cine4D cine = makeSyntheticCine();
  auto good = writeCineSeries(cine, dir.path / "good");
  const fs::path bad = dir.path / "bad" / "nested" / "deeper";
  fs::create_directories(bad);

  writeText(bad / "notes.dcm", "This is a text file named .dcm\nwith two lines.\n");
  writeText(bad / "empty.dcm", "");
  {
    std::string bytes(4096, '\0');
    for (size_t i = 0; i < bytes.size(); ++i) bytes[i] = char((i * 2654435761u) >> 13);
    writeText(bad / "random.bin", bytes);
  }
  writeText(bad / "fake.dcm.gz", std::string("\x1f\x8b\x08\x00garbage", 12));
  {  // a copy of a good file cut in the middle of its pixels
    std::ifstream in(good.files[0], std::ios::binary);
    std::string all((std::istreambuf_iterator<char>(in)), {});
    writeText(bad / "truncated.dcm", all.substr(0, all.size() - 1000));
  }
  {  // preamble and DICM, then garbage
    std::string s(128, '\0');
    s += "DICM";
    s += std::string(64, '\xff');
    writeText(bad / "dicm-garbage.dcm", s);
  }
  writeImage(bad / "zero-rows.dcm", [](DcmDataset& d) { d.putAndInsertUint16(DCM_Rows, 0); });
  writeImage(bad / "absurd.dcm", [](DcmDataset& d) {
    d.putAndInsertUint16(DCM_Rows, 65535);
    d.putAndInsertUint16(DCM_Columns, 65535);
    d.putAndInsertString(DCM_NumberOfFrames, "10000");
  });
  writeImage(bad / "big-but-short.dcm", [](DcmDataset& d) {
    d.putAndInsertUint16(DCM_Rows, 4096);
    d.putAndInsertUint16(DCM_Columns, 4096);
  });
  writeImage(
      bad / "report.dcm",
      [](DcmDataset& d) { d.putAndInsertString(DCM_SOPClassUID, UID_ComprehensiveSRStorage); }, false);
  writeImage(bad / "colour.dcm", [](DcmDataset& d) { d.putAndInsertUint16(DCM_BitsAllocated, 12); });
  // A second copy of a good image.
  fs::copy_file(good.files[1], bad / "copy-of-good");

  auto scan = scanPath(dir.path);
  EXPECT_EQ(scan.filesExamined, good.files.size() + 12);
  ASSERT_NE(scan.bestCine(), nullptr);
  EXPECT_EQ(scan.bestCine()->images.size(), good.files.size());

  EXPECT_NE(reasonFor(scan, "notes.dcm").find("not a DICOM file"), std::string::npos) << reasonFor(scan, "notes.dcm");
  EXPECT_NE(reasonFor(scan, "empty.dcm").find("is empty"), std::string::npos);
  EXPECT_NE(reasonFor(scan, "random.bin").find("not a DICOM file"), std::string::npos) << reasonFor(scan, "random.bin");
  EXPECT_NE(reasonFor(scan, "fake.dcm.gz").find("gzip"), std::string::npos);
  EXPECT_NE(reasonFor(scan, "truncated.dcm").find("truncated"), std::string::npos) << reasonFor(scan, "truncated.dcm");
  EXPECT_NE(reasonFor(scan, "dicm-garbage.dcm"), "(not reported)");
  EXPECT_NE(reasonFor(scan, "zero-rows.dcm").find("0 Rows"), std::string::npos) << reasonFor(scan, "zero-rows.dcm");
  EXPECT_NE(reasonFor(scan, "absurd.dcm").find("65535 x 65535 pixels x 10000 frames"), std::string::npos) << reasonFor(scan, "absurd.dcm");
  EXPECT_NE(reasonFor(scan, "big-but-short.dcm").find("bytes of Pixel Data"), std::string::npos) << reasonFor(scan, "big-but-short.dcm");
  EXPECT_NE(reasonFor(scan, "report.dcm").find("ComprehensiveSRStorage"), std::string::npos) << reasonFor(scan, "report.dcm");
  EXPECT_NE(reasonFor(scan, "report.dcm").find("not an image"), std::string::npos);
  EXPECT_NE(reasonFor(scan, "colour.dcm").find("Bits Allocated 12"), std::string::npos) << reasonFor(scan, "colour.dcm");
  // Whichever of the two copies is met second is skipped, naming the first.
  size_t copies = 0;
  for (const auto& p : scan.skipped) copies += p.reason.find("second copy of") != std::string::npos;
  EXPECT_EQ(copies, 1u);

  // Every refusal is one sentence: no line breaks, ends with a full stop.
  for (const auto& p : scan.problems) {
    EXPECT_EQ(p.reason.find('\n'), std::string::npos) << p.reason;
    EXPECT_EQ(p.reason.back(), '.') << p.reason;
  }
  // The report lists them relative to the scanned folder.
  const std::string text = scanToText(scan);
  EXPECT_NE(text.find("bad/nested/deeper/absurd.dcm declares"), std::string::npos) << text;
  EXPECT_NO_THROW((void)loadCineFromPath(dir.path));
}

TEST(Scanner, AbsurdDimensionsNeverAllocate) {
  // Scan in a child process whose address space is capped at 1 GiB: a scanner
  // that believed 65535 x 65535 x 10000 frames would die there.
  ScratchDir dir;
  writeImage(dir.path / "absurd.dcm", [](DcmDataset& d) {
    d.putAndInsertUint16(DCM_Rows, 65535);
    d.putAndInsertUint16(DCM_Columns, 65535);
    d.putAndInsertString(DCM_NumberOfFrames, "9999");
  });
  writeImage(dir.path / "absurd-enhanced.dcm", [](DcmDataset& d) {
    d.putAndInsertUint16(DCM_Rows, 2000);
    d.putAndInsertUint16(DCM_Columns, 2000);
    d.putAndInsertString(DCM_NumberOfFrames, "90000");
    DcmItem* it = nullptr;
    d.findOrCreateSequenceItem(DCM_SharedFunctionalGroupsSequence, it, 0);
  });
  pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
#ifndef __SANITIZE_ADDRESS__
    // (AddressSanitizer reserves terabytes of address space for itself, so
    // there is no cap under it; an absurd allocation then fails in its
    // allocator instead, which crashes the child just the same.)
    rlimit lim{std::uint64_t(1) << 30, std::uint64_t(1) << 30};
    setrlimit(RLIMIT_AS, &lim);
#endif
    auto scan = scanPath(dir.path);
    _exit(scan.problems.size() == 2 && scan.series.empty() ? 0 : 3);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status)) << "scanner crashed under a 1 GiB address-space cap";
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

TEST(Scanner, EmptyFolderAndFolderWithoutCineSayWhy) {
  ScratchDir dir;
  auto scan = scanPath(dir.path);
  EXPECT_EQ(scan.filesExamined, 0u);
  EXPECT_NE(explainNoCine(scan).find("the folder is empty"), std::string::npos);
  writeText(dir.path / "readme.txt", "hello");
  try {
    (void)loadCineFromPath(dir.path);
    FAIL();
  } catch (const ImportError& e) {
    EXPECT_NE(std::string(e.what()).find("holds no DICOM image series"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)scanPath(dir.path / "does-not-exist"), ImportError);
}

TEST(Scanner, JsonNamesItsFields) {
  ScratchDir dir;
  writeCineSeries(makeSyntheticCine(), dir.path);
  auto j = scanToJson(scanPath(dir.path));
  ASSERT_EQ(j["series"].size(), 1u);
  const auto& s = j["series"][0];
  EXPECT_EQ(s["slicePositions"], 5);
  EXPECT_EQ(s["phases"], 6);
  EXPECT_EQ(s["rows"], 20);
  EXPECT_EQ(s["columns"], 24);
  EXPECT_NEAR(double(s["pixelSpacingMm"]["row"]), 1.6, 1e-9);
  EXPECT_NEAR(double(s["pixelSpacingMm"]["column"]), 1.4, 1e-9);
  EXPECT_NEAR(double(s["sliceSpacingMm"]), 8.0, 1e-6);
  EXPECT_TRUE(s["usableCine"].get<bool>());
  EXPECT_TRUE(s["selected"].get<bool>());
  EXPECT_NEAR(double(s["triggerTimeRangeMs"]["min"]), 20.0, 1e-9);
  EXPECT_EQ(j["selectedSeriesInstanceUid"], s["seriesInstanceUid"]);
}

// Descriptions that name the patient are withheld, however the name, ID or
// birth date is written in them; the words of ordinary descriptions are not.
TEST(StudyLabel, WithholdsTheNameIdAndBirthDateInTheFormsPeopleWrite) {
  using motiontf::dicom::withholdIdentity;
  const std::string name = "LI^WEI MING=^", id = "MRN-4711", dob = "19610223";
  for (const char* t : {"cine li", "SA cine (Li)", "wei ming follow-up", "ming", "mrn-4711 sax", "born 19610223", "1961-02-23", "23.02.1961",
                        "02/23/1961", "23/02/1961", "dob 23-02-1961"})
    EXPECT_EQ(withholdIdentity(t, name, id, dob), "(withheld)") << t;
  for (const char* t : {"SA CINE", "cine limited", "4ch cine", "LV short axis 2024", "SAX 1961", "clinic"})
    EXPECT_EQ(withholdIdentity(t, name, id, dob), t) << t;
  // Prefixes and suffixes do not count; short name particles only as words; names written with commas too.
  EXPECT_EQ(withholdIdentity("MR CARDIAC", "SMITH^JOHN^^MR^JR", "", ""), "MR CARDIAC");
  EXPECT_EQ(withholdIdentity("DELAYED ENHANCEMENT", "DE LA CRUZ^DEL^^", "", ""), "DELAYED ENHANCEMENT");
  EXPECT_EQ(withholdIdentity("cine cruz", "DE LA CRUZ^MARIA", "", ""), "(withheld)");
  EXPECT_EQ(withholdIdentity("cine del", "DE LA CRUZ^DEL^^", "", ""), "(withheld)");
  EXPECT_EQ(withholdIdentity("smith follow-up", "SMITH, JOHN", "", ""), "(withheld)");
  // A two-character ID counts as a word of its own.
  EXPECT_EQ(withholdIdentity("case 42 cine", "DOE^JANE", "42", ""), "(withheld)");
  EXPECT_EQ(withholdIdentity("cine 420", "DOE^JANE", "42", ""), "cine 420");
}

// Within a sentence that names files: the words that repeat the identity go,
// the rest stays; what spans words (a date with slashes) takes the sentence.
TEST(StudyLabel, WithholdsTheIdentityWordByWordWithinASentence) {
  using motiontf::dicom::withholdIdentityWithin;
  EXPECT_EQ(withholdIdentityWithin("slice 8 (e.g. study/QX7731/81.dcm) has 19 phases", "DOE^JANE", "QX7731", "19230405"),
            "slice 8 (e.g. study/(withheld)/81.dcm) has 19 phases");
  EXPECT_EQ(withholdIdentityWithin("e.g. cines/QX7731_81.dcm is short", "DOE^JANE", "QX7731", "19230405"), "e.g. cines/(withheld) is short");
  EXPECT_EQ(withholdIdentityWithin("Jane's scan of 1923/04/05", "DOE^JANE", "QX7731", "19230405"), "(withheld)");
  EXPECT_EQ(withholdIdentityWithin("slice 8 has 19 phases", "DOE^JANE", "QX7731", "19230405"), "slice 8 has 19 phases");
}
