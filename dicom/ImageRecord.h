#pragma once
// What the scanner learns from one image (one file, or one frame of an
// enhanced multi-frame file) without reading its pixels. Plain data: no DCMTK
// types, so layout analysis and tests can build records by hand.
#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

namespace motiontf::dicom {

struct PixelFormat {
  int rows = 0;
  int columns = 0;
  int samplesPerPixel = 1;
  int bitsAllocated = 16;
  int bitsStored = 16;
  int highBit = 15;
  bool pixelSigned = false;         // PixelRepresentation (0028,0103) == 1
  std::string photometric;          // MONOCHROME1 / MONOCHROME2 / ...
  std::string transferSyntaxUid;
  std::string transferSyntaxName;
  bool encapsulated = false;        // compressed pixel data
  std::uint64_t pixelDataBytes = 0; // declared length of native (7FE0,0010); 0 if encapsulated/undefined
  int numberOfFrames = 1;           // of the whole file
};

struct ImageRecord {
  std::filesystem::path path;
  int frameIndex = 0;               // 0 for single-frame files

  std::string sopClassUid;
  std::string sopInstanceUid;
  std::string studyInstanceUid;
  std::string seriesInstanceUid;
  std::string seriesDescription;
  std::string modality;
  std::optional<int> seriesNumber;
  std::optional<int> instanceNumber;
  std::optional<int> temporalPositionIndex; // enhanced MR: FrameContentSequence (0020,9128)

  PixelFormat format;
  std::optional<std::array<double, 2>> pixelSpacingMm;  // (row spacing, column spacing) as in (0028,0030)
  std::optional<std::array<double, 6>> orientation;     // (0020,0037): row cosines, column cosines
  std::optional<std::array<double, 3>> positionMm;      // (0020,0032)
  std::optional<double> sliceThicknessMm;               // (0018,0050)
  std::optional<double> spacingBetweenSlicesMm;         // (0018,0088)
  std::optional<double> triggerTimeMs;                  // (0018,1060), or (0020,9153) in enhanced MR
  double rescaleSlope = 1.0;                            // (0028,1053)
  double rescaleIntercept = 0.0;                        // (0028,1052)
  std::optional<int> cardiacNumberOfImages;             // (0018,1090)
  bool carriesIdentity = false;  // a patient name or ID, and Patient Identity Removed (0012,0062) is not YES
};

// A file the scanner could not use, with the reason in plain words.
struct FileProblem {
  std::filesystem::path path;
  std::string reason;
};

} // namespace motiontf::dicom
