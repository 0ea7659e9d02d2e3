#pragma once
// Small synthetic cine series with known geometry, written with DCMTK, and
// helpers to break them the way real exports are broken.
#include "Cine4D.h"
#include "CineSeriesWriter.h"

#include <filesystem>
#include <functional>
#include <vector>

class DcmDataset;

namespace motiontf::test {

struct SyntheticSpec {
  std::array<size_t, 4> size{24, 20, 5, 6};
  std::array<double, 3> spacingMm{1.4, 1.6, 8.0};
  std::array<double, 3> originMm{-31.5, 12.25, 40.0};
  bool oblique = true;               // a short-axis-like orientation, not the identity
  bool perSliceTriggerTimes = true;  // each slice on its own beat, as Sunnybrook SCD0000101
};

// Integer voxel values that differ for every (x, y, z, t): mis-sorting shows.
Cine4D makeSyntheticCine(const SyntheticSpec& spec = {});

// Loads a file, lets `edit` change its data set, saves it in place.
void editDicomFile(const std::filesystem::path& file, const std::function<void(DcmDataset&)>& edit);

// Copies a series as one series per slice position, the way many scanners
// store a short-axis stack: each slice (its files in Instance Number order,
// a new slice wherever Image Position changes) gets a new Series Instance
// UID and Series Number 100 + its index; into a folder of its own
// ("se100", ...) when `folderPerSeries`. Returns the new copies, per series.
std::vector<std::vector<std::filesystem::path>> copyAsSeriesPerSlice(const std::filesystem::path& from, const std::filesystem::path& to,
                                                                     bool folderPerSeries);

// Renames files to random names (order on disk then says nothing).
std::vector<std::filesystem::path> shuffleNames(const std::vector<std::filesystem::path>& files, unsigned seed);

} // namespace motiontf::test
