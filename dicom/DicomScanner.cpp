#include "DicomScanner.h"

#include "DicomCodecs.h"
#include "DicomFileRead.h"
#include "ImportError.h"
#include "StudyLabel.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dccodec.h>
#include <dcmtk/dcmdata/dctk.h>
#include <dcmtk/dcmdata/dcuid.h>
#include <dcmtk/dcmdata/dcxfer.h>

#include <algorithm>
#include <limits>
#include <tuple>
#include <cmath>
#include <cstdio>
#include <array>
#include <cstring>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

namespace fs = std::filesystem;

namespace motiontf::dicom {
namespace {

// Elements longer than this are not loaded during the scan (pixel data,
// large private blobs): headers only, so memory stays bounded for any file.
constexpr Uint32 kScanMaxReadLength = 4096;
constexpr int kMaxDimension = 16384;   // rows or columns
constexpr long kMaxFrames = 100000;    // frames in one multi-frame file

std::string str(DcmItem* item, const DcmTagKey& tag) {
  OFString s;
  if (item && item->findAndGetOFStringArray(tag, s).good()) {
    std::string r = s.c_str();
    while (!r.empty() && (r.back() == ' ' || r.back() == '\0')) r.pop_back();
    return r;
  }
  return {};
}

std::optional<double> f64(DcmItem* item, const DcmTagKey& tag, unsigned long pos = 0) {
  Float64 v;
  if (item && item->findAndGetFloat64(tag, v, pos).good() && std::isfinite(v)) return v;
  return std::nullopt;
}

std::optional<int> intValue(DcmItem* item, const DcmTagKey& tag) {
  Sint32 v;
  if (item && item->findAndGetSint32(tag, v).good()) return int(v);
  // IS values written with decimals or spaces: parse the string.
  std::string s = str(item, tag);
  if (s.empty()) return std::nullopt;
  try {
    return int(std::stol(s));
  } catch (...) {
    return std::nullopt;
  }
}

std::optional<int> u16(DcmItem* item, const DcmTagKey& tag) {
  Uint16 v;
  if (item && item->findAndGetUint16(tag, v).good()) return int(v);
  return std::nullopt;
}

template <size_t N>
std::optional<std::array<double, N>> vec(DcmItem* item, const DcmTagKey& tag) {
  std::array<double, N> a{};
  for (size_t i = 0; i < N; ++i) {
    auto v = f64(item, tag, i);
    if (!v) return std::nullopt;
    a[i] = *v;
  }
  return a;
}

// The first item of a functional group sequence, per-frame first, then shared
// (PS3.3 C.7.6.16: a group sits in one of the two).
DcmItem* group(DcmItem* perFrame, DcmItem* shared, const DcmTagKey& seq) {
  DcmItem* it = nullptr;
  if (perFrame && perFrame->findAndGetSequenceItem(seq, it, 0).good() && it) return it;
  if (shared && shared->findAndGetSequenceItem(seq, it, 0).good() && it) return it;
  return nullptr;
}

std::string uidName(const std::string& uid) {
  const char* n = dcmFindNameOfUID(uid.c_str(), nullptr);
  return n ? n : uid;
}

std::string humanBytes(long double b) {
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o.precision(1);
  if (b >= 1024.0L * 1024 * 1024 * 1024) o << double(b / (1024.0L * 1024 * 1024 * 1024)) << " TiB";
  else if (b >= 1024.0L * 1024 * 1024) o << double(b / (1024.0L * 1024 * 1024)) << " GiB";
  else o << double(b / (1024.0L * 1024)) << " MiB";
  return o.str();
}

FileScan problem(const fs::path& p, std::string reason) {
  FileScan f;
  f.problem = FileProblem{p, std::move(reason)};
  return f;
}

// The bytes at the start of the file: tells gzip, DICM preamble, empty files.
std::string head(const fs::path& p, size_t n) {
  std::ifstream in(p, std::ios::binary);
  std::string s(n, '\0');
  in.read(s.data(), std::streamsize(n));
  s.resize(size_t(in.gcount()));
  return s;
}

} // namespace

namespace {

FileScan scanFileUnguarded(const fs::path& path, const LayoutLimits& limits) {
  ensureDicomCodecsRegistered();
  std::error_code ec;
  const auto fileSize = fs::file_size(path, ec);
  if (ec) return problem(path, "cannot be read (" + ec.message() + ").");
  if (fileSize == 0) return problem(path, "is empty.");

  const std::string h = head(path, 132);
  const bool hasPreamble = h.size() == 132 && h.compare(128, 4, "DICM") == 0;
  if (h.size() >= 2 && (unsigned char)h[0] == 0x1f && (unsigned char)h[1] == 0x8b)
    return problem(path, "is gzip-compressed, not DICOM; decompress it first.");
  if (!hasPreamble) {
    // A bare data set (no preamble, no meta) starts with a group 0008 or
    // 0002 tag in little endian; anything else is not DICOM (text, images).
    auto at = [&](size_t k) { return k < h.size() ? (unsigned char)h[k] : 0xffu; };
    const bool littleEndian = at(1) == 0x00 && (at(0) == 0x08 || at(0) == 0x02);
    const bool bigEndian = at(0) == 0x00 && (at(1) == 0x08 || at(1) == 0x02);
    if (!littleEndian && !bigEndian && at(1) == 0x08 && at(2) == 0x00)
      return problem(path, "has a stray byte before its first DICOM element (a damaged data set without preamble); not read.");
    if (!littleEndian && !bigEndian) return problem(path, "is not a DICOM file (no DICM marker at byte 128 and no DICOM data set at its start).");
  }

  DcmFileFormat ff;
  OFCondition st = loadDicomFile(ff, path, kScanMaxReadLength);
  if (isGuardRefusal(st)) return problem(path, std::string(st.text()) + ".");
  if (isDirectoryRefusal(st)) {
    FileScan f;
    f.isDicomDir = true;
    f.problem = FileProblem{path, "is a DICOMDIR (a directory index); skipped, the files it lists are scanned directly."};
    return f;
  }
  if (st == EC_StreamNotifyClient || st == EC_PrematureSequDelimitationItem || st == EC_ItemEnd)
    return problem(path, std::string("is truncated or damaged: it ends before its last element is complete (DCMTK: ") + st.text() + ").");
  if (st.bad()) return problem(path, std::string("is not a readable DICOM file (DCMTK: ") + st.text() + ").");
  DcmDataset* ds = ff.getDataset();
  DcmMetaInfo* meta = ff.getMetaInfo();

  const std::string mediaClass = str(meta, DCM_MediaStorageSOPClassUID);
  if (mediaClass == UID_MediaStorageDirectoryStorage || ds->tagExists(DCM_DirectoryRecordSequence)) {
    FileScan f;
    f.isDicomDir = true;
    f.problem = FileProblem{path, "is a DICOMDIR (a directory index); skipped, the files it lists are scanned directly."};
    return f;
  }

  ImageRecord base;
  base.path = path;
  base.sopClassUid = str(ds, DCM_SOPClassUID);
  if (base.sopClassUid.empty()) base.sopClassUid = mediaClass;  // some real files keep it in the meta only
  base.sopInstanceUid = str(ds, DCM_SOPInstanceUID);
  if (base.sopInstanceUid.empty()) base.sopInstanceUid = str(meta, DCM_MediaStorageSOPInstanceUID);
  base.studyInstanceUid = str(ds, DCM_StudyInstanceUID);
  base.seriesInstanceUid = str(ds, DCM_SeriesInstanceUID);
  base.seriesDescription = str(ds, DCM_SeriesDescription);
  base.modality = str(ds, DCM_Modality);
  base.seriesNumber = intValue(ds, DCM_SeriesNumber);
  base.instanceNumber = intValue(ds, DCM_InstanceNumber);
  base.cardiacNumberOfImages = intValue(ds, DCM_CardiacNumberOfImages);

  DcmElement* pixel = nullptr;
  if (ds->findAndGetElement(DCM_PixelData, pixel).bad() || !pixel) {
    if (ds->tagExists(DCM_FloatPixelData) || ds->tagExists(DCM_DoubleFloatPixelData))
      return problem(path, "holds floating-point pixel data, which a CMR cine does not use; not supported.");
    const std::string cls = base.sopClassUid.empty() ? std::string("object of unknown SOP class") : uidName(base.sopClassUid);
    return problem(path, "is a " + cls + " without Pixel Data (7FE0,0010), not an image.");
  }

  PixelFormat& pf = base.format;
  pf.rows = u16(ds, DCM_Rows).value_or(0);
  pf.columns = u16(ds, DCM_Columns).value_or(0);
  pf.samplesPerPixel = u16(ds, DCM_SamplesPerPixel).value_or(1);
  pf.bitsAllocated = u16(ds, DCM_BitsAllocated).value_or(0);
  pf.bitsStored = u16(ds, DCM_BitsStored).value_or(pf.bitsAllocated);
  pf.highBit = u16(ds, DCM_HighBit).value_or(pf.bitsStored - 1);
  pf.pixelSigned = u16(ds, DCM_PixelRepresentation).value_or(0) == 1;
  pf.photometric = str(ds, DCM_PhotometricInterpretation);
  long frames = 1;
  if (ds->tagExistsWithValue(DCM_NumberOfFrames)) {
    // An IS of digits only (PS3.5 6.2): "3.5" or "many" frames is no count.
    std::string text = str(ds, DCM_NumberOfFrames);
    while (!text.empty() && text.back() == ' ') text.pop_back();
    while (!text.empty() && text.front() == ' ') text.erase(0, 1);
    const bool digits = !text.empty() && text.size() <= 12 &&
                        text.find_first_not_of("0123456789", text[0] == '+' || text[0] == '-' ? 1 : 0) == std::string::npos &&
                        text.find_first_of("0123456789") != std::string::npos;
    if (!digits) return problem(path, "has a Number of Frames (0028,0008) of '" + text.substr(0, 20) + "', which is not a whole number.");
    frames = std::stol(text);
  }

  if (pf.rows <= 0 || pf.columns <= 0)
    return problem(path, "has " + std::to_string(pf.rows) + " Rows and " + std::to_string(pf.columns) + " Columns; an image needs at least one of each.");
  if (pf.rows > kMaxDimension || pf.columns > kMaxDimension || frames < 1 || frames > kMaxFrames)
    return problem(path, "declares " + std::to_string(pf.columns) + " x " + std::to_string(pf.rows) + " pixels x " +
                             std::to_string(frames) + " frames, outside what an MR image can be (at most " +
                             std::to_string(kMaxDimension) + " pixels a side, " + std::to_string(kMaxFrames) + " frames).");
  if (pf.bitsAllocated != 8 && pf.bitsAllocated != 16 && pf.bitsAllocated != 32)
    return problem(path, "has Bits Allocated " + std::to_string(pf.bitsAllocated) + "; only 8, 16 and 32 are supported.");
  if (pf.bitsStored < 1 || pf.bitsStored > pf.bitsAllocated)
    return problem(path, "has Bits Stored " + std::to_string(pf.bitsStored) + " outside 1.." + std::to_string(pf.bitsAllocated) + ".");
  if (pf.highBit < pf.bitsStored - 1 || pf.highBit >= pf.bitsAllocated)
    return problem(path, "has High Bit " + std::to_string(pf.highBit) + ", which does not fit Bits Stored " + std::to_string(pf.bitsStored) +
                             " in Bits Allocated " + std::to_string(pf.bitsAllocated) + ".");
  pf.numberOfFrames = int(frames);

  const long double frameBytes = (long double)pf.rows * pf.columns * pf.samplesPerPixel * (pf.bitsAllocated / 8);
  const long double needed = frameBytes * frames;
  if (needed * (4.0L / (pf.bitsAllocated / 8)) > (long double)limits.maxVoxelBytes)
    return problem(path, "declares " + std::to_string(pf.columns) + " x " + std::to_string(pf.rows) + " x " + std::to_string(frames) +
                             " frames (" + humanBytes(needed) + " of pixels), more than the import limit.");

  DcmXfer xfer(ds->getOriginalXfer());
  pf.transferSyntaxUid = xfer.getXferID();
  pf.transferSyntaxName = xfer.getXferName();
  pf.encapsulated = xfer.isEncapsulated();
  if (pf.encapsulated) {
    if (!DcmCodecList::canChangeCoding(ds->getOriginalXfer(), EXS_LittleEndianExplicit))
      return problem(path, "uses the " + pf.transferSyntaxName + " transfer syntax, which this build's DCMTK cannot decode.");
  } else {
    const Uint32 len = pixel->getLength();
    pf.pixelDataBytes = len;
    if ((long double)len < needed)
      return problem(path, "has " + std::to_string(len) + " bytes of Pixel Data where " + std::to_string(pf.columns) + " x " +
                               std::to_string(pf.rows) + " x " + std::to_string(frames) + " frames of " +
                               std::to_string(pf.bitsAllocated) + " bits need " + std::to_string((unsigned long long)needed) + ".");
    // A truncated file may still declare the full length: the value must fit
    // in the file (deflated files are smaller than their content).
    if (ds->getOriginalXfer() != EXS_DeflatedLittleEndianExplicit && (long double)fileSize < needed)
      return problem(path, "is truncated: its Pixel Data needs " + std::to_string((unsigned long long)needed) +
                               " bytes but the file has only " + std::to_string(fileSize) + ".");
  }

  // Image-plane attributes: classic top-level tags, overridden per frame by
  // the enhanced functional groups where present. Some classic files carry a
  // stray one-item Per-frame Functional Groups Sequence (OsiriX exports of
  // Sunnybrook do), so the groups are a per-field override, not a mode.
  DcmItem* shared = nullptr;
  if (ds->tagExists(DCM_SharedFunctionalGroupsSequence)) ds->findAndGetSequenceItem(DCM_SharedFunctionalGroupsSequence, shared, 0);
  DcmSequenceOfItems* perFrameSeq = nullptr;
  if (ds->tagExists(DCM_PerFrameFunctionalGroupsSequence)) ds->findAndGetSequence(DCM_PerFrameFunctionalGroupsSequence, perFrameSeq);
  const unsigned long items = perFrameSeq ? perFrameSeq->card() : 0;
  if (frames > 1 && items != 0 && items != (unsigned long)frames)
    return problem(path, "is a multi-frame image with " + std::to_string(frames) + " frames but " + std::to_string(items) +
                             " items in its Per-frame Functional Groups Sequence (5200,9230).");

  ImageRecord classic = base;
  classic.pixelSpacingMm = vec<2>(ds, DCM_PixelSpacing);
  classic.orientation = vec<6>(ds, DCM_ImageOrientationPatient);
  classic.positionMm = vec<3>(ds, DCM_ImagePositionPatient);
  classic.sliceThicknessMm = f64(ds, DCM_SliceThickness);
  classic.spacingBetweenSlicesMm = f64(ds, DCM_SpacingBetweenSlices);
  classic.triggerTimeMs = f64(ds, DCM_TriggerTime);
  if (!classic.triggerTimeMs) classic.triggerTimeMs = f64(ds, DCM_NominalCardiacTriggerDelayTime);
  classic.rescaleSlope = f64(ds, DCM_RescaleSlope).value_or(1.0);
  classic.rescaleIntercept = f64(ds, DCM_RescaleIntercept).value_or(0.0);
  const auto frameTime = f64(ds, DCM_FrameTime);

  FileScan out;
  for (long f = 0; f < frames; ++f) {
    ImageRecord r = classic;
    r.frameIndex = int(f);
    DcmItem* pfItem = items == (unsigned long)frames ? perFrameSeq->getItem(f) : nullptr;
    bool frameTimed = false;
    if (DcmItem* g = group(pfItem, shared, DCM_PixelMeasuresSequence)) {
      if (auto v = vec<2>(g, DCM_PixelSpacing)) r.pixelSpacingMm = v;
      if (auto v = f64(g, DCM_SliceThickness)) r.sliceThicknessMm = v;
      if (auto v = f64(g, DCM_SpacingBetweenSlices)) r.spacingBetweenSlicesMm = v;
    }
    if (DcmItem* g = group(pfItem, shared, DCM_PlanePositionSequence))
      if (auto v = vec<3>(g, DCM_ImagePositionPatient)) r.positionMm = v;
    if (DcmItem* g = group(pfItem, shared, DCM_PlaneOrientationSequence))
      if (auto v = vec<6>(g, DCM_ImageOrientationPatient)) r.orientation = v;
    if (DcmItem* g = group(pfItem, shared, DCM_CardiacSynchronizationSequence))
      if (auto v = f64(g, DCM_NominalCardiacTriggerDelayTime)) r.triggerTimeMs = v, frameTimed = true;
    if (DcmItem* g = group(pfItem, shared, DCM_FrameContentSequence))
      if (auto v = intValue(g, DCM_TemporalPositionIndex)) r.temporalPositionIndex = v, frameTimed = true;
    if (DcmItem* g = group(pfItem, shared, DCM_PixelValueTransformationSequence)) {
      if (auto v = f64(g, DCM_RescaleSlope)) r.rescaleSlope = *v;
      if (auto v = f64(g, DCM_RescaleIntercept)) r.rescaleIntercept = *v;
    }
    if (frames > 1 && !frameTimed) {
      // Classic multi-frame without per-frame timing (e.g. a single-slice cine
      // in one file): frames are in time order, Frame Time (0018,1063) apart.
      r.temporalPositionIndex = int(f + 1);
      r.triggerTimeMs.reset();
      if (frameTime) r.triggerTimeMs = classic.triggerTimeMs.value_or(0.0) + *frameTime * double(f);
    }
    out.images.push_back(std::move(r));
  }
  for (auto& r : out.images) {
    if (!(std::isfinite(r.rescaleSlope) && r.rescaleSlope != 0.0))
      return problem(path, "has a Rescale Slope of 0 or not a number.");
    // The stored values' whole range through the rescale must stay a number a float holds.
    const double largest = std::ldexp(1.0, std::min<int>(r.format.bitsStored, 32));
    if (!std::isfinite(r.rescaleIntercept) || std::fabs(r.rescaleSlope) * largest + std::fabs(r.rescaleIntercept) > 1e37) {
      char b[160];
      std::snprintf(b, sizeof b, "has a Rescale Slope of %g and Intercept of %g, which take its pixel values past what can be computed with.", r.rescaleSlope,
                    r.rescaleIntercept);
      return problem(path, b);
    }
  }

  // Identity strings are read only to keep them out of what we show.
  const std::string name = str(ds, DCM_PatientName), id = str(ds, DCM_PatientID), dob = str(ds, DCM_PatientBirthDate);
  const bool identity = (!name.empty() || !id.empty()) && str(ds, DCM_PatientIdentityRemoved) != "YES";
  for (auto& r : out.images) {
    r.seriesDescription = withholdIdentity(r.seriesDescription, name, id, dob);
    r.carriesIdentity = identity;
  }
  return out;
}

// Two files with the same bytes (a second copy of one instance).
bool sameBytes(const fs::path& a, const fs::path& b) {
  std::error_code ec;
  if (fs::file_size(a, ec) != fs::file_size(b, ec) || ec) return false;
  std::ifstream x(a, std::ios::binary), y(b, std::ios::binary);
  std::array<char, 65536> bx, by;
  while (x && y) {
    x.read(bx.data(), bx.size());
    y.read(by.data(), by.size());
    if (x.gcount() != y.gcount() || std::memcmp(bx.data(), by.data(), std::size_t(x.gcount())) != 0) return false;
  }
  return x.eof() && y.eof();
}

} // namespace

// DCMTK can throw while it reads a malformed data set; the file is refused.
FileScan scanFile(const fs::path& path, const LayoutLimits& limits) {
  try {
    return scanFileUnguarded(path, limits);
  } catch (const std::exception& e) {
    return problem(path, std::string("is not a readable DICOM file (DCMTK: the parser gave up: ") + e.what() + ").");
  }
}

namespace {

// `text` through `withhold` with the patient name, ID and birth date of
// `file`; `text` itself when the file cannot be read.
// The patient name, ID and birth date of `file`, as far as it could be read:
// a file cut short or damaged further on still holds its patient module.
bool readIdentity(const fs::path& file, std::string& name, std::string& id, std::string& birthDate) {
  try {
    ensureDicomCodecsRegistered();  // which also quiets DCMTK's log
    DcmFileFormat ff;
    loadDicomFile(ff, file, kScanMaxReadLength);
    DcmDataset* ds = ff.getDataset();
    if (!ds) return false;
    name = str(ds, DCM_PatientName), id = str(ds, DCM_PatientID), birthDate = str(ds, DCM_PatientBirthDate);
    return !name.empty() || !id.empty() || !birthDate.empty();
  } catch (const std::exception&) {
    return false;
  }
}

template <class Withhold>
std::string withIdentityOf(const fs::path& file, const std::string& text, Withhold withhold) {
  std::string name, id, birthDate;
  return readIdentity(file, name, id, birthDate) ? withhold(text, name, id, birthDate) : text;
}

} // namespace

std::string withholdIdentityOf(const fs::path& file, const std::string& text) { return withIdentityOf(file, text, withholdIdentity); }

std::string withholdIdentityWithinOf(const fs::path& file, const std::string& sentence) { return withIdentityOf(file, sentence, withholdIdentityWithin); }

void IdentityWithholder::read() const {
  read_ = true;
  const ScanResult& scan = scan_;
  auto add = [&](const fs::path& file) {
    Identity i;
    if (!readIdentity(file, i.name, i.id, i.birthDate)) return false;
    if (std::none_of(identities_.begin(), identities_.end(),
                     [&](const Identity& o) { return o.name == i.name && o.id == i.id && o.birthDate == i.birthDate; }))
      identities_.push_back(std::move(i));
    return true;
  };
  for (const auto& s : scan.series)
    if (!s.images.empty()) add(s.images.front().path);
  // Refused files, damaged past their patient module, may be of a patient
  // no series holds (a study whose every file is cut short): in each folder,
  // the first that still tells whose it is (a README or a thumbnail beside
  // them tells nothing), up to 256 files read in all.
  std::set<fs::path> told;
  int reads = 0;
  for (const auto& p : scan.problems) {
    if (reads >= 256) break;
    if (told.count(p.path.parent_path())) continue;
    ++reads;
    if (add(p.path)) told.insert(p.path.parent_path());
  }
}

std::string IdentityWithholder::operator()(const std::string& sentence) const {
  if (!read_) read();
  std::string s = sentence;
  for (const auto& i : identities_) s = withholdIdentityWithin(s, i.name, i.id, i.birthDate);
  return s;
}

bool SeriesScan::hasMember(const SeriesScan& s) const {
  return std::find(stackOf.begin(), stackOf.end(), s.seriesInstanceUid) != stackOf.end();
}

std::string seriesLabel(const SeriesScan& s) {
  if (!s.isStack()) return s.seriesNumber ? std::to_string(*s.seriesNumber) : "-";
  std::vector<int> numbers;
  for (const auto& n : s.stackNumbers)
    if (n) numbers.push_back(*n);
  if (numbers.size() != s.stackNumbers.size()) return "-";
  // Runs of consecutive numbers: "100-111", or "100-104,106-111,200" when a slice was acquired again.
  std::sort(numbers.begin(), numbers.end());
  std::string label;
  for (std::size_t k = 0; k < numbers.size();) {
    std::size_t end = k + 1;
    while (end < numbers.size() && numbers[end] == numbers[end - 1] + 1) ++end;
    label += (label.empty() ? "" : ",") + std::to_string(numbers[k]) + (end - k > 1 ? "-" + std::to_string(numbers[end - 1]) : "");
    k = end;
  }
  return label;
}

std::string seriesName(const SeriesScan& s) {
  if (!s.isStack()) return "series " + (s.seriesNumber ? std::to_string(*s.seriesNumber) : s.seriesInstanceUid);
  const std::string label = seriesLabel(s);
  return label == "-" ? "the stack of " + std::to_string(s.stackOf.size()) + " series" : "the stack of series " + label;
}

const SeriesScan* ScanResult::bestCine() const {
  const SeriesScan* best = nullptr;
  for (const auto& s : series) {
    if (!s.layout.usable) continue;
    if (!best || s.images.size() > best->images.size()) best = &s;
  }
  return best;
}

const SeriesScan* ScanResult::find(const std::string& key) const {
  for (const auto& s : series)
    if (s.seriesInstanceUid == key || (s.seriesNumber && std::to_string(*s.seriesNumber) == key) || (s.isStack() && key != "-" && seriesLabel(s) == key))
      return &s;
  return nullptr;
}

namespace {

// Single-slice cine series of one study, in one orientation, with one matrix,
// pixel spacing and phase count, at three or more positions: a short-axis
// stack stored one series per slice (one breath-hold each), as many scanners
// do. (Two parallel single slices are as often a long-axis view taken again
// as a stack.) The Frame of Reference UID is not compared: real series carry
// one per slice even inside one series (both shared Sunnybrook series do),
// and the layout checks the geometry itself (slices stacked along the
// normal, evenly spaced). Two at one position (a slice acquired again): the
// higher series number is taken, and the stack says so; without numbers to
// tell which is later, the stack is not one, and says why.
std::vector<SeriesScan> gatherStacks(const std::vector<SeriesScan>& series, const LayoutLimits& limits) {
  auto candidate = [](const SeriesScan& s) {
    return s.layout.usable && s.layout.slicePositions == 1 && s.layout.phases >= 2 && !s.images.empty() && !s.images.front().studyInstanceUid.empty();
  };
  auto together = [](const SeriesScan& a, const SeriesScan& b) {
    const CineLayout &la = a.layout, &lb = b.layout;
    if (a.images.front().studyInstanceUid != b.images.front().studyInstanceUid || a.modality != b.modality || la.rows != lb.rows ||
        la.columns != lb.columns || la.phases != lb.phases)
      return false;
    for (int k = 0; k < 6; ++k)
      if (std::abs(la.orientation[size_t(k)] - lb.orientation[size_t(k)]) > kOrientationTolerance) return false;
    for (int k = 0; k < 2; ++k)
      if (std::abs(la.pixelSpacingMm[size_t(k)] - lb.pixelSpacingMm[size_t(k)]) > kPixelSpacingRelTolerance * la.pixelSpacingMm[size_t(k)]) return false;
    return true;
  };
  std::vector<std::vector<const SeriesScan*>> groups;
  for (const auto& s : series) {
    if (!candidate(s)) continue;
    auto g = std::find_if(groups.begin(), groups.end(), [&](const auto& members) { return together(*members.front(), s); });
    if (g == groups.end()) groups.push_back({&s});
    else g->push_back(&s);
  }
  std::vector<SeriesScan> stacks;
  for (auto& members : groups) {
    // Along the first member's normal; then runs of one position, as the layout forms them.
    const auto& n = members.front()->layout.normal;
    auto along = [&](const SeriesScan* s) {
      const auto& p = *s->images.front().positionMm;
      return p[0] * n[0] + p[1] * n[1] + p[2] * n[2];
    };
    std::stable_sort(members.begin(), members.end(), [&](const SeriesScan* a, const SeriesScan* b) { return along(a) < along(b); });
    std::vector<const SeriesScan*> kept;
    std::vector<std::string> notes;
    std::string problem;
    for (std::size_t k = 0; k < members.size();) {
      std::size_t end = k + 1;
      while (end < members.size() && along(members[end]) - along(members[end - 1]) <= kSamePositionToleranceMm) ++end;
      // The highest series number of the run is the later take; a member
      // without a number, or the highest held twice, leaves it undecided.
      const SeriesScan* later = members[k];
      const SeriesScan* undecided = nullptr;  // the member that could be the later one too
      if (end - k > 1) {
        for (std::size_t j = k; j < end; ++j)
          if (!members[j]->seriesNumber) undecided = members[j];
        for (std::size_t j = k + 1; j < end && !undecided; ++j)
          if (*members[j]->seriesNumber > *later->seriesNumber) later = members[j];
        for (std::size_t j = k; j < end && !undecided; ++j)
          if (members[j] != later && *members[j]->seriesNumber == *later->seriesNumber) undecided = members[j];
      }
      if (undecided && problem.empty()) {
        const SeriesScan* other = undecided != members[k] ? members[k] : members[k + 1];
        problem = seriesName(*other) + " and " + seriesName(*undecided) +
                  " are at one slice position, and their series numbers do not tell which was acquired later.";
      }
      for (std::size_t j = k; j < end && !undecided; ++j)
        if (members[j] != later)
          notes.push_back(seriesName(*members[j]) + " is at the slice position of " + seriesName(*later) + ", a later acquisition, and was left out.");
      kept.push_back(later);
      k = end;
    }
    if (kept.size() < 3) continue;
    SeriesScan st;
    const SeriesScan& first = *kept.front();
    std::string key;
    for (const SeriesScan* m : kept) {
      st.stackOf.push_back(m->seriesInstanceUid);
      st.stackNumbers.push_back(m->seriesNumber);
      key += m->seriesInstanceUid + "\n";
      for (const auto& f : m->folders)
        if (std::find(st.folders.begin(), st.folders.end(), f) == st.folders.end()) st.folders.push_back(f);
      st.images.insert(st.images.end(), m->images.begin(), m->images.end());
      st.fileCount += m->fileCount;
      st.carriesIdentity = st.carriesIdentity || m->carriesIdentity;
    }
    char hex[17];
    std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(fnv1a(key)));
    st.seriesInstanceUid = std::string("stack-") + hex;
    st.studyLabel = first.studyLabel;
    st.description = first.description;
    st.modality = first.modality;
    st.sopClassName = first.sopClassName;
    st.transferSyntaxName = first.transferSyntaxName;
    st.layout = analyseCine(st.images, limits);
    if (!problem.empty()) {
      st.layout.usable = false;
      st.layout.problem = problem;
    }
    for (auto& note : notes) st.layout.warnings.push_back(std::move(note));
    stacks.push_back(std::move(st));
  }
  return stacks;
}

} // namespace

