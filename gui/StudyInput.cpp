#include "StudyInput.h"

#include "CineLoader.h"
#include "Scene.h"

#include <filesystem>

namespace motiontf::gui {

LoadedInput loadStudyOrScene(const std::string& input, Progress& progress) {
  LoadedInput in;
  std::error_code ec;
  if (std::filesystem::is_directory(input, ec)) {
    in.cine = dicom::loadCineFromPath(input, {}, progress);
  } else {
    progress.report(0, "simulating the phantom");
    in.truth = phantom::simulatePhantom(phantom::loadScene(input));
    in.cine = in.truth->image;
    progress.report(1, "phantom ready");
  }
  return in;
}

} // namespace motiontf::gui
