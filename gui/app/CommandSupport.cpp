#include "CommandSupport.h"

#include "ImportError.h"
#include "Scene.h"

#include <iostream>

namespace motiontf::app {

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
