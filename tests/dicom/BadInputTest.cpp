// The bad-input catalogue: a real or synthetic cine series with one kind of
// damage each, imported (scan, then load of the best cine stack) in a child
// process with a deadline. Every case must end, without a crash, with either
// a loaded study of finite voxels or a refusal, and the damaged file must be
// named with its reason in one sentence. Leaks are the ASan build's to find
// (make asan runs this file).
#include "CineLoader.h"
#include "DicomScanner.h"
#include "SyntheticSeries.h"
#include "TestData.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dctk.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <csignal>
#include <fstream>
#include <sys/stat.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

using namespace motiontf;
using namespace motiontf::dicom;
using namespace motiontf::test;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

std::string readBytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

void writeBytes(const fs::path& p, const std::string& bytes) {
  std::ofstream(p, std::ios::binary | std::ios::trunc).write(bytes.data(), std::streamsize(bytes.size()));
}

// The offset of an explicit-VR little-endian element's tag, or npos.
std::size_t findElement(const std::string& bytes, std::uint16_t group, std::uint16_t element, const char* vr) {
  const std::string key{char(group & 0xff), char(group >> 8), char(element & 0xff), char(element >> 8), vr[0], vr[1]};
  return bytes.find(key, 132);
}

// Where the data set begins: after the preamble, DICM and the meta group,
// whose length (0002,0000) says where it ends.
std::size_t datasetStart(const std::string& bytes) {
  const std::size_t at = findElement(bytes, 0x0002, 0x0000, "UL");
  std::uint32_t length = 0;
  std::memcpy(&length, bytes.data() + at + 8, 4);
  return at + 12 + length;
}

struct Outcome {
  bool finished = false;     // false: killed at the deadline (a hang)
  bool crashed = false;      // died of a signal or an escaped exception
  std::string how;           // what ended the child, when it did not report
  bool loaded = false;
  bool finite = true;
  std::array<std::size_t, 4> size{};
  std::uint64_t hash = 0;    // of the loaded voxels
  std::string error;         // the refusal, when not loaded
  json problems = json::object(), skipped = json::object();  // file name -> reason
  double seconds = 0;
};

// Scan and load `folder` in a child process that has `deadlineSeconds`.
Outcome importInChild(const fs::path& folder, double deadlineSeconds = 60) {
  const fs::path report = folder.parent_path() / (folder.filename().string() + ".outcome.json");
  const auto start = std::chrono::steady_clock::now();
  const pid_t pid = fork();
  if (pid < 0) {
    Outcome failed;
    failed.finished = true, failed.crashed = true, failed.how = "fork failed";
    return failed;
  }
  if (pid == 0) {
    json out;
    const ScanResult scan = scanPath(folder);
    out["problems"] = json::object();
    out["skipped"] = json::object();
    for (const auto& p : scan.problems) out["problems"][p.path.filename().string()] = p.reason;
    for (const auto& p : scan.skipped) out["skipped"][p.path.filename().string()] = p.reason;
    out["loaded"] = false;
    if (const SeriesScan* cine = scan.bestCine()) {
      try {
        LoadOptions options;
        options.threads = 2;
        const Cine4D study = loadCine(*cine, Progress::none(), options);
        const auto& g = study.geometry();
        out["loaded"] = true;
        out["size"] = g.size;
        bool finite = true;
        for (std::size_t i = 0; i < g.voxelsPerPhase() * g.size[3]; ++i) finite = finite && std::isfinite(study.voxels()[i]);
        for (int a = 0; a < 3; ++a) finite = finite && std::isfinite(g.spacingMm[a]) && g.spacingMm[a] > 0 && std::isfinite(g.originMm[a]);
        out["finite"] = finite;
        std::uint64_t hash = 1469598103934665603ull;  // FNV-1a over the voxels' bytes
        const auto* bytes = reinterpret_cast<const unsigned char*>(study.voxels());
        for (std::size_t i = 0; i < g.voxelsPerPhase() * g.size[3] * sizeof(float); ++i) hash = (hash ^ bytes[i]) * 1099511628211ull;
        out["hash"] = hash;
      } catch (const ImportError& e) {
        out["error"] = e.what();
      }
    } else {
      out["error"] = explainNoCine(scan);
    }
    std::ofstream(report) << out.dump();
    _exit(0);
  }
  Outcome o;
  int status = 0;
  for (;;) {
    const pid_t done = waitpid(pid, &status, WNOHANG);
    o.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (done == pid) break;
    if (o.seconds > deadlineSeconds) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      o.how = "still running after " + std::to_string(int(deadlineSeconds)) + " s";
      return o;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  o.finished = true;
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0 || !fs::exists(report)) {
    o.crashed = true;
    o.how = WIFSIGNALED(status) ? "killed by signal " + std::to_string(WTERMSIG(status)) : "exit status " + std::to_string(WEXITSTATUS(status));
    return o;
  }
  const json j = json::parse(readBytes(report));
  o.loaded = j["loaded"];
  o.finite = j.value("finite", true);
  if (o.loaded) {
    o.size = j["size"].get<std::array<std::size_t, 4>>();
    o.hash = j["hash"];
  }
  o.error = j.value("error", "");
  o.problems = j["problems"];
  o.skipped = j["skipped"];
  return o;
}

