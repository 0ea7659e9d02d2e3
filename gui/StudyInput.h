#pragma once
// Reading what a user names: a study folder (DICOM), or a phantom scene
// (file or built-in name) simulated with its truth. Shared by the viewer and
// the command-line tools.
#include "Cine4D.h"
#include "DicomScanner.h"
#include "PhantomSimulator.h"
#include "Progress.h"
#include "StudyReference.h"

#include <optional>
#include <string>

namespace motiontf::gui {

struct LoadedInput {
  Cine4D cine;
  std::optional<phantom::PhantomResult> truth;  // for a scene: its known motion and labels (its image is in `cine`)
  std::optional<dicom::ScanResult> scan;        // for a folder: every series found
  std::string source;                           // what was loaded: the path a study reference led to, else the input
};
// Throws dicom::ImportError, phantom::SceneError (one sentence each) or
// Cancelled. `keepTruth` false: a scene's truth is let go once its image is
// in `cine` (its displacement alone is three times the image).
LoadedInput loadStudyOrScene(const std::string& input, Progress& progress = Progress::none(), bool keepTruth = true);

// How a study is remembered (the recent list, sessions) without the patient's
// identity: study folders are often named by the patient. A path that
// repeats the name, ID or birth date of its first image (StudyLabel.h) is
// remembered as a reference instead,
//   motiontf-study:series=<hash of the Series Instance UID>;below=<folder>
// (a stack of single-slice series: by its study and its key), <folder>
// being the nearest folder above it whose path repeats none of them. Any
// other path, and a scene, is remembered as it is. loadStudyOrScene takes a
// reference and finds the series below its folder again (at most six
// folders deep). (The reference's text: StudyReference.h.)
std::string rememberedStudy(const std::string& source, const dicom::ScanResult* scan);

} // namespace motiontf::gui
