#pragma once
// Writing a Cine4D as a DICOM MR cine series: one classic MR Image per
// (slice position, phase), or one Enhanced MR multi-frame file. Used by the
// phantom and by tests that need series with known geometry.
// The patient is always synthetic and anonymous.
#include "Cine4D.h"

#include <filesystem>
#include <string>
#include <vector>

namespace motiontf::dicom {

struct SeriesWriteOptions {
  bool multiFrame = false;         // Enhanced MR Image Storage, functional groups
  bool writeTriggerTime = true;    // (0018,1060) / (0020,9153)
  bool fileExtension = true;       // ".dcm" or bare names as many PACS exports
  std::string seriesDescription = "motiontf cine";
  int seriesNumber = 1;
  std::string studyInstanceUid;    // generated when empty
  std::string seriesInstanceUid;   // generated when empty
  std::string filePrefix = "IM";
};

struct SeriesWriteResult {
  std::vector<std::filesystem::path> files;  // in (slice position, phase) order for classic series
  std::string studyInstanceUid;
  std::string seriesInstanceUid;
  double rescaleSlope = 1;         // the quantisation step of the stored integers
  double rescaleIntercept = 0;
};

// Throws std::runtime_error naming the file when a write fails; each file is
// written under a temporary name and renamed when complete.
SeriesWriteResult writeCineSeries(const Cine4D& cine, const std::filesystem::path& folder, const SeriesWriteOptions& options = {});

} // namespace motiontf::dicom
