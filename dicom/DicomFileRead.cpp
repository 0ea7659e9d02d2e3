#include "DicomFileRead.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dcfilefo.h>
#include <dcmtk/dcmdata/dctag.h>
#include <zlib.h>

#include <array>
#include <cstring>
#include <exception>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

namespace motiontf::dicom {
namespace {

constexpr std::uint32_t kUndefinedLength = 0xffffffffu;
constexpr std::uint64_t kOpenEnded = std::numeric_limits<std::uint64_t>::max();
// A deflated data set inflating past this is a decompression bomb (DCMTK
// would hold all of it in memory); the largest import is 4 GiB of floats.
constexpr std::uint64_t kMaxInflatedBytes = std::uint64_t(2) << 30;

// Element headers from a file, little or big endian, with skips over values;
// after inflate(), from the raw-deflated rest of the file (a deflated transfer
// syntax), which it inflates as it goes, never more than kMaxInflatedBytes.
class HeaderReader {
public:
  explicit HeaderReader(const std::filesystem::path& path) : in_(path, std::ios::binary) {
    std::error_code ec;
    size_ = std::filesystem::file_size(path, ec);
    if (ec) size_ = 0;
  }
  ~HeaderReader() {
    if (inflating_) inflateEnd(&z_);
  }
  HeaderReader(const HeaderReader&) = delete;
  HeaderReader& operator=(const HeaderReader&) = delete;

  bool good() const { return bool(in_) && pos_ <= size_; }
  std::uint64_t pos() const { return pos_; }
  // More than a tag's worth left (deflated: until the stream has ended).
  bool more() const { return inflating_ ? !streamEnd_ : pos_ + 8 <= size_; }
  bool inflating() const { return inflating_; }
  bool inflatedTooFar() const { return tooFar_; }

  bool bytes(void* out, std::size_t n) {
    if (inflating_) return inflateInto(static_cast<unsigned char*>(out), n);
    if (pos_ + n > size_) return false;
    auto* to = static_cast<char*>(out);
    while (n > 0) {
      if (pos_ < bufferStart_ || pos_ >= bufferStart_ + bufferLength_) {
        // One read of the next block: element headers are small and close together.
        in_.clear();
        in_.seekg(std::streamoff(pos_));
        in_.read(buffer_.data(), std::streamsize(buffer_.size()));
        bufferStart_ = pos_;
        bufferLength_ = std::size_t(in_.gcount());
        if (bufferLength_ == 0) return false;
      }
      const std::size_t offset = std::size_t(pos_ - bufferStart_);
      const std::size_t take = std::min(n, bufferLength_ - offset);
      std::memcpy(to, buffer_.data() + offset, take);
      to += take, n -= take, pos_ += take;
    }
    return true;
  }
  bool u16(std::uint16_t& v) {
    unsigned char b[2];
    if (!bytes(b, 2)) return false;
    v = bigEndian ? std::uint16_t(b[0] << 8 | b[1]) : std::uint16_t(b[1] << 8 | b[0]);
    return true;
  }
  bool u32(std::uint32_t& v) {
    unsigned char b[4];
    if (!bytes(b, 4)) return false;
    v = bigEndian ? std::uint32_t(b[0]) << 24 | std::uint32_t(b[1]) << 16 | std::uint32_t(b[2]) << 8 | b[3]
                  : std::uint32_t(b[3]) << 24 | std::uint32_t(b[2]) << 16 | std::uint32_t(b[1]) << 8 | b[0];
    return true;
  }
  bool skip(std::uint64_t n) {
    if (inflating_) {
      std::array<unsigned char, 65536> sink;
      while (n > 0) {
        const std::size_t step = std::size_t(std::min<std::uint64_t>(n, sink.size()));
        if (!inflateInto(sink.data(), step)) return false;
        n -= step;
      }
      return true;
    }
    if (n > size_ - pos_) return false;
    pos_ += n;  // the next read past the block seeks
    return true;
  }
  void seek(std::uint64_t at) { pos_ = at; }
  // From here on the file is raw deflate (PS3.5 A.5); positions count inflated bytes.
  bool inflate() {
    in_.clear();
    in_.seekg(std::streamoff(pos_));
    z_ = {};
    if (inflateInit2(&z_, -MAX_WBITS) != Z_OK) return false;
    inflating_ = true;
    pos_ = 0;
    return true;
  }
  bool bigEndian = false;

private:
  bool inflateInto(unsigned char* out, std::size_t n) {
    z_.next_out = out;
    z_.avail_out = uInt(n);
    while (z_.avail_out > 0) {
      if (streamEnd_) return false;
      if (z_.avail_in == 0) {
        in_.read(reinterpret_cast<char*>(input_.data()), std::streamsize(input_.size()));
        z_.next_in = input_.data();
        z_.avail_in = uInt(in_.gcount());
        if (z_.avail_in == 0) return false;  // the file ends inside the stream
      }
      const int status = ::inflate(&z_, Z_NO_FLUSH);
      if (status == Z_STREAM_END) streamEnd_ = true;
      else if (status != Z_OK) return false;
    }
    pos_ += n;
    if (pos_ > kMaxInflatedBytes) {
      tooFar_ = true;
      return false;
    }
    return true;
  }

