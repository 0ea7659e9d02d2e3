#pragma once
// A viewer session as data: the open study, the layout, each viewport's
// design and camera, the phase. Pure to and from JSON (version 1); the
// viewer applies it.
#include "TfDesign.h"

#include <array>
#include <string>
#include <vector>

namespace motiontf::gui {

struct SessionCamera {
  std::array<double, 3> position{0, 0, 1}, focalPoint{0, 0, 0}, viewUp{0, 1, 0};
  double viewAngle = 30;
};

struct SessionView {
  tf::TfDesign design;
  bool standardDvr = false;
  SessionCamera camera;
  int phaseOffset = 0;  // when phases are unlinked
};

struct Session {
  std::string study;  // what was opened: a path (relative to the session file when written) or a scene name
  int viewports = 1;
  bool camerasLinked = true, phasesLinked = true;
  int phase = 0;
  std::vector<SessionView> views;
};

std::string sessionToJson(const Session& s);
// Throws std::invalid_argument "SOURCE: ..." (one sentence naming the field)
// for anything but a version 1 session whose every field can be applied:
// designs that parse, 1, 2 or 4 viewports with a view each, cameras VTK can
// place, phases and offsets in 0..kMaxPhases (wrapped onto the study's cycle
// when applied, the one thing the file cannot know). So a session is refused
// before anything in the viewer changes.
constexpr int kMaxPhases = 10000;
Session parseSession(const std::string& json, const std::string& source);
// Writes `s` to `path` whole or not at all (AtomicFile.h): a process killed
// while saving leaves the previous session. Throws std::runtime_error naming the file.
void writeSessionFile(const Session& s, const std::string& path);

// A study folder is stored relative to the session file's folder, so that a
// project folder holding both can be moved or shared; scene names and paths
// on another file system root stay as they are.
std::string studyForSessionFile(const std::string& study, const std::string& sessionFile);
// The study a stored entry names: a relative path is resolved against the
// session file's folder when something is there; otherwise (a scene name) it
// is kept.
std::string studyFromSessionFile(const std::string& stored, const std::string& sessionFile);

} // namespace motiontf::gui