ScanResult scanPath(const fs::path& root, Progress& progress, const ScanOptions& options) {
  ScanResult result;
  result.root = root;
  std::error_code ec;
  std::vector<fs::path> files;
  if (fs::is_regular_file(root, ec)) {
    files.push_back(root);
  } else if (fs::is_directory(root, ec)) {
    // Symlinks are not followed (no cycles); unreadable folders are skipped,
    // and so are hidden entries below the root (a retrieval still under way
    // or left by a crash, editor and system leftovers).
    for (auto it = fs::recursive_directory_iterator(root, fs::directory_options::skip_permission_denied, ec);
         !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
      if (it->path().filename().string().rfind('.', 0) == 0) {
        if (it->is_directory(ec)) it.disable_recursion_pending();
        continue;
      }
      if (it->is_regular_file(ec)) files.push_back(it->path());
      if (files.size() > options.maxFiles)
        throw ImportError(root.string() + " holds more than " + std::to_string(options.maxFiles) + " files; scan a smaller folder.");
    }
  } else {
    throw ImportError(root.string() + " is neither a folder nor a file that can be read.");
  }
  std::sort(files.begin(), files.end());

  std::map<std::string, SeriesScan> bySeries;
  std::map<std::string, fs::path> seenInstances;
  for (size_t i = 0; i < files.size(); ++i) {
    progress.checkCancelled();
    if (i % 16 == 0) progress.report(double(i) / double(files.size()), "reading headers: file " + std::to_string(i + 1) + " of " + std::to_string(files.size()));
    FileScan fsn = scanFile(files[i], options.limits);
    ++result.filesExamined;
    if (fsn.isDicomDir) {
      result.skipped.push_back(*fsn.problem);
      continue;
    }
    if (fsn.problem) {
      result.problems.push_back(*fsn.problem);
      continue;
    }
    const ImageRecord& r0 = fsn.images.front();
    if (r0.seriesInstanceUid.empty()) {
      result.problems.push_back({files[i], "has no Series Instance UID (0020,000E), so it cannot be grouped into a series."});
      continue;
    }
    if (!r0.sopInstanceUid.empty()) {
      auto [it, fresh] = seenInstances.emplace(r0.sopInstanceUid, files[i]);
      if (!fresh) {
        if (sameBytes(files[i], it->second))
          result.skipped.push_back({files[i], "is a second copy of " + it->second.string() + " (same SOP Instance UID); skipped."});
        else
          result.problems.push_back({files[i], "carries the SOP Instance UID of " + it->second.string() +
                                                   " but different content, so one of the two is not the image its UID names; not read."});
        continue;
      }
    }
    SeriesScan& s = bySeries[r0.seriesInstanceUid];
    if (s.images.empty()) {
      s.seriesInstanceUid = r0.seriesInstanceUid;
      s.studyLabel = studyLabelFromUid(r0.studyInstanceUid.empty() ? r0.seriesInstanceUid : r0.studyInstanceUid);
      s.description = r0.seriesDescription;
      s.modality = r0.modality;
      s.seriesNumber = r0.seriesNumber;
      s.sopClassName = uidName(r0.sopClassUid);
      s.transferSyntaxName = r0.format.transferSyntaxName;
    }
    const fs::path folder = files[i].parent_path();
    if (std::find(s.folders.begin(), s.folders.end(), folder) == s.folders.end()) s.folders.push_back(folder);
    ++s.fileCount;
    for (auto& r : fsn.images) {
      s.carriesIdentity = s.carriesIdentity || r.carriesIdentity;
      s.images.push_back(std::move(r));
    }
  }
  progress.report(1.0, "analysing series");

  for (auto& [uid, s] : bySeries) {
    // Content order (instance number, then trigger time, position and frame),
    // not the order of the file names: the layout takes its reference
    // geometry from the first image, so a renamed or retrieved copy of a
    // series gives the same geometry.
    std::stable_sort(s.images.begin(), s.images.end(), [](const ImageRecord& a, const ImageRecord& b) {
      constexpr int none = std::numeric_limits<int>::max();
      constexpr double never = std::numeric_limits<double>::max();
      const std::array<double, 3> far{never, never, never};
      return std::make_tuple(a.instanceNumber.value_or(none), a.triggerTimeMs.value_or(never), a.positionMm.value_or(far), a.frameIndex) <
             std::make_tuple(b.instanceNumber.value_or(none), b.triggerTimeMs.value_or(never), b.positionMm.value_or(far), b.frameIndex);
    });
    s.layout = analyseCine(s.images, options.limits);
    result.series.push_back(std::move(s));
  }
  std::stable_sort(result.series.begin(), result.series.end(), [](const SeriesScan& a, const SeriesScan& b) {
    return a.seriesNumber.value_or(1 << 30) < b.seriesNumber.value_or(1 << 30);
  });
  for (auto& st : gatherStacks(result.series, options.limits)) result.series.push_back(std::move(st));
  return result;
}

} // namespace motiontf::dicom
