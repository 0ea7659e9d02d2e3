#pragma once
// What the flow and render commands share: reading their input (a study
// folder, or a scene simulated with its truth), and turning refused input
// into one sentence and exit status 2.
#include "Cine4D.h"
#include "PhantomSimulator.h"

#include <functional>
#include <optional>
#include <string>

namespace motiontf::app {

struct LoadedInput {
  Cine4D cine;
  std::optional<phantom::PhantomResult> truth;  // for a scene: its known motion and labels
};
LoadedInput loadStudyOrScene(const std::string& input);

// Runs `body`; an ImportError, SceneError or std::invalid_argument is printed
// as "motiontf: <sentence>" and gives 2.
int refusingBadInput(const std::function<int()>& body);

} // namespace motiontf::app
