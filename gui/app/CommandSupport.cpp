#include "CommandSupport.h"

#include "CineLoader.h"
#include "ImportError.h"
#include "Scene.h"

#include <filesystem>
#include <iostream>

namespace motiontf::app {

LoadedInput loadStudyOrScene(const std::string& input) {
  LoadedInput in;
  std::error_code ec;
  if (std::filesystem::is_directory(input, ec)) {
    in.cine = dicom::loadCineFromPath(input);
  } else {
    in.truth = phantom::simulatePhantom(phantom::loadScene(input));
    in.cine = in.truth->image;
  }
  return in;
}

int refusingBadInput(const std::function<int()>& body) {
  try {
    return body();
  } catch (const dicom::ImportError& e) {
    std::cerr << "motiontf: " << e.what() << "\n";
  } catch (const phantom::SceneError& e) {
    std::cerr << "motiontf: " << e.what() << "\n";
  } catch (const std::invalid_argument& e) {
    std::cerr << "motiontf: " << e.what() << "\n";
  }
  return 2;
}

} // namespace motiontf::app
