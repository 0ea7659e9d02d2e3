#pragma once
// Reading a DICOM file with DCMTK, for any file, however damaged (internal to dicom/).
#include <cstdint>
#include <filesystem>

class DcmFileFormat;
class OFCondition;

namespace motiontf::dicom {

// Sequences nested deeper than this are refused before DCMTK parses them: its
// parser recurses once per level, and the DCMTK of Debian 12 has no limit of
// its own (later releases refuse past 64 levels too).
inline constexpr int kMaxSequenceNesting = 64;

// DcmFileFormat::loadFile with these guards:
// - a file whose sequences nest past kMaxSequenceNesting is refused unread;
// - so is a deflated one that inflates past 2 GiB, or one of whose elements
//   declares more bytes than its inflated data set holds (DCMTK would
//   allocate that length first);
// - so is a DICOMDIR (isDirectoryRefusal tells that refusal apart): nothing
//   here reads one, and DCMTK's reader of its records is where damaged input
//   throws and leaks;
// - DCMTK's parser can throw on malformed input (a standard-library exception
//   from a damaged directory record, for one); that comes back as a failed
//   condition with its text.
// `maxReadLength`: longer values are read when first used.
OFCondition loadDicomFile(DcmFileFormat& file, const std::filesystem::path& path, std::uint32_t maxReadLength);

bool isDirectoryRefusal(const OFCondition& condition);
// One of the other guards: its text says what is wrong with the file, as a
// predicate to follow the file's name ("has sequences nested ...").
bool isGuardRefusal(const OFCondition& condition);

// What walking a file's element headers (values are skipped, not parsed)
// finds: the deepest sequence nesting (counting stops past `limit`), and
// whether it is a DICOMDIR (its media storage class, or a Directory Record
// Sequence). Files it cannot walk (deflated, or too damaged to follow) give
// what was seen so far: DCMTK then reads them and says what is wrong.
struct FileShape {
  int nesting = 0;
  bool directory = false;
  bool inflatesTooFar = false;     // deflated, inflating past 2 GiB
  bool overrunsTheData = false;    // deflated, an element longer than the rest of the data set
};
FileShape inspectDicomFile(const std::filesystem::path& path, int limit = kMaxSequenceNesting);

} // namespace motiontf::dicom
