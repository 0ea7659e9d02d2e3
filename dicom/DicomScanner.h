#pragma once
// Recursive folder scan with DCMTK: every file is read header-only, grouped by
// Series Instance UID, and each series is analysed as a cine stack. Single-slice
// cine series that belong together (a short-axis stack stored one series per
// slice, as many scanners do) are also offered as one stack. Files that
// cannot be used are named with their reason; nothing here throws for bad input.
#include "CineLayout.h"
#include "ImageRecord.h"
#include "Progress.h"

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace motiontf::dicom {

struct SeriesScan {
  std::string seriesInstanceUid;   // a stack's: a key made from its members' UIDs, not a DICOM UID
  std::string studyLabel;          // pseudonym from the Study Instance UID (StudyLabel.h)
  std::string description;         // Series Description, withheld if it repeats patient identity
  std::string modality;
  std::optional<int> seriesNumber;
  std::string sopClassName;        // e.g. "MRImageStorage"
  std::string transferSyntaxName;
  std::vector<ImageRecord> images; // one per frame
  std::vector<std::filesystem::path> folders; // distinct folders the series was found in
  size_t fileCount = 0;
  CineLayout layout;
  bool carriesIdentity = false;    // some file has a patient name or ID and is not marked de-identified
  // A stack of single-slice cine series (gathered by the scanner): its
  // members' Series Instance UIDs and numbers, in slice order. Empty for a
  // series as it was stored. A member stays in the scan as a series too.
  std::vector<std::string> stackOf;
  std::vector<std::optional<int>> stackNumbers;

  bool isStack() const { return !stackOf.empty(); }
  bool hasMember(const SeriesScan& s) const;
};

// How sentences name a series: "series 7", "series <UID>" without a
// number, "the stack of series 100-111" (or "of 12 series").
std::string seriesName(const SeriesScan& s);
// The table's short form: "7", "100-111", or "-".
std::string seriesLabel(const SeriesScan& s);

struct ScanResult {
  std::filesystem::path root;
  size_t filesExamined = 0;
  std::vector<SeriesScan> series;       // ordered by series number, then UID; stacks after them
  std::vector<FileProblem> problems;    // files that are not usable images, with the reason
  std::vector<FileProblem> skipped;     // files deliberately skipped (DICOMDIR, duplicates)

  // The usable cine stack with the most images (ties: lowest series number, a series as stored before a stack), or nullptr.
  const SeriesScan* bestCine() const;
  // By Series Instance UID or number, or a stack by its key or its range ("100-111").
  const SeriesScan* find(const std::string& key) const;
};

struct ScanOptions {
  LayoutLimits limits;
  size_t maxFiles = 200000;   // a folder tree larger than this is refused (bounded work)
};

// root may be a folder (scanned recursively) or one file.
ScanResult scanPath(const std::filesystem::path& root, Progress& progress = Progress::none(), const ScanOptions& options = {});

// Header of one file (exposed for tests): the records of its frames, or a problem.
struct FileScan {
  std::vector<ImageRecord> images;
  std::optional<FileProblem> problem;
  bool isDicomDir = false;
};
FileScan scanFile(const std::filesystem::path& file, const LayoutLimits& limits = {});

// `text` unless it repeats the patient name, ID or birth date of `file`, then
// "(withheld)" (StudyLabel.h): for text the user chose, such as a folder
// name, before it goes into anything we write. A file that cannot be read
// gives `text`.
std::string withholdIdentityOf(const std::filesystem::path& file, const std::string& text);
// withholdIdentityWithin (StudyLabel.h) with the identity of `file`.
std::string withholdIdentityWithinOf(const std::filesystem::path& file, const std::string& sentence);

// The patient identities of a scan's series (each series' first file), read
// once to be withheld from many sentences, and held no longer than this
// object: each sentence goes through withholdIdentityWithin with every one of
// them. For what names the scan's files: their folders are often named by
// the patient, and a refused file's folder by the patient of the series
// beside it.
// The files are read at the first sentence (a load with nothing to say reads
// none); `scan` must outlive the object.
class IdentityWithholder {
public:
  explicit IdentityWithholder(const ScanResult& scan) : scan_(scan) {}
  std::string operator()(const std::string& sentence) const;

private:
  struct Identity {
    std::string name, id, birthDate;
  };
  void read() const;
  const ScanResult& scan_;
  mutable bool read_ = false;
  mutable std::vector<Identity> identities_;
};

} // namespace motiontf::dicom