std::string describe(const Outcome& o) {
  return (o.loaded ? "loaded" : "refused: " + o.error) + "\n  problems: " + o.problems.dump() + "\n  skipped: " + o.skipped.dump();
}

bool oneSentence(const std::string& s) { return !s.empty() && s.find('\n') == std::string::npos && s.back() == '.'; }

// The import ended cleanly, and `damaged` is named: among the files refused or
// skipped with a reason that contains `reasonPart`, or in the refusal itself.
void expectNamed(const Outcome& o, const std::string& damaged, const std::string& reasonPart) {
  ASSERT_TRUE(o.finished) << damaged << ": " << o.how;
  ASSERT_FALSE(o.crashed) << damaged << ": " << o.how;
  EXPECT_TRUE(o.finite) << damaged << ": a study with non-finite voxels or geometry was accepted";
  std::string reason;
  if (o.problems.contains(damaged)) reason = o.problems[damaged];
  else if (o.skipped.contains(damaged)) reason = o.skipped[damaged];
  else if (o.error.find(damaged) != std::string::npos) reason = o.error;
  EXPECT_FALSE(reason.empty()) << damaged << " is not named. " << describe(o);
  EXPECT_NE(reason.find(reasonPart), std::string::npos) << damaged << ": expected '" << reasonPart << "' in: " << reason;
  EXPECT_TRUE(oneSentence(reason)) << reason;
  if (!o.loaded) {
    EXPECT_TRUE(oneSentence(o.error)) << o.error;
  }
  for (const auto& [name, why] : o.problems.items()) EXPECT_TRUE(oneSentence(why.get<std::string>())) << name << ": " << why;
}

// The import ended cleanly and either named `damaged` (as expectNamed) or read
// around the damage: the whole study, with the voxels of the undamaged series.
void expectNamedOrRecovered(const Outcome& o, std::uint64_t undamagedHash, const std::string& damaged) {
  ASSERT_TRUE(o.finished && !o.crashed) << damaged << ": " << o.how;
  if (o.loaded && !o.problems.contains(damaged) && !o.skipped.contains(damaged)) {
    EXPECT_EQ(o.size, (std::array<std::size_t, 4>{24, 20, 5, 6}));
    EXPECT_EQ(o.hash, undamagedHash) << damaged << " was read without complaint, but its voxels are not the series' own";
  } else {
    expectNamed(o, damaged, "");
  }
}

// A synthetic cine (24 x 20 pixels, 5 slices x 6 phases, one file each) in its own folder.
struct Series {
  ScratchDir dir;
  fs::path folder = dir.path / "series";
  std::vector<fs::path> files;
  Series() { files = writeCineSeries(makeSyntheticCine(), folder).files; }
  fs::path file(std::size_t i) const { return files.at(i); }
  std::string name(std::size_t i) const { return files.at(i).filename().string(); }
};

void editAll(const Series& s, const std::function<void(DcmDataset&)>& edit) {
  for (const auto& f : s.files) editDicomFile(f, edit);
}

} // namespace

