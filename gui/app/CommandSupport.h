#pragma once
// What the flow and render commands share: reading their input (a study
// folder, or a scene simulated with its truth), and turning refused input
// into one sentence and exit status 2.
#include "StudyInput.h"

#include <functional>

namespace motiontf::app {

using gui::loadStudyOrScene;

// Runs `body`; an ImportError, SceneError or std::invalid_argument is printed
// as "motiontf: <sentence>" and gives 2.
int refusingBadInput(const std::function<int()>& body);

} // namespace motiontf::app
