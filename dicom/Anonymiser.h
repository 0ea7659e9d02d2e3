#pragma once
// De-identification of DICOM instances following the Basic Application
// Level Confidentiality Profile of DICOM PS3.15 Annex E (no options): patient
// and staff identity, institution, dates, free-text descriptions and private
// attributes are removed or emptied; instance UIDs are replaced. What the
// workstation needs stays: geometry, trigger times, pixel data and the
// series structure (every UID is replaced the same way in every file, so
// studies, series, frames of reference and references still agree).
//
// The replacement UIDs are random (2.25.<128 random bits>): two runs give
// different UIDs unless they share a mapping file. That file holds the old
// UIDs beside the new ones, so with the originals at hand it re-identifies
// the data: keep it as private as they are. Patients' IDs and names are not
// written in it: each patient's pseudonym is kept under a keyed hash
// (HMAC-SHA-256) of the ID, with a random key made with the file and kept in
// it, so a reader of the file can still test candidate IDs against it.
#include "Progress.h"

#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>
#include <memory>
#include <string>

class DcmDataset;

namespace motiontf::dicom {

class Anonymiser {
public:
  // mappingFile: read when it exists, written by save(); empty: random per run.
  explicit Anonymiser(std::filesystem::path mappingFile = {});
  ~Anonymiser();
  Anonymiser(const Anonymiser&) = delete;
  Anonymiser& operator=(const Anonymiser&) = delete;

  // De-identifies one instance in place (sequences included).
  void apply(DcmDataset& dataset);
  // Writes the mapping file, when one was given (atomically).
  void save() const;

  // Every DICOM file below `in` into a new folder `out`, one folder per
  // series named from its new UID, files named from their new UIDs (the
  // original names can carry identity). Files that are not DICOM are left
  // out, and named in `leftOut` (when given) with the reason. `out` appears
  // complete, with the mapping file saved, or not at all. Returns the files
  // written.
  std::size_t anonymiseFolder(const std::filesystem::path& in, const std::filesystem::path& out,
                              Progress& progress = Progress::none(), std::vector<std::string>* leftOut = nullptr);

  static const char* const kMethod;  // what De-identification Method (0012,0063) records

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

} // namespace motiontf::dicom