TEST(BadInput, TruncationAtEveryTenthOfTheFile) {
  // A synthetic file, and a real one (SCD0000101, one slice of 20 phases) when the shared data is here.
  std::vector<std::pair<std::string, std::function<std::vector<fs::path>(const fs::path&)>>> sources = {
      {"synthetic", [](const fs::path& folder) { return writeCineSeries(makeSyntheticCine(), folder).files; }}};
  const fs::path real = sunnybrook("SCD0000101");
  if (fs::exists(real))
    sources.push_back({"SCD0000101", [real](const fs::path& folder) {
                         fs::create_directories(folder);
                         std::vector<fs::path> files;
                         for (int i = 1; i <= 20; ++i) {
                           files.push_back(folder / (std::to_string(i) + ".dcm"));
                           fs::copy_file(real / (std::to_string(i) + ".dcm"), files.back());
                         }
                         return files;
                       }});
  for (const auto& [label, write] : sources) {
    for (int tenth = 0; tenth < 10; ++tenth) {
      SCOPED_TRACE(label + ", cut at " + std::to_string(tenth * 10) + " %");
      ScratchDir dir;
      const auto files = write(dir.path / "series");
      const std::string bytes = readBytes(files[3]);
      writeBytes(files[3], bytes.substr(0, bytes.size() * std::size_t(tenth) / 10));
      const Outcome o = importInChild(dir.path / "series");
      expectNamed(o, files[3].filename().string(), tenth == 0 ? "is empty" : "");
      // Several slices: the grid of slices x phases has a hole, and the study is refused.
      // One slice (the real case): the other 19 phases are a cine, and the damaged one is named.
      if (label == "synthetic") {
        EXPECT_FALSE(o.loaded) << "a study with one image missing was loaded: " << describe(o);
      } else if (o.loaded) {
        EXPECT_EQ(o.size[3], 19u) << describe(o);
      }
    }
  }
}

TEST(BadInput, WrongAndUndefinedValueLengths) {
  struct Case {
    const char* what;
    std::uint16_t group, element;
    const char* vr;
    int lengthBytes;        // 2 or 4: the width of the length field
    std::uint32_t length;
  };
  const Case cases[] = {
      {"Rows with length 4", 0x0028, 0x0010, "US", 2, 4},
      {"Rows with odd length 3", 0x0028, 0x0010, "US", 2, 3},
      {"Rows with length 0", 0x0028, 0x0010, "US", 2, 0},
      {"a UID longer than the file", 0x0020, 0x000E, "UI", 2, 0xfffe},
      {"Pixel Data with undefined length", 0x7FE0, 0x0010, "OW", 4, 0xffffffffu},
      {"Pixel Data longer than the file", 0x7FE0, 0x0010, "OW", 4, 0x7ffffff0u},
      {"Pixel Data with odd length", 0x7FE0, 0x0010, "OW", 4, 24 * 20 * 2 - 1},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.what);
    Series s;
    std::string bytes = readBytes(s.file(7));
    const std::size_t at = findElement(bytes, c.group, c.element, c.vr);
    ASSERT_NE(at, std::string::npos);
    const std::size_t lengthAt = at + (c.lengthBytes == 2 ? 6 : 8);
    std::memcpy(bytes.data() + lengthAt, &c.length, std::size_t(c.lengthBytes));
    writeBytes(s.file(7), bytes);
    expectNamed(importInChild(s.folder), s.name(7), "");
  }
}

TEST(BadInput, DeeplyNestedSequences) {
  // Sequences of undefined length, each in the item of the one above, inserted
  // at the start of the data set: a parser that recurses without a bound
  // overflows its stack long before the deepest of these.
  for (int depth : {64, 5000, 200000}) {
    SCOPED_TRACE("depth " + std::to_string(depth));
    Series s;
    std::string bytes = readBytes(s.file(2));
    std::string nested, closing;
    const std::string sequence("\x08\x00\x40\x11SQ\0\0\xff\xff\xff\xff", 12);  // (0008,1140) SQ, undefined length
    const std::string item("\xfe\xff\x00\xe0\xff\xff\xff\xff", 8);
    const std::string itemEnd("\xfe\xff\x0d\xe0\0\0\0\0", 8), sequenceEnd("\xfe\xff\xdd\xe0\0\0\0\0", 8);
    for (int i = 0; i < depth; ++i) {
      nested += sequence + item;
      closing += itemEnd + sequenceEnd;
    }
    bytes.insert(datasetStart(bytes), nested + closing);
    writeBytes(s.file(2), bytes);
    const Outcome o = importInChild(s.folder);
    if (depth <= 64) {
      // Legitimate nesting (deep, but data sets nest a few levels in practice) reads as before.
      ASSERT_TRUE(o.finished && !o.crashed) << o.how;
      EXPECT_TRUE(o.loaded) << describe(o);
    } else {
      expectNamed(o, s.name(2), "nested");
    }
  }
}

