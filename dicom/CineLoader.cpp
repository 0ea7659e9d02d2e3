#include "CineLoader.h"

#include "DicomCodecs.h"
#include "DicomFileRead.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dctk.h>

#include <algorithm>
#include <cctype>
#include <atomic>
#include <cmath>
#include <map>
#include <mutex>
#include <thread>

namespace fs = std::filesystem;

namespace motiontf::dicom {
namespace {

// Where each frame of one file goes in the 4D buffer.
struct FileJob {
  fs::path path;
  std::vector<std::pair<const ImageRecord*, float*>> frames;
};

// Stored value -> real value (PS3.3 C.7.6.3.1.1 pixel cell layout, C.11.1.1
// modality rescale): take Bits Stored bits ending at High Bit, sign-extend
// when Pixel Representation is 1, then apply Rescale Slope/Intercept.
struct Decoder {
  int shift, bits;
  std::uint32_t mask;
  bool pixelSigned;
  Decoder(const PixelFormat& f)
      : shift(std::max(0, f.highBit + 1 - f.bitsStored)), bits(f.bitsStored),
        mask(f.bitsStored >= 32 ? 0xffffffffu : ((1u << f.bitsStored) - 1u)), pixelSigned(f.pixelSigned) {}
  double operator()(std::uint32_t raw) const {
    std::uint32_t v = (raw >> shift) & mask;
    if (pixelSigned && bits < 32 && (v & (1u << (bits - 1)))) return double(std::int64_t(v) - (std::int64_t(1) << bits));
    if (pixelSigned && bits == 32) return double(std::int32_t(v));
    return double(v);
  }
};

void decodeFileUnguarded(const FileJob& job) {
  DcmFileFormat ff;
  OFCondition st = loadDicomFile(ff, job.path, DCM_MaxReadLength);
  if (st.bad()) throw ImportError(job.path.string() + " could not be read again for its pixels (DCMTK: " + st.text() + ").");
  DcmDataset* ds = ff.getDataset();
  const PixelFormat& pf = job.frames.front().first->format;
  if (pf.encapsulated) {
    st = ds->chooseRepresentation(EXS_LittleEndianExplicit, nullptr);
    if (st.bad() || !ds->canWriteXfer(EXS_LittleEndianExplicit))
      throw ImportError(job.path.string() + " has compressed pixel data (" + pf.transferSyntaxName +
                        ") that could not be decoded (DCMTK: " + st.text() + ").");
  }
  DcmElement* px = nullptr;
  if (ds->findAndGetElement(DCM_PixelData, px).bad() || !px)
    throw ImportError(job.path.string() + " lost its Pixel Data between scan and load.");

  const size_t frameSamples = size_t(pf.rows) * size_t(pf.columns);
  const size_t bytesPerSample = size_t(pf.bitsAllocated / 8);
  const size_t needed = frameSamples * bytesPerSample * size_t(pf.numberOfFrames);
  const Uint8* bytes = nullptr;
  const Uint16* words = nullptr;
  if (px->getVR() == EVR_OW && pf.bitsAllocated == 16) {
    Uint16* w = nullptr;
    st = px->getUint16Array(w);  // host byte order whatever the file's endianness
    words = w;
  } else {
    Uint8* b = nullptr;
    st = px->getUint8Array(b);
    bytes = b;
  }
  if (st.bad() || (!bytes && !words))
    throw ImportError(job.path.string() + " has Pixel Data that could not be read (DCMTK: " + st.text() + "); the file may be truncated.");
  if (size_t(px->getLength()) < needed)
    throw ImportError(job.path.string() + " has " + std::to_string(px->getLength()) + " bytes of pixels where " +
                      std::to_string(needed) + " are needed.");

  const Decoder decode(pf);
  for (const auto& [rec, dst] : job.frames) {
    const double slope = rec->rescaleSlope, intercept = rec->rescaleIntercept;
    const size_t base = size_t(rec->frameIndex) * frameSamples;
    for (size_t i = 0; i < frameSamples; ++i) {
      std::uint32_t raw;
      if (words) {
        raw = words[base + i];
      } else if (bytesPerSample == 1) {
        raw = bytes[base + i];
      } else {
        const Uint8* p = bytes + (base + i) * bytesPerSample;  // OB: file byte order, little endian
        raw = 0;
        for (size_t k = 0; k < bytesPerSample; ++k) raw |= std::uint32_t(p[k]) << (8 * k);
      }
      dst[i] = float(decode(raw) * slope + intercept);
    }
  }
}

// DCMTK's decoders can throw on malformed input; that is this file's refusal too.
void decodeFile(const FileJob& job) {
  try {
    decodeFileUnguarded(job);
  } catch (const ImportError&) {
    throw;
  } catch (const std::exception& e) {
    throw ImportError(job.path.string() + " could not be decoded (" + e.what() + ").");
  }
}

} // namespace

std::vector<float> readFrame(const ImageRecord& image) {
  ensureDicomCodecsRegistered();
  std::vector<float> out(size_t(image.format.rows) * size_t(image.format.columns));
  FileJob job{image.path, {{&image, out.data()}}};
  decodeFile(job);
  return out;
}

Cine4D loadCine(const SeriesScan& series, Progress& progress, const LoadOptions& options) {
  ensureDicomCodecsRegistered();
  const CineLayout& L = series.layout;
  if (!L.usable) {
    std::string who = seriesName(series);
    who[0] = char(std::toupper(static_cast<unsigned char>(who[0])));
    throw ImportError(who + " is not a usable cine stack: " + L.problem);
  }

  CineGeometry g;
  g.size = {size_t(L.columns), size_t(L.rows), size_t(L.slicePositions), size_t(L.phases)};
  // (0028,0030) is row spacing \ column spacing; x runs along a row, so x uses the column spacing.
  g.spacingMm = {L.pixelSpacingMm[1], L.pixelSpacingMm[0], L.sliceSpacingMm};
  const auto& o = L.orientation;
  const auto& n = L.normal;
  for (int d = 0; d < 3; ++d) {
    g.direction[d * 3 + 0] = o[d];
    g.direction[d * 3 + 1] = o[3 + d];
    g.direction[d * 3 + 2] = n[d];
  }
  g.originMm = *series.images[size_t(L.recordIndex[0][0])].positionMm;

  Cine4D cine(g);
  cine.studyLabel = series.studyLabel;
  cine.seriesInstanceUid = series.seriesInstanceUid;
  cine.seriesDescription = series.description;
  cine.warnings = L.warnings;
  cine.triggerTimesFromHeader = L.triggerTimesPresent;
  if (L.triggerTimesPresent) {
    cine.triggerTimesPerSliceMs = L.triggerTimeMs;
    cine.triggerTimesMs.assign(size_t(L.phases), 0.0);
    double rr = 0;
    for (const auto& row : L.triggerTimeMs) {
      for (int t = 0; t < L.phases; ++t) cine.triggerTimesMs[size_t(t)] += row[size_t(t)] / L.slicePositions;
      // Cine phases sample the R-R interval evenly: span x T / (T - 1).
      rr += (row.back() - row.front()) * L.phases / (L.phases - 1) / L.slicePositions;
    }
    cine.rrIntervalMs = rr;
  }

  // One job per file; a multi-frame file fills many (z, t) slots in one read.
  std::map<fs::path, FileJob> jobs;
  for (int z = 0; z < L.slicePositions; ++z)
    for (int t = 0; t < L.phases; ++t) {
      const ImageRecord& r = series.images[size_t(L.recordIndex[size_t(z)][size_t(t)])];
      auto& job = jobs[r.path];
      job.path = r.path;
      job.frames.emplace_back(&r, cine.phase(size_t(t)) + size_t(z) * g.size[0] * g.size[1]);
    }
  std::vector<const FileJob*> list;
  for (auto& [p, j] : jobs) list.push_back(&j);

  int threads = options.threads > 0 ? options.threads : int(std::min(8u, std::max(1u, std::thread::hardware_concurrency())));
  threads = std::min<int>(threads, int(list.size()));
  std::atomic<size_t> next{0}, done{0};
  std::mutex errorMutex;
  std::exception_ptr error;
  std::atomic<bool> stop{false};
  auto worker = [&] {
    for (size_t i; !stop && (i = next++) < list.size();) {
      try {
        decodeFile(*list[i]);
      } catch (...) {
        std::lock_guard lock(errorMutex);
        if (!error) error = std::current_exception();
        stop = true;
      }
      ++done;
    }
  };
  std::vector<std::thread> pool;
  for (int k = 1; k < threads; ++k) pool.emplace_back(worker);
  // The calling thread works too, and is the one that reports and checks cancel.
  for (size_t i; !stop && (i = next++) < list.size();) {
    if (progress.cancelled()) {
      stop = true;
      break;
    }
    try {
      decodeFile(*list[i]);
    } catch (...) {
      std::lock_guard lock(errorMutex);
      if (!error) error = std::current_exception();
      stop = true;
    }
    ++done;
    progress.report(double(done) / double(list.size()), "reading pixels: file " + std::to_string(done) + " of " + std::to_string(list.size()));
  }
  for (auto& th : pool) th.join();
  if (error) std::rethrow_exception(error);
  progress.checkCancelled();
  progress.report(1.0, "pixels read");
  return cine;
}

std::string explainNoCine(const ScanResult& scan) {
  if (scan.series.empty()) {
    std::string s = scan.root.string() + " holds no DICOM image series";
    if (scan.problems.size() == 1) s += ": its one file was refused: " + scan.problems.front().path.string() + " " + scan.problems.front().reason;
    else if (!scan.problems.empty())
      s += " (" + std::to_string(scan.problems.size()) + " files were refused; e.g. " + scan.problems.front().path.string() + " " +
           scan.problems.front().reason + ")";
    else if (scan.filesExamined == 0) s += " (the folder is empty)";
    return s.back() == '.' ? s : s + ".";
  }
  // Files refused on the way (damaged, not DICOM) are often why a stack
  // has a gap: the first of them is named beside the stack's problem.
  std::string refused;
  if (!scan.problems.empty())
    refused = " " + std::string(scan.problems.size() == 1 ? "One file was" : std::to_string(scan.problems.size()) + " files were") + " refused: " +
              scan.problems.front().path.string() + " " + scan.problems.front().reason;
  auto withRefused = [&](std::string s) {
    if (refused.empty()) return s;
    if (!s.empty() && s.back() != '.') s += ".";
    return s + refused;
  };
  if (scan.series.size() == 1) {
    const auto& s = scan.series.front();
    return withRefused(scan.root.string() + " holds one series, and it is not a usable cine stack: " + s.layout.problem);
  }
  std::string s = scan.root.string() + " holds " + std::to_string(scan.series.size()) + " series and none is a usable cine stack";
  const auto& f = scan.series.front();
  return withRefused(s + " (" + seriesName(f) + ": " + f.layout.problem + ")");
}

Cine4D loadCineFromPath(const fs::path& path, const std::string& seriesKey, Progress& progress, const LoadOptions& options) {
  ScanResult scan = scanPath(path, progress);
  const SeriesScan* s = nullptr;
  if (!seriesKey.empty()) {
    s = scan.find(seriesKey);
    if (!s) throw ImportError(path.string() + " has no series with UID or number " + seriesKey + ".");
  } else {
    s = scan.bestCine();
    if (!s) throw ImportError(explainNoCine(scan));
  }
  return loadCine(*s, progress, options);
}

} // namespace motiontf::dicom
