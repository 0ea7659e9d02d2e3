#include "Anonymiser.h"

#include "AtomicFile.h"
#include "DicomCodecs.h"
#include "DicomFileRead.h"
#include "DicomValues.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dcdeftag.h>
#include <dcmtk/dcmdata/dcfilefo.h>
#include <dcmtk/dcmdata/dcitem.h>
#include <dcmtk/dcmdata/dcsequen.h>
#include <dcmtk/dcmdata/dcvrui.h>

#include <nlohmann/json.hpp>
#include <openssl/evp.h>
#include <openssl/hmac.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <stdexcept>
#include <vector>

namespace fs = std::filesystem;

namespace motiontf::dicom {

// LO: at most 64 characters.
const char* const Anonymiser::kMethod = "motiontf: PS3.15 Annex E basic confidentiality profile";

namespace {

using Tag = std::pair<Uint16, Uint16>;

// PS3.15 Table E.1-1, the basic profile's column: attributes emptied (Z; D
// where a type 1 value must stay, here the patient's pseudonym) ...
const std::set<Tag> kEmptied = {
    {0x0008, 0x0020}, {0x0008, 0x0023}, {0x0008, 0x0030}, {0x0008, 0x0033}, {0x0008, 0x0050}, {0x0008, 0x0090},
    {0x0010, 0x0030}, {0x0010, 0x0040}, {0x0020, 0x0010}, {0x0070, 0x0084},
};
// ... and removed (X).
const std::set<Tag> kRemoved = {
    // dates and times of the series, acquisition and instance
    {0x0008, 0x0012}, {0x0008, 0x0013}, {0x0008, 0x0015}, {0x0008, 0x0021}, {0x0008, 0x0022}, {0x0008, 0x0024}, {0x0008, 0x0025},
    {0x0008, 0x002A}, {0x0008, 0x0031}, {0x0008, 0x0032}, {0x0008, 0x0034}, {0x0008, 0x0035}, {0x0008, 0x0201},
    // institution, staff, station, descriptions, references to patient and study records
    {0x0008, 0x0080}, {0x0008, 0x0081}, {0x0008, 0x0082}, {0x0008, 0x0092}, {0x0008, 0x0094}, {0x0008, 0x0096}, {0x0008, 0x1010},
    {0x0008, 0x1030}, {0x0008, 0x103E}, {0x0008, 0x1040}, {0x0008, 0x1048}, {0x0008, 0x1049}, {0x0008, 0x1050}, {0x0008, 0x1052},
    {0x0008, 0x1060}, {0x0008, 0x1062}, {0x0008, 0x1070}, {0x0008, 0x1072}, {0x0008, 0x1080}, {0x0008, 0x1084}, {0x0008, 0x1110},
    {0x0008, 0x1111}, {0x0008, 0x1120}, {0x0008, 0x2111}, {0x0008, 0x4000},
    // patient
    {0x0010, 0x0021}, {0x0010, 0x0032}, {0x0010, 0x0050}, {0x0010, 0x0101}, {0x0010, 0x0102}, {0x0010, 0x1000}, {0x0010, 0x1001},
    {0x0010, 0x1002}, {0x0010, 0x1005}, {0x0010, 0x1010}, {0x0010, 0x1020}, {0x0010, 0x1030}, {0x0010, 0x1040}, {0x0010, 0x1050},
    {0x0010, 0x1060}, {0x0010, 0x1080}, {0x0010, 0x1081}, {0x0010, 0x1090}, {0x0010, 0x2000}, {0x0010, 0x2110}, {0x0010, 0x2150},
    {0x0010, 0x2152}, {0x0010, 0x2154}, {0x0010, 0x2160}, {0x0010, 0x2180}, {0x0010, 0x21A0}, {0x0010, 0x21B0}, {0x0010, 0x21C0},
    {0x0010, 0x21D0}, {0x0010, 0x21F0}, {0x0010, 0x2203}, {0x0010, 0x2297}, {0x0010, 0x2299}, {0x0010, 0x4000},
    // dates and times of capture, contrast and calibration
    {0x0018, 0x1012}, {0x0018, 0x1014}, {0x0018, 0x1042}, {0x0018, 0x1043}, {0x0018, 0x1200}, {0x0018, 0x1201},
    // devices and acquisition text
    {0x0018, 0x1000}, {0x0018, 0x1004}, {0x0018, 0x1005}, {0x0018, 0x1007}, {0x0018, 0x1008}, {0x0018, 0x1030}, {0x0018, 0x1400},
    {0x0018, 0x4000}, {0x0018, 0x700A}, {0x0018, 0x9424}, {0x0018, 0xA003},
    {0x0020, 0x3401}, {0x0020, 0x3404}, {0x0020, 0x3406}, {0x0020, 0x4000}, {0x0020, 0x9158}, {0x0028, 0x4000},
    // requests, scheduling, visits
    {0x0032, 0x0012}, {0x0032, 0x1020}, {0x0032, 0x1021}, {0x0032, 0x1030}, {0x0032, 0x1032}, {0x0032, 0x1033}, {0x0032, 0x1060},
    {0x0032, 0x1070}, {0x0032, 0x4000}, {0x0038, 0x0004}, {0x0038, 0x0010}, {0x0038, 0x0011}, {0x0038, 0x001E}, {0x0038, 0x0020},
    {0x0038, 0x0021}, {0x0038, 0x0040}, {0x0038, 0x0050}, {0x0038, 0x0060}, {0x0038, 0x0061}, {0x0038, 0x0062}, {0x0038, 0x0300},
    {0x0038, 0x0400}, {0x0038, 0x0500}, {0x0038, 0x4000},
    {0x0040, 0x0001}, {0x0040, 0x0002}, {0x0040, 0x0003}, {0x0040, 0x0004}, {0x0040, 0x0005}, {0x0040, 0x0006}, {0x0040, 0x0007},
    {0x0040, 0x000B}, {0x0040, 0x0010}, {0x0040, 0x0011}, {0x0040, 0x0012}, {0x0040, 0x0241}, {0x0040, 0x0242}, {0x0040, 0x0243},
    {0x0040, 0x0244}, {0x0040, 0x0245}, {0x0040, 0x0250}, {0x0040, 0x0251}, {0x0040, 0x0253}, {0x0040, 0x0254}, {0x0040, 0x0275},
    {0x0040, 0x0280}, {0x0040, 0x0555}, {0x0040, 0x1001}, {0x0040, 0x1004}, {0x0040, 0x1005}, {0x0040, 0x1010}, {0x0040, 0x1011},
    {0x0040, 0x1101}, {0x0040, 0x1102}, {0x0040, 0x1103}, {0x0040, 0x1400}, {0x0040, 0x2001}, {0x0040, 0x2008}, {0x0040, 0x2009},
    {0x0040, 0x2010}, {0x0040, 0x2016}, {0x0040, 0x2017}, {0x0040, 0x2400}, {0x0040, 0x3001}, {0x0040, 0xA027}, {0x0040, 0xA073},
    {0x0040, 0xA075}, {0x0040, 0xA078}, {0x0040, 0xA07A}, {0x0040, 0xA07C}, {0x0040, 0xA088}, {0x0040, 0xA123}, {0x0040, 0xA730},
    // signatures and the attributes a modification replaced
    {0x0400, 0x0100}, {0x0400, 0x0402}, {0x0400, 0x0403}, {0x0400, 0x0404}, {0x0400, 0x0550}, {0x0400, 0x0561},
};
// UIDs that name classes and syntaxes, not instances: kept.
const std::set<Tag> kClassUids = {
    {0x0002, 0x0002}, {0x0002, 0x0010}, {0x0002, 0x0012}, {0x0004, 0x1510}, {0x0004, 0x1512}, {0x0008, 0x0016},
    {0x0008, 0x001A}, {0x0008, 0x001B}, {0x0008, 0x0062}, {0x0008, 0x010C}, {0x0008, 0x0117}, {0x0008, 0x0118},
    {0x0008, 0x1150}, {0x0008, 0x3002}, {0x0400, 0x0010},
};

std::string random128Uid(std::mt19937_64& rng) {
  // 2.25.<the 128 bits as a decimal integer> (PS3.5 B.2)
  std::uint64_t hi = rng(), lo = rng();
  std::string digits;
  while (hi || lo) {
    // divide the 128-bit value by 10
    const unsigned __int128 v = (static_cast<unsigned __int128>(hi) << 64) | lo;
    digits.insert(digits.begin(), char('0' + int(v % 10)));
    const unsigned __int128 q = v / 10;
    hi = std::uint64_t(q >> 64), lo = std::uint64_t(q);
  }
  return "2.25." + (digits.empty() ? std::string("0") : digits);
}

std::string hex8(std::uint64_t v) {
  char b[17];
  std::snprintf(b, sizeof b, "%08llx", static_cast<unsigned long long>(v & 0xffffffffull));
  return b;
}

std::string text(DcmItem& item, const DcmTagKey& tag) { return textOf(item, tag); }

std::string hexOf(const unsigned char* bytes, std::size_t n) {
  static const char* digits = "0123456789abcdef";
  std::string s;
  for (std::size_t i = 0; i < n; ++i) s += digits[bytes[i] >> 4], s += digits[bytes[i] & 15];
  return s;
}

} // namespace

struct Anonymiser::Impl {
  fs::path mappingFile;
  // patients: keyed by HMAC-SHA-256 of the patient's ID under `key`, so that
  // the mapping file never holds an ID or a name.
  std::map<std::string, std::string> uids, patients;
  // 32 random bytes, hex: a new mapping's, replaced by a mapping file's own.
  // Not from the UIDs' generator: the key must not follow from them.
  std::string key = [] {
    std::random_device rd;
    unsigned char bytes[32];
    for (unsigned char& b : bytes) b = static_cast<unsigned char>(rd());
    return hexOf(bytes, sizeof bytes);
  }();
  std::mt19937_64 rng{[] {
    std::random_device rd;
    return (std::uint64_t(rd()) << 32) ^ rd();
  }()};
  std::string keyed(const std::string& id) const {
    unsigned char mac[EVP_MAX_MD_SIZE];
    unsigned int len = 0;
    if (!HMAC(EVP_sha256(), key.data(), int(key.size()), reinterpret_cast<const unsigned char*>(id.data()), id.size(), mac, &len))
      throw std::runtime_error("the anonymiser could not compute a keyed hash (OpenSSL's HMAC failed).");
    return hexOf(mac, len);
  }

