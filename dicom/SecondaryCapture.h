#pragma once
// An exported loop as one DICOM object: Multi-frame True Color Secondary
// Capture (SOP Class 1.2.840.10008.5.1.4.1.1.7.4, PS3.3 A.8.5), written with
// DCMTK's dcmdata. RGB, 8 bits; Frame Time (or Frame Time Vector when the
// frames are not evenly spaced) named by the Frame Increment Pointer;
// Conversion Type WSD; Burned In Annotation as given; new Study, Series and
// SOP Instance UIDs; Patient Identity Removed YES with the method recorded.
// Nothing of the source study's identity goes in: the patient is the study's
// pseudonym, and no date, institution, accession or private tag is written
// (PS3.15 Annex E, basic profile). Written to a temporary name and renamed.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace motiontf::dicom {

struct SecondaryCaptureInfo {
  std::string pseudonym;                 // the study label: Patient's Name and ID
  std::string seriesDescription;         // e.g. the designs shown
  std::vector<double> frameTimesMs;      // per frame, from the start of the loop (ascending)
  bool burnedInAnnotation = true;
  std::string deidentificationMethod = "rendered pixels only; no source attributes (PS3.15 E basic)";  // LO: 64 characters at most
};

// frames: 3 bytes per pixel, top row first, width x height each.
void writeSecondaryCapture(const std::vector<std::vector<std::uint8_t>>& frames, int width, int height, const SecondaryCaptureInfo& info,
                           const std::filesystem::path& out);

} // namespace motiontf::dicom
