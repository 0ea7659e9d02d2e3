#pragma once
// Sorting the images of one series into slice positions x cardiac phases,
// and deciding whether they form a usable cine stack. Pure geometry on
// ImageRecords: no file access, no DCMTK, no ITK.
#include "ImageRecord.h"

#include <array>
#include <optional>
#include <string>
#include <vector>

namespace motiontf::dicom {

struct CineLayout {
  bool usable = false;
  std::string problem;               // one sentence when !usable
  std::vector<std::string> warnings; // things the user should know (fallbacks taken)

  int rows = 0;
  int columns = 0;
  int slicePositions = 0;            // what could be counted, even when !usable
  int phases = 0;                    // most common phase count per position
  std::array<double, 2> pixelSpacingMm{0, 0}; // (row spacing, column spacing) as (0028,0030)
  std::array<double, 6> orientation{1, 0, 0, 0, 1, 0};
  std::array<double, 3> normal{0, 0, 1};      // row x column: the stacking direction
  double sliceSpacingMm = 0;         // between positions, IPP projected on the normal
  bool sliceSpacingFromHeader = false;  // single-slice cine: spacing from the header
  std::vector<double> positionAlongNormalMm;  // ascending, one per slice position

  // [position][phase] -> index into the record list given to analyseCine.
  std::vector<std::vector<int>> recordIndex;
  // [position][phase], only when triggerTimesPresent.
  std::vector<std::vector<double>> triggerTimeMs;
  bool triggerTimesPresent = false;
  std::optional<double> triggerMinMs, triggerMaxMs;
};

// What a study costs in memory once loaded, per byte of its 4D float image:
// the image itself, its motion field (3 floats a voxel), the motion evidence
// (1), and the attributes gI, mu and gmu (3). (ev, a copy of the evidence,
// and every other attribute volume stay within the attribute cache's bound.)
inline constexpr int kStudyBytesPerImageByte = 8;

// The memory a study may take on this machine: three quarters of the smaller
// of its physical memory and its control group's limit, or what
// MOTIONTF_MEMORY_LIMIT_MB says. `why` describes where the figure comes from.
struct MemoryLimit {
  std::uint64_t bytes = 0;
  std::string why;
};
MemoryLimit studyMemoryLimit();

struct LayoutLimits {
  // The whole 4D float image must stay below this (bounded memory for any input).
  std::uint64_t maxVoxelBytes = std::uint64_t(4) << 30;
  // The study with its motion and attributes (kStudyBytesPerImageByte) must fit here.
  MemoryLimit memory = studyMemoryLimit();
};

CineLayout analyseCine(const std::vector<ImageRecord>& images, const LayoutLimits& limits = {});

// The position tolerance used to put images on one slice position (mm along the normal).
inline constexpr double kSamePositionToleranceMm = 0.05;
// How far the direction cosines of one stack's images may differ, and their
// pixel spacings (relative). Orientation cosines jitter in the 6th decimal
// inside one real series (Sunnybrook SCD0000301): compare with a tolerance,
// never as strings.
inline constexpr double kOrientationTolerance = 1e-3;
inline constexpr double kPixelSpacingRelTolerance = 1e-4;

} // namespace motiontf::dicom
