// A folder of 2-8 files (pieces of the input, cut at the file separator)
// through the whole import: scan, series grouping, slice sorting, phases from
// trigger times, geometry, and the load of the best cine stack. Bad input may
// only ever come back as an ImportError with its sentence.
#include "CineLoader.h"
#include "DicomScanner.h"
#include "FuzzSupport.h"

#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace motiontf;
  fuzz::emptyScratch();
  const auto pieces = fuzz::splitFiles(std::string_view(reinterpret_cast<const char*>(data), size), 8);
  if (pieces.size() < 2) return 0;
  for (std::size_t i = 0; i < pieces.size(); ++i)
    fuzz::writeScratchFile("IM-" + std::to_string(i) + ".dcm", pieces[i]);

  dicom::ScanOptions options;
  options.limits.maxVoxelBytes = std::uint64_t(256) << 20;
  const dicom::ScanResult scan = dicom::scanPath(fuzz::scratchFolder(), Progress::none(), options);
  const dicom::SeriesScan* cine = scan.bestCine();
  if (!cine) {
    if (dicom::explainNoCine(scan).empty()) __builtin_trap();
    return 0;
  }
  try {
    dicom::LoadOptions load;
    load.threads = 1;
    const Cine4D study = dicom::loadCine(*cine, Progress::none(), load);
    // What was accepted is usable: a finite positive grid and finite voxels.
    const auto& geometry = study.geometry();
    for (int a = 0; a < 3; ++a)
      if (!(geometry.spacingMm[a] > 0) || !std::isfinite(geometry.spacingMm[a]) || !std::isfinite(geometry.originMm[a]))
        __builtin_trap();
    const std::size_t count = geometry.voxelsPerPhase() * geometry.size[3];
    for (std::size_t i = 0; i < count; ++i)
      if (!std::isfinite(study.voxels()[i])) __builtin_trap();
  } catch (const dicom::ImportError& e) {
    if (std::string_view(e.what()).empty()) __builtin_trap();
  }
  return 0;
}