  std::string uid(const std::string& old) {
    if (old.rfind("1.2.840.10008.", 0) == 0) return old;  // a DICOM-defined UID (a class or a well-known instance)
    auto [it, added] = uids.try_emplace(old);
    if (added) it->second = random128Uid(rng);
    return it->second;
  }
  std::string pseudonym(const std::string& id) {
    auto [it, added] = patients.try_emplace(keyed(id));
    if (added) it->second = "ANON-" + hex8(rng());
    return it->second;
  }

  void clean(DcmItem& item, int depth = 0) {
    for (long i = long(item.card()) - 1; i >= 0; --i) {
      DcmElement* e = item.getElement(unsigned(i));
      const DcmTag& tag = e->getTag();
      const Uint16 g = tag.getGroup(), el = tag.getElement();
      const Tag key{g, el};
      const bool overlayText = (g & 0xFF00) == 0x6000 && (g & 1) == 0 && (el == 0x3000 || el == 0x4000);
      const bool curve = (g & 0xFF00) == 0x5000 && (g & 1) == 0;
      if (tag.isPrivate() || tag.isPrivateReservation() || kRemoved.count(key) || overlayText || curve) {
        delete item.remove(e);
        continue;
      }
      // Inside sequences the patient's name and ID are emptied too (the top
      // level gets the pseudonym).
      const bool nestedPatient = depth > 0 && g == 0x0010 && (el == 0x0010 || el == 0x0020);
      if (kEmptied.count(key) || nestedPatient) {
        e->clear();
        continue;
      }
      if (e->ident() == EVR_SQ) {
        auto* sq = static_cast<DcmSequenceOfItems*>(e);
        for (unsigned long k = 0; k < sq->card(); ++k) clean(*sq->getItem(k), depth + 1);
        continue;
      }
      if (tag.getEVR() == EVR_UI || e->ident() == EVR_UI) {
        if (kClassUids.count(key)) continue;
        OFString v;
        if (e->getOFStringArray(v).bad() || v.empty()) continue;
        std::string in = v.c_str(), out;
        std::size_t p = 0;
        while (true) {  // values are separated by backslashes
          const std::size_t q = in.find('\\', p);
          std::string one = in.substr(p, q == std::string::npos ? std::string::npos : q - p);
          while (!one.empty() && (one.back() == ' ' || one.back() == '\0')) one.pop_back();
          if (!out.empty() || p > 0) out += '\\';
          out += one.empty() ? one : uid(one);
          if (q == std::string::npos) break;
          p = q + 1;
        }
        e->putString(out.c_str());
      }
    }
  }
};

Anonymiser::Anonymiser(fs::path mappingFile) : impl_(std::make_unique<Impl>()) {
  impl_->mappingFile = std::move(mappingFile);
  std::error_code ec;
  if (!impl_->mappingFile.empty() && fs::exists(impl_->mappingFile, ec)) {
    std::ifstream in(impl_->mappingFile);
    try {
      const auto j = nlohmann::json::parse(in);
      impl_->uids = j.at("uids").get<std::map<std::string, std::string>>();
      const auto patients = j.at("patients").get<std::map<std::string, std::string>>();
      if (j.contains("key")) {
        impl_->key = j.at("key").get<std::string>();
        if (impl_->key.size() != 64) throw std::runtime_error("key");
        impl_->patients = patients;
      } else {
        // A mapping without a key holds the IDs themselves: they are keyed
        // now (under the new key), and the next save() writes them so.
        for (const auto& [id, alias] : patients) impl_->patients[impl_->keyed(id)] = alias;
      }
    } catch (const std::exception&) {
      throw std::runtime_error(impl_->mappingFile.string() + " is not a mapping file written by motiontf anonymise.");
    }
  }
}

Anonymiser::~Anonymiser() = default;

void Anonymiser::apply(DcmDataset& ds) {
  std::string id = text(ds, DCM_PatientID);
  if (id.empty()) id = "name:" + text(ds, DCM_PatientName);
  const std::string alias = impl_->pseudonym(id);
  impl_->clean(ds);
  ds.putAndInsertOFStringArray(DCM_PatientName, alias.c_str());
  ds.putAndInsertOFStringArray(DCM_PatientID, alias.c_str());
  ds.putAndInsertOFStringArray(DCM_PatientIdentityRemoved, "YES");
  ds.putAndInsertOFStringArray(DCM_DeidentificationMethod, kMethod);
  ds.putAndInsertOFStringArray(DCM_LongitudinalTemporalInformationModified, "REMOVED");
  DcmItem* code = nullptr;
  ds.findOrCreateSequenceItem(DCM_DeidentificationMethodCodeSequence, code, -2);
  if (code) {
    code->putAndInsertOFStringArray(DCM_CodeValue, "113100");
    code->putAndInsertOFStringArray(DCM_CodingSchemeDesignator, "DCM");
    code->putAndInsertOFStringArray(DCM_CodeMeaning, "Basic Application Confidentiality Profile");
  }
}

void Anonymiser::save() const {
  if (impl_->mappingFile.empty()) return;
  const nlohmann::json j = {{"uids", impl_->uids}, {"patients", impl_->patients}, {"key", impl_->key}};
  writeFileAtomically(impl_->mappingFile, [&](const fs::path& tmp) {
    {
      std::ofstream touch(tmp);
    }
    // It re-identifies the data: readable by its owner only, before anything is in it.
    std::error_code ec;
    fs::permissions(tmp, fs::perms::owner_read | fs::perms::owner_write, ec);
    std::ofstream out(tmp);
    out << j.dump(1) << '\n';
    return bool(out) && !ec;
  });
}

std::size_t Anonymiser::anonymiseFolder(const fs::path& in, const fs::path& out, Progress& progress, std::vector<std::string>* leftOut) {
  ensureDicomCodecsRegistered();  // and DCMTK's parser warnings kept off stderr: left-out files are named below instead
  std::error_code ec;
  std::vector<fs::path> files;
  if (fs::is_regular_file(in, ec)) files.push_back(in);
  else if (fs::is_directory(in, ec))
    for (auto it = fs::recursive_directory_iterator(in, ec); !ec && it != fs::recursive_directory_iterator(); it.increment(ec))
      if (it->is_regular_file(ec)) files.push_back(it->path());
  if (ec || files.empty()) throw std::runtime_error(in.string() + ": no files to anonymise there.");
  std::sort(files.begin(), files.end());
  std::size_t written = 0;
  writeFolderAtomically(out, [&](const fs::path& tmp) {
    std::set<fs::path> used;
    for (std::size_t k = 0; k < files.size(); ++k) {
      progress.checkCancelled();
      progress.report(double(k) / double(files.size()), "anonymising: file " + std::to_string(k + 1) + " of " + std::to_string(files.size()));
      DcmFileFormat ff;
      if (const OFCondition c = loadDicomFile(ff, files[k], DCM_MaxReadLength); c.bad()) {  // not DICOM, or damaged
        if (leftOut) leftOut->push_back(files[k].string() + " (not a readable DICOM file: " + c.text() + ")");
        continue;
      }
      DcmDataset& ds = *ff.getDataset();
      if (text(ds, DCM_SOPInstanceUID).empty()) {  // not an instance (a DICOMDIR, say)
        if (leftOut) leftOut->push_back(files[k].string() + " (no SOP Instance UID: not an image instance)");
        continue;
      }
      const E_TransferSyntax xfer = ds.getOriginalXfer();
      apply(ds);
      const std::string series = text(ds, DCM_SeriesInstanceUID);
      std::string number = text(ds, DCM_SeriesNumber);
      const fs::path dir = tmp / ("series-" + (number.empty() ? std::string() : number + "-") + hex8(std::hash<std::string>{}(series)));
      fs::create_directories(dir, ec);
      fs::path file = dir / (hex8(std::hash<std::string>{}(text(ds, DCM_SOPInstanceUID))) + ".dcm");
      for (int n = 1; used.count(file); ++n) file = dir / (hex8(std::hash<std::string>{}(text(ds, DCM_SOPInstanceUID))) + "-" + std::to_string(n) + ".dcm");
      used.insert(file);
      const OFCondition c = ff.saveFile(file.c_str(), xfer == EXS_Unknown ? EXS_LittleEndianExplicit : xfer, EET_UndefinedLength, EGL_withoutGL,
                                        EPD_noChange, 0, 0, EWM_createNewMeta);
      if (c.bad()) throw std::runtime_error(file.string() + ": could not be written (" + std::string(c.text()) + ").");
      ++written;
    }
    if (written == 0) throw std::runtime_error(in.string() + ": no DICOM instance was found to anonymise.");
    save();  // before the folder appears: a mapping that cannot be written leaves no copy without it
  });
  progress.report(1, "anonymised " + std::to_string(written) + " files");
  return written;
}

} // namespace motiontf::dicom