TEST(BadInput, TransferSyntaxAndVrMismatches) {
  std::uint64_t undamaged = 0;
  {
    Series s;
    const Outcome o = importInChild(s.folder);
    ASSERT_TRUE(o.loaded) << describe(o);
    undamaged = o.hash;
  }
  {  // The meta header says implicit VR, the data set is explicit: DCMTK may see through it.
    Series s;
    std::string bytes = readBytes(s.file(4));
    const std::string explicitLe("1.2.840.10008.1.2.1\0", 20), implicitLe("1.2.840.10008.1.2\0\0\0", 20);
    const std::size_t at = bytes.find(explicitLe);
    ASSERT_NE(at, std::string::npos);
    bytes.replace(at, 20, implicitLe);
    writeBytes(s.file(4), bytes);
    expectNamedOrRecovered(importInChild(s.folder), undamaged, s.name(4));
  }
  {  // ... says big endian.
    Series s;
    std::string bytes = readBytes(s.file(4));
    const std::size_t at = bytes.find(std::string("1.2.840.10008.1.2.1\0", 20));
    ASSERT_NE(at, std::string::npos);
    bytes[at + 18] = '2';
    writeBytes(s.file(4), bytes);
    expectNamedOrRecovered(importInChild(s.folder), undamaged, s.name(4));
  }
  {  // ... names a transfer syntax that does not exist.
    Series s;
    std::string bytes = readBytes(s.file(4));
    const std::size_t at = bytes.find(std::string("1.2.840.10008.1.2.1\0", 20));
    bytes.replace(at, 20, std::string("1.2.840.99999.9.9.9\0", 20));
    writeBytes(s.file(4), bytes);
    expectNamedOrRecovered(importInChild(s.folder), undamaged, s.name(4));
  }
  for (const char* vr : {"SQ", "FD", "OB", "ZZ"}) {  // Rows under the wrong VR
    SCOPED_TRACE(std::string("Rows as ") + vr);
    Series s;
    std::string bytes = readBytes(s.file(5));
    const std::size_t at = findElement(bytes, 0x0028, 0x0010, "US");
    bytes[at + 4] = vr[0];
    bytes[at + 5] = vr[1];
    writeBytes(s.file(5), bytes);
    expectNamedOrRecovered(importInChild(s.folder), undamaged, s.name(5));
  }
}

TEST(BadInput, LyingGroupLengths) {
  for (std::int64_t change : {-40, -4, 4, 100, 1 << 30}) {
    SCOPED_TRACE("meta group length off by " + std::to_string(change));
    Series s;
    std::string bytes = readBytes(s.file(6));
    const std::size_t at = findElement(bytes, 0x0002, 0x0000, "UL");
    std::uint32_t length = 0;
    std::memcpy(&length, bytes.data() + at + 8, 4);
    length = std::uint32_t(std::int64_t(length) + change);
    std::memcpy(bytes.data() + at + 8, &length, 4);
    writeBytes(s.file(6), bytes);
    const Outcome o = importInChild(s.folder);
    // DCMTK may read past a wrong meta length and still find every element;
    // then the file is good and the study loads whole. Otherwise it is named.
    ASSERT_TRUE(o.finished && !o.crashed) << o.how;
    if (!o.loaded || o.problems.contains(s.name(6))) expectNamed(o, s.name(6), "");
    else EXPECT_EQ(o.size, (std::array<std::size_t, 4>{24, 20, 5, 6}));
  }
  {  // a data-set group length (0028,0000) far larger than the group
    Series s;
    editDicomFile(s.file(6), [](DcmDataset& d) { d.putAndInsertUint32(DcmTagKey(0x0028, 0x0000), 0x7fffffff); });
    const Outcome o = importInChild(s.folder);
    ASSERT_TRUE(o.finished && !o.crashed) << o.how;
    if (!o.loaded) expectNamed(o, s.name(6), "");
  }
}

