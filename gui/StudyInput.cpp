#include "StudyInput.h"

#include "CineLoader.h"
#include "ImportError.h"
#include "Scene.h"

#include <filesystem>

namespace motiontf::gui {

LoadedInput loadStudyOrScene(const std::string& input, Progress& progress, bool keepTruth) {
  LoadedInput in;
  std::error_code ec;
  if (std::filesystem::is_directory(input, ec)) {
    in.scan = dicom::scanPath(input, progress);
    const dicom::SeriesScan* best = in.scan->bestCine();
    if (!best) throw dicom::ImportError(dicom::explainNoCine(*in.scan));
    in.cine = dicom::loadCine(*best, progress);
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
