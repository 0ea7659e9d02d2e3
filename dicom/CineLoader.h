#pragma once
// Reading the pixels of a scanned cine series into a Cine4D.
#include "Cine4D.h"
#include "DicomScanner.h"
#include "ImportError.h"
#include "Progress.h"

#include <filesystem>
#include <string>
#include <vector>

namespace motiontf::dicom {

struct LoadOptions {
  int threads = 0;   // 0: one per hardware thread, at most 8
};

// Throws ImportError (one sentence naming the file and the problem) or Cancelled.
Cine4D loadCine(const SeriesScan& series, Progress& progress = Progress::none(), const LoadOptions& options = {});

// Scan `path`, pick the cine stack (or the series whose UID or number is
// `seriesKey`), load it. When no series is usable the sentence says why.
Cine4D loadCineFromPath(const std::filesystem::path& path, const std::string& seriesKey = {},
                        Progress& progress = Progress::none(), const LoadOptions& options = {});

// The real values (rescale applied) of one frame, rows x columns, x fastest.
// Throws ImportError naming the file when its pixels cannot be decoded.
std::vector<float> readFrame(const ImageRecord& image);

// Why a scan has no usable cine, as one sentence (for the GUI and the CLI).
std::string explainNoCine(const ScanResult& scan);

} // namespace motiontf::dicom