TEST(BadInput, PixelDataShorterThanRowsTimesColumnsTimesFrames) {
  {
    Series s;
    editDicomFile(s.file(9), [](DcmDataset& d) {
      std::vector<Uint16> half(24 * 20 / 2, 7);
      d.putAndInsertUint16Array(DCM_PixelData, half.data(), unsigned(half.size()));
    });
    expectNamed(importInChild(s.folder), s.name(9), "Pixel Data");
  }
  {  // one file claims three frames but holds one
    Series s;
    editDicomFile(s.file(9), [](DcmDataset& d) { d.putAndInsertString(DCM_NumberOfFrames, "3"); });
    expectNamed(importInChild(s.folder), s.name(9), "Pixel Data");
  }
}

TEST(BadInput, BitsAllocatedOneTwelveAndThirtyTwo) {
  struct Case { Uint16 allocated, stored, high; const char* reason; };
  for (const Case& c : {Case{1, 1, 0, "Bits Allocated 1"}, Case{12, 12, 11, "Bits Allocated 12"},
                        Case{32, 32, 31, "Pixel Data"}, Case{16, 16, 17, "High Bit 17"}, Case{16, 0, 0, "Bits Stored 0"}}) {
    SCOPED_TRACE(c.reason);
    Series s;
    editDicomFile(s.file(11), [&](DcmDataset& d) {
      d.putAndInsertUint16(DCM_BitsAllocated, c.allocated);
      d.putAndInsertUint16(DCM_BitsStored, c.stored);
      d.putAndInsertUint16(DCM_HighBit, c.high);
    });
    expectNamed(importInChild(s.folder), s.name(11), c.reason);
  }
  {  // 32 bits with the pixels for 32 bits: a valid encoding, read as such: the same voxels as in 16 bits.
    std::uint64_t undamaged = 0;
    {
      Series plain;
      const Outcome o = importInChild(plain.folder);
      ASSERT_TRUE(o.loaded) << describe(o);
      undamaged = o.hash;
    }
    Series s;
    editAll(s, [](DcmDataset& d) {
      const Uint16* px = nullptr;
      unsigned long count = 0;
      d.findAndGetUint16Array(DCM_PixelData, px, &count);
      Uint16 pixelRepresentation = 0;
      d.findAndGetUint16(DCM_PixelRepresentation, pixelRepresentation);
      std::vector<Uint16> words(count * 2, 0);
      for (unsigned long i = 0; i < count; ++i) {  // little-endian 32-bit values, sign-extended where the pixels are signed
        words[2 * i] = px[i];
        words[2 * i + 1] = pixelRepresentation == 1 && (px[i] & 0x8000) ? 0xFFFF : 0;
      }
      d.putAndInsertUint16(DCM_BitsAllocated, 32);
      d.putAndInsertUint16(DCM_BitsStored, 32);
      d.putAndInsertUint16(DCM_HighBit, 31);
      d.putAndInsertUint16Array(DCM_PixelData, words.data(), unsigned(words.size()));
    });
    const Outcome o = importInChild(s.folder);
    ASSERT_TRUE(o.finished && !o.crashed) << o.how;
    EXPECT_TRUE(o.loaded) << describe(o);
    EXPECT_EQ(o.hash, undamaged) << "the 32-bit pixels were not read as the values they hold";
  }
}

TEST(BadInput, NumberOfFramesZeroOrHuge) {
  for (const char* frames : {"0", "-5", "2147483647", "99999999999", "3.5", "many"}) {
    SCOPED_TRACE(std::string("Number of Frames ") + frames);
    Series s;
    editDicomFile(s.file(13), [&](DcmDataset& d) { d.putAndInsertString(DCM_NumberOfFrames, frames); });
    expectNamed(importInChild(s.folder), s.name(13), "");
  }
}

