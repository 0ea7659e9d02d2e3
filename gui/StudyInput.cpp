#include "StudyInput.h"

#include "CineLoader.h"
#include "ImportError.h"
#include "Scene.h"

#include <filesystem>

namespace motiontf::gui {

LoadedInput loadStudyOrScene(const std::string& input, Progress& progress, bool keepTruth) {
  LoadedInput in;
  std::error_code ec;
  // A folder, or a file that is not a scene (.json): DICOM. A single file
  // is refused as what it is (one image, or not DICOM), not as bad JSON.
  const bool dicomPath = std::filesystem::is_directory(input, ec) ||
                         (std::filesystem::is_regular_file(input, ec) && std::filesystem::path(input).extension() != ".json");
  if (dicomPath) {
    in.scan = dicom::scanPath(input, progress);
    const dicom::SeriesScan* best = in.scan->bestCine();
    if (!best) throw dicom::ImportError(dicom::explainNoCine(*in.scan));
    in.cine = dicom::loadCine(*best, progress);
    // A folder that holds more than one cine (two patients, or two
    // acquisitions): the largest is used, and the others are said.
    std::vector<std::string> others;
    for (const auto& s : in.scan->series)
      if (&s != best && s.layout.usable)
        others.push_back("series " + (s.seriesNumber ? std::to_string(*s.seriesNumber) : s.seriesInstanceUid) + " (" + std::to_string(s.images.size()) +
                         " images, study " + s.studyLabel + ")");
    if (!others.empty()) {
      std::string w = "the folder holds " + std::to_string(others.size() + 1) + " cine series; series " +
                      (best->seriesNumber ? std::to_string(*best->seriesNumber) : best->seriesInstanceUid) + " (" + std::to_string(best->images.size()) +
                      " images, study " + best->studyLabel + ") was used, not ";
      for (std::size_t k = 0; k < others.size(); ++k) w += (k ? ", " : "") + others[k];
      in.cine.warnings.push_back(w + ".");
    }
  } else {
    progress.report(0, "simulating the phantom");
    in.truth = phantom::simulatePhantom(phantom::loadScene(input));
    in.cine = std::move(in.truth->image);
    if (!keepTruth) in.truth.reset();
    progress.report(1, "phantom ready");
  }
  return in;
}

} // namespace motiontf::gui