  std::ifstream in_;
  std::uint64_t size_ = 0, pos_ = 0;
  std::array<char, 16384> buffer_;
  std::uint64_t bufferStart_ = 0;
  std::size_t bufferLength_ = 0;
  bool inflating_ = false, streamEnd_ = false, tooFar_ = false;
  z_stream z_{};
  std::array<unsigned char, 65536> input_{};
};

// Whether an explicit VR has two reserved bytes and a 32-bit length (PS3.5
// 7.1.2). As DCMTK reads them: a VR of two capitals it does not know takes
// the long form too, any other unknown pair the short one.
bool longForm(const char vr[2]) {
  static const std::array<const char*, 13> longVrs{"OB", "OD", "OF", "OL", "OV", "OW", "SQ", "SV", "UC", "UN", "UR", "UT", "UV"};
  static const std::array<const char*, 21> shortVrs{"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FL", "FD", "IS", "LO",
                                                    "LT", "PN", "SH", "SL", "SS", "ST", "TM", "UI", "UL", "US"};
  for (const char* v : longVrs)
    if (vr[0] == v[0] && vr[1] == v[1]) return true;
  for (const char* v : shortVrs)
    if (vr[0] == v[0] && vr[1] == v[1]) return false;
  return vr[0] >= 'A' && vr[0] <= 'Z' && vr[1] >= 'A' && vr[1] <= 'Z';
}

// Containers open at once past this are not a data set (each level costs 16 bytes or more).
constexpr std::size_t kMaxOpenContainers = 4096;

struct Container {
  std::uint64_t end;   // kOpenEnded: undefined length, closed by a delimiter
  bool sequence;       // a sequence (its items are the other kind)
  bool fragments;      // encapsulated pixel data: items hold compressed bytes, not elements
  bool implicitVr;     // how the elements inside are encoded
  bool bigEndian;      // ... and in which byte order
};

} // namespace

constexpr unsigned short kDirectoryRefusal = 0xf02, kGuardRefusal = 0xf01;

bool isDirectoryRefusal(const OFCondition& condition) { return condition.module() == OFM_dcmdata && condition.code() == kDirectoryRefusal; }
bool isGuardRefusal(const OFCondition& condition) { return condition.module() == OFM_dcmdata && condition.code() == kGuardRefusal; }

FileShape inspectDicomFile(const std::filesystem::path& path, int limit) {
  FileShape shape;
  HeaderReader r(path);
  if (!r.good() || !r.more()) return shape;
  bool implicitVr = false;
  std::array<char, 132> head{};
  if (r.bytes(head.data(), head.size()) && std::string(head.data() + 128, 4) == "DICM") {
    // The meta group is explicit VR little endian; it names the data set's
    // transfer syntax. As DCMTK reads it: to the end its group length
    // (0002,0000) gives, whatever tags lie inside; without one, to the first
    // tag of another group.
    std::string syntax;
    std::uint64_t metaEnd = kOpenEnded;
    for (;;) {
      const std::uint64_t at = r.pos();
      if (at >= metaEnd) break;
      std::uint16_t group = 0, element = 0, shortLength = 0;
      char vr[2];
      if (!r.u16(group) || !r.u16(element)) return shape;
      if (group != 0x0002 && metaEnd == kOpenEnded) {
        r.seek(at);
        break;
      }
      if (!r.bytes(vr, 2)) return shape;
      std::uint32_t length = 0;
      if (longForm(vr)) {
        if (!r.u16(shortLength) || !r.u32(length)) return shape;
      } else {
        if (!r.u16(shortLength)) return shape;
        length = shortLength;
      }
      if (group == 0x0002 && element == 0x0000 && length == 4 && metaEnd == kOpenEnded) {
        std::uint32_t groupLength = 0;
        if (!r.u32(groupLength)) return shape;
        metaEnd = r.pos() + groupLength;
      } else if (group == 0x0002 && (element == 0x0010 || element == 0x0002) && length < 128) {
        std::string uid(length, '\0');
        if (!r.bytes(uid.data(), length)) return shape;
        while (!uid.empty() && (uid.back() == '\0' || uid.back() == ' ')) uid.pop_back();
        if (element == 0x0010) syntax = uid;
        else if (uid == "1.2.840.10008.1.3.10") shape.directory = true;  // Media Storage Directory Storage
      } else if (length == kUndefinedLength || !r.skip(length)) {
        return shape;
      }
    }
    if (syntax == "1.2.840.10008.1.2") implicitVr = true;
    else if (syntax == "1.2.840.10008.1.2.2") r.bigEndian = true;
    else if (syntax == "1.2.840.10008.1.2.1.99" && !r.inflate()) return shape;  // deflated explicit VR little endian
    else if (syntax == "1.2.840.10008.1.2.4.95") return shape;                    // JPIP referenced deflate: not walked
  } else {
    // A bare data set: explicit when its first element's VR is two capitals.
    r.seek(0);
    implicitVr = !(head[4] >= 'A' && head[4] <= 'Z' && head[5] >= 'A' && head[5] <= 'Z');
    r.bigEndian = head[0] == 0 && (head[1] == 0x08 || head[1] == 0x02);  // a group 0008 or 0002 tag, big endian
  }

  if (shape.directory) return shape;
  const bool bigEndianDataSet = r.bigEndian;
  std::vector<Container> open;
  int depth = 0;
  int& deepest = shape.nesting;
  auto pop = [&] {
    if (open.back().sequence && !open.back().fragments) --depth;
    open.pop_back();
  };
  auto failedSkip = [&] {
    // Deflated, DCMTK would allocate the declared length before it finds the stream too short.
    if (r.inflatedTooFar()) shape.inflatesTooFar = true;
    else if (r.inflating()) shape.overrunsTheData = true;
    return shape;
  };
  while (r.more()) {
    while (!open.empty() && open.back().end <= r.pos()) pop();
    if (open.size() > kMaxOpenContainers) return shape;
    const bool implicitHere = open.empty() ? implicitVr : open.back().implicitVr;
    r.bigEndian = open.empty() ? bigEndianDataSet : open.back().bigEndian;
    const bool inFragments = !open.empty() && open.back().fragments;
    std::uint16_t group = 0, element = 0;
    if (!r.u16(group) || !r.u16(element)) return shape;
    if (group == 0xfffe) {  // items and delimiters: always a 32-bit length, no VR
      std::uint32_t length = 0;
      if (!r.u32(length)) return shape;
      if (element == 0xe000) {
        if (open.empty() || !open.back().sequence) return shape;  // an item outside a sequence: DCMTK's to judge
        if (inFragments) {
          if (length == kUndefinedLength || !r.skip(length)) return failedSkip();
          continue;
        }
        open.push_back({length == kUndefinedLength ? kOpenEnded : r.pos() + length, false, false, implicitHere, r.bigEndian});
      } else if (element == 0xe00d) {
        if (!open.empty() && !open.back().sequence) pop();
      } else if (element == 0xe0dd) {
        if (!open.empty() && !open.back().sequence) pop();
        if (!open.empty() && open.back().sequence) pop();
      } else {
        return shape;  // no other element lives in group FFFE: DCMTK's to judge
      }
      continue;
    }
    if (inFragments) return shape;  // encapsulated pixel data holds items only
    if (open.empty() && group == 0x0004 && element == 0x1220) {  // Directory Record Sequence
      shape.directory = true;
      return shape;
    }
    std::uint32_t length = 0;
    bool sequence = false, unknown = false, otherBytes = false;
    if (implicitHere) {
      if (!r.u32(length)) return shape;
      sequence = DcmTag(group, element).getEVR() == EVR_SQ;
    } else {
      char vr[2];
      std::uint16_t shortLength = 0;
      if (!r.bytes(vr, 2)) return shape;
      if (longForm(vr)) {
        if (!r.u16(shortLength) || !r.u32(length)) return shape;
      } else {
        if (!r.u16(shortLength)) return shape;
        length = shortLength;
      }
      sequence = vr[0] == 'S' && vr[1] == 'Q';
      unknown = vr[0] == 'U' && vr[1] == 'N';
      otherBytes = vr[0] == 'O' && (vr[1] == 'B' || vr[1] == 'W');
    }
    // Only OB / OW (or implicit) Pixel Data of undefined length is encapsulated:
    // under SQ or UN, DCMTK reads a sequence there like anywhere else.
    const bool fragments = group == 0x7fe0 && element == 0x0010 && (implicitHere || otherBytes);
    if (length == kUndefinedLength) {
      // A sequence, or encapsulated pixel data; an undefined-length UN holds
      // an implicit-VR little-endian sequence (PS3.5 6.2.2).
      open.push_back({kOpenEnded, true, fragments, implicitHere || unknown, unknown ? false : r.bigEndian});
    } else if (sequence) {
      open.push_back({r.pos() + length, true, false, implicitHere, r.bigEndian});
    } else if (implicitHere && length >= 8 && group % 2 == 1) {
      // A private element of implicit VR: DCMTK knows vendors' private
      // sequences from their creators. One whose value starts with an item is walked as one.
      const std::uint64_t valueStart = r.pos();
      std::uint16_t itemGroup = 0, itemElement = 0;
      if (!r.u16(itemGroup) || !r.u16(itemElement)) return shape;
      if (itemGroup != 0xfffe || itemElement != 0xe000) {
        if (!r.skip(length - 4)) return failedSkip();
        continue;
      }
      open.push_back({valueStart + length, true, false, true, r.bigEndian});
      deepest = std::max(deepest, ++depth);
      if (deepest > limit) return shape;
      std::uint32_t itemLength = 0;  // the item whose tag was just read
      if (!r.u32(itemLength)) return shape;
      open.push_back({itemLength == kUndefinedLength ? kOpenEnded : r.pos() + itemLength, false, false, true, r.bigEndian});
      continue;
    } else {
      if (!r.skip(length)) return failedSkip();
      continue;
    }
    if (!open.back().fragments) {
      deepest = std::max(deepest, ++depth);
      if (deepest > limit) return shape;
    }
  }
  return shape;
}

OFCondition loadDicomFile(DcmFileFormat& file, const std::filesystem::path& path, std::uint32_t maxReadLength) {
  const FileShape shape = inspectDicomFile(path);
  auto refuse = [](unsigned short code, const std::string& text) { return makeOFCondition(OFM_dcmdata, code, OF_error, text.c_str()); };
  if (shape.directory) return refuse(kDirectoryRefusal, "is a DICOMDIR (a directory index), not an image; not parsed");
  if (shape.nesting > kMaxSequenceNesting)
    return refuse(kGuardRefusal, "has sequences nested more than " + std::to_string(kMaxSequenceNesting) +
                                     " levels deep, past what any DICOM object needs; not parsed");
  if (shape.inflatesTooFar)
    return refuse(kGuardRefusal, "has a deflated data set that inflates past " + std::to_string(kMaxInflatedBytes >> 30) + " GiB; not parsed");
  if (shape.overrunsTheData)
    return refuse(kGuardRefusal, "is truncated or damaged: an element of its deflated data set declares more bytes than the data set holds; not parsed");
  try {
    return file.loadFile(OFFilename(path.c_str()), EXS_Unknown, EGL_noChange, maxReadLength, ERM_autoDetect);
  } catch (const std::exception& e) {
    file.clear();
    return refuse(0xf00, std::string("the parser gave up: ") + e.what());
  }
}

} // namespace motiontf::dicom