TEST(BadInput, ZeroOrNegativeSpacing) {
  for (const char* spacing : {"0\\0", "-1.6\\1.4", "0\\1.4", "nan\\1.4", "1e308\\1e308"}) {
    SCOPED_TRACE(std::string("Pixel Spacing ") + spacing);
    Series s;
    editAll(s, [&](DcmDataset& d) { d.putAndInsertString(DCM_PixelSpacing, spacing); });
    const Outcome o = importInChild(s.folder);
    ASSERT_TRUE(o.finished && !o.crashed) << o.how;
    EXPECT_FALSE(o.loaded) << describe(o);
    EXPECT_NE(o.error.find("Pixel Spacing"), std::string::npos) << describe(o);
    EXPECT_TRUE(oneSentence(o.error)) << o.error;
  }
  {  // every slice at one position: no slice spacing
    Series s;
    editAll(s, [](DcmDataset& d) { d.putAndInsertString(DCM_ImagePositionPatient, "10\\20\\30"); });
    const Outcome o = importInChild(s.folder);
    ASSERT_TRUE(o.finished && !o.crashed) << o.how;
    EXPECT_FALSE(o.loaded) << describe(o);
    EXPECT_TRUE(oneSentence(o.error)) << o.error;
  }
  {  // Slice Thickness and Spacing Between Slices of zero or below, positions intact: the positions decide
    Series s;
    editAll(s, [](DcmDataset& d) {
      d.putAndInsertString(DCM_SliceThickness, "-8");
      d.putAndInsertString(DCM_SpacingBetweenSlices, "0");
    });
    const Outcome o = importInChild(s.folder);
    ASSERT_TRUE(o.finished && !o.crashed) << o.how;
    ASSERT_TRUE(o.loaded) << describe(o);
    EXPECT_TRUE(o.finite);
  }
}

// A Rescale Slope or Intercept that takes the pixel values past what a
// float holds (or to no number) is refused, not loaded as Inf.
TEST(BadInput, RescaleThatOverflowsTheVoxels) {
  for (const auto& [slope, intercept] : {std::pair{"1e300", "0"}, std::pair{"1e35", "0"}, std::pair{"1", "1e300"}}) {
    SCOPED_TRACE(std::string("Rescale Slope ") + slope + ", Intercept " + intercept);
    Series s;
    editAll(s, [&](DcmDataset& d) {
      d.putAndInsertString(DCM_RescaleSlope, slope);
      d.putAndInsertString(DCM_RescaleIntercept, intercept);
    });
    const Outcome o = importInChild(s.folder);
    ASSERT_TRUE(o.finished && !o.crashed) << o.how;
    EXPECT_FALSE(o.loaded) << describe(o);
    EXPECT_NE(o.error.find("Rescale Slope"), std::string::npos) << describe(o);
    EXPECT_TRUE(oneSentence(o.error)) << o.error;
  }
}

TEST(BadInput, CollinearOrParallelOrientationVectors) {
  for (const char* orientation : {"1\\0\\0\\1\\0\\0", "0\\0\\0\\0\\1\\0", "1\\0\\0\\-1\\0\\0", "1\\1\\1\\1\\1\\1.0001"}) {
    SCOPED_TRACE(std::string("Image Orientation ") + orientation);
    {
      Series s;
      editAll(s, [&](DcmDataset& d) { d.putAndInsertString(DCM_ImageOrientationPatient, orientation); });
      const Outcome o = importInChild(s.folder);
      ASSERT_TRUE(o.finished && !o.crashed) << o.how;
      EXPECT_FALSE(o.loaded) << describe(o);
      EXPECT_NE(o.error.find("Orientation"), std::string::npos) << describe(o);
      EXPECT_TRUE(oneSentence(o.error)) << o.error;
    }
    {  // one file of the series
      Series s;
      editDicomFile(s.file(8), [&](DcmDataset& d) { d.putAndInsertString(DCM_ImageOrientationPatient, orientation); });
      expectNamed(importInChild(s.folder), s.name(8), "");
    }
  }
}

