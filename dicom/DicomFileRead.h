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

// DcmFileFormat::loadFile with two guards:
// - a file whose sequences nest past kMaxSequenceNesting is refused unread;
// - DCMTK's parser can throw on malformed input (a standard-library exception
//   from a damaged directory record, for one); that comes back as a failed
//   condition with its text.
// `maxReadLength`: longer values are read when first used.
OFCondition loadDicomFile(DcmFileFormat& file, const std::filesystem::path& path, std::uint32_t maxReadLength);

// The deepest sequence nesting of the file's data set, found by walking its
// element headers without parsing values; stops counting at `limit` + 1.
// Files it cannot walk (deflated, or too damaged to follow) give 0: DCMTK
// then reads them and says what is wrong.
int sequenceNesting(const std::filesystem::path& path, int limit = kMaxSequenceNesting);

} // namespace motiontf::dicom
