#pragma once
// What the commands share: reading their input (a study folder, or a scene
// simulated with its truth) and their designs, turning refused input into
// one sentence and exit status 2, and painting without a display.
#include "StudyInput.h"
#include "TfDesign.h"

#include <functional>
#include <memory>

class QGuiApplication;

namespace motiontf::app {

using gui::loadStudyOrScene;

// Runs `body`; an ImportError, SceneError or std::invalid_argument is printed
// as "motiontf: <sentence>" and gives 2.
int refusingBadInput(const std::function<int()>& body);

// A design file, or the name of a preset (refused naming the presets).
tf::TfDesign designFrom(const std::string& presetOrFile);

// A QGuiApplication on the offscreen platform, for commands that paint text
// (fonts need one) where there may be no display.
class HeadlessGui {
public:
  HeadlessGui();
  ~HeadlessGui();

private:
  int argc_ = 1;
  char arg0_[9] = "motiontf";
  char* argv_[2] = {arg0_, nullptr};
  std::unique_ptr<QGuiApplication> app_;
};

} // namespace motiontf::app
