// One file through the scanner and the decoder: the header is parsed into its
// frame records, then every frame whose header was accepted is decoded. Bad
// input may only ever come back as a FileProblem or an ImportError.
#include "DicomScanner.h"
#include "CineLoader.h"
#include "FuzzSupport.h"

#include <cstdint>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace motiontf;
  fuzz::emptyScratch();
  const auto file = fuzz::writeScratchFile("input.dcm", std::string_view(reinterpret_cast<const char*>(data), size));
  dicom::LayoutLimits limits;
  limits.maxVoxelBytes = std::uint64_t(256) << 20;
  const dicom::FileScan scan = dicom::scanFile(file, limits);
  if (scan.problem && scan.problem->reason.empty()) __builtin_trap();  // a refusal always says why
  std::size_t decoded = 0;
  for (const auto& image : scan.images) {
    if (++decoded > 4) break;  // a multi-frame file: a few frames exercise the same code
    try {
      const auto values = dicom::readFrame(image);
      if (values.size() != std::size_t(image.format.rows) * std::size_t(image.format.columns)) __builtin_trap();
    } catch (const dicom::ImportError& e) {
      if (std::string_view(e.what()).empty()) __builtin_trap();
    }
  }
  return 0;
}
