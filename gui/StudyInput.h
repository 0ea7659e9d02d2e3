#pragma once
// Reading what a user names: a study folder (DICOM), or a phantom scene
// (file or built-in name) simulated with its truth. Shared by the viewer and
// the command-line tools.
#include "Cine4D.h"
#include "DicomScanner.h"
#include "PhantomSimulator.h"
#include "Progress.h"

#include <optional>
#include <string>

namespace motiontf::gui {

struct LoadedInput {
  Cine4D cine;
  std::optional<phantom::PhantomResult> truth;  // for a scene: its known motion and labels (its image is in `cine`)
  std::optional<dicom::ScanResult> scan;        // for a folder: every series found
};
// Throws dicom::ImportError, phantom::SceneError (one sentence each) or
// Cancelled. `keepTruth` false: a scene's truth is let go once its image is
// in `cine` (its displacement alone is three times the image).
LoadedInput loadStudyOrScene(const std::string& input, Progress& progress = Progress::none(), bool keepTruth = true);

} // namespace motiontf::gui