TEST(BadInput, DuplicateSopInstanceUidsWithDifferentPixels) {
  Series s;
  OFString uid;
  {
    DcmFileFormat ff;
    ASSERT_TRUE(ff.loadFile(OFFilename(s.file(0).c_str())).good());
    ff.getDataset()->findAndGetOFString(DCM_SOPInstanceUID, uid);
  }
  editDicomFile(s.file(1), [&](DcmDataset& d) { d.putAndInsertString(DCM_SOPInstanceUID, uid.c_str()); });
  const Outcome o = importInChild(s.folder);
  // Not a second copy: the file is named as carrying another image's UID.
  expectNamed(o, s.name(1), "different");
  EXPECT_FALSE(o.loaded) << "which of the two images is the real one cannot be known: " << describe(o);

  // A byte-identical second copy is still only skipped, and the study loads.
  Series t;
  fs::copy_file(t.file(0), t.folder / "copy.dcm");
  const Outcome copy = importInChild(t.folder);
  ASSERT_TRUE(copy.loaded) << describe(copy);
  EXPECT_EQ(copy.skipped.size(), 1u) << describe(copy);
}

TEST(BadInput, SymlinkLoopsUnreadableAndSpecialFiles) {
  Series s;
  fs::create_directory_symlink(s.folder, s.folder / "loop");
  fs::create_directory_symlink("..", s.folder / "up");
  fs::create_symlink(s.folder / "self.dcm", s.folder / "self.dcm");
  fs::create_symlink(s.dir.path / "nowhere.dcm", s.folder / "dangling.dcm");
  ASSERT_EQ(mkfifo((s.folder / "pipe.dcm").c_str(), 0600), 0);  // opening it would wait for a writer for ever
  fs::create_directory(s.folder / "folder.dcm");
  fs::create_directory(s.folder / "locked");
  writeBytes(s.folder / "locked" / "inside.dcm", readBytes(s.file(0)));
  fs::permissions(s.folder / "locked", fs::perms::none);
  writeBytes(s.folder / "unreadable.dcm", readBytes(s.file(0)));
  fs::permissions(s.folder / "unreadable.dcm", fs::perms::none);

  const Outcome o = importInChild(s.folder, 30);
  fs::permissions(s.folder / "locked", fs::perms::owner_all);
  ASSERT_TRUE(o.finished) << o.how;
  ASSERT_FALSE(o.crashed) << o.how;
  // The series itself is read whole; nothing outside it is read twice.
  ASSERT_TRUE(o.loaded) << describe(o);
  EXPECT_EQ(o.size, (std::array<std::size_t, 4>{24, 20, 5, 6}));
  if (geteuid() != 0) {  // root reads any file: there is nothing unreadable to report
    ASSERT_TRUE(o.problems.contains("unreadable.dcm")) << describe(o);
    EXPECT_NE(o.problems["unreadable.dcm"].get<std::string>().find("cannot be read"), std::string::npos) << describe(o);
  } else {
    EXPECT_TRUE(o.skipped.contains("unreadable.dcm")) << "root reads it: a second copy of the first file. " << describe(o);
  }
}

TEST(BadInput, TenThousandNonDicomFilesScanInSeconds) {
  ScratchDir dir;
  const fs::path folder = dir.path / "junk";
  fs::create_directories(folder);
  for (int i = 0; i < 10000; ++i) {
    std::string bytes;
    switch (i % 4) {
      case 0: bytes = "plain text, line " + std::to_string(i) + "\n"; break;
      case 1: break;  // empty
      case 2: bytes = std::string(128, '\0') + "DICX" + std::string(200, 'x'); break;  // no DICM marker
      case 3: bytes = std::string(500, char(i)); break;
    }
    writeBytes(folder / ("f" + std::to_string(i) + (i % 2 ? ".dcm" : ".txt")), bytes);
  }
  const Outcome o = importInChild(folder, 60);
  ASSERT_TRUE(o.finished && !o.crashed) << o.how;
  EXPECT_FALSE(o.loaded);
  EXPECT_EQ(o.problems.size(), 10000u);
  EXPECT_TRUE(oneSentence(o.error)) << o.error;
  // A scan that hangs is killed by importInChild's 60 s limit; its speed is bench/ImportBench's.
  std::printf("scanned 10000 non-DICOM files in %.2f s\n", o.seconds);
}
