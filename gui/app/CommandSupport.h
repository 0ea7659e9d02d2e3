#pragma once
// What the commands share: reading their input (a study folder, or a scene
// simulated with its truth) and their designs, turning refused input into
// one sentence and exit status 2, and painting without a display.
#include "StudyInput.h"
#include "TfDesign.h"

#include <atomic>
#include <filesystem>
#include <functional>
#include <memory>
#include <thread>

#include <signal.h>

class QGuiApplication;

namespace motiontf::app {

using gui::loadStudyOrScene;

// Runs `body`; an ImportError, SceneError or std::invalid_argument is printed
// as "motiontf: <sentence>" and gives 2.
int refusingBadInput(const std::function<int()>& body);

// Refuses, before any work, an output whose folder could not take it: the
// folder that would hold `out` is missing, is a file, or is not writable
// (tried by making and removing a file there). An output that is itself a
// folder is made with the folders above it, so there the nearest folder
// that exists above it is the one that must take it.
void requireWritableFolderFor(const std::filesystem::path& out, bool outIsFolder = false);
// An output folder to be made whole: refused (std::invalid_argument) when it
// exists and is not empty, or cannot be made (requireWritableFolderFor).
void requireNewFolder(const std::filesystem::path& out);
// An output file: refused (std::invalid_argument) when a folder has its
// name, or its folder cannot take it (requireWritableFolderFor). A file of
// that name is replaced whole.
void requireNewFile(const std::filesystem::path& out);

// Progress on stderr. On a terminal, one line that rewrites itself ("what
// NN%"), `width` characters of `what` wide; elsewhere (a log, a pipe,
// `motiontf batch`), whole lines once the work has run for a second: one
// when a stage starts and then one every tenth of it. Reports may come from
// any thread.
Progress::Callback progressPrinter(int width = 28);
// Says on stderr, where `reason` is not empty, "motiontf: <reason>; the CPU
// reference made the frames instead." for a frame pipeline that fell back
// from the OpenCL device.
void sayFallback(const std::string& reason);
Progress progressLine();
// The end of a terminal's progress line: a newline where one is open, so that
// what comes next (a result, or the sentence of a refusal or failure) starts
// a line of its own; or the line wiped, where the work failed and its
// sentence is to be the only line.
void endProgressLine();
void wipeProgressLine();

// `name`, withheld (StudyLabel.h) when it repeats the patient identity of
// the input itself or of one of the first files below it (for text about a
// study whose series is not known).
std::string withheldFromAnyFile(const std::string& input, const std::string& name);
// A sentence with every word of it that repeats the patient identity of
// those files withheld (withholdIdentityWithin): for reasons and warnings
// that name files, whose own names or folders may carry the patient's ID.
std::string withheldWithinFromAnyFile(const std::string& input, std::string sentence);

// A design file, or the name of a preset (refused naming the presets).
tf::TfDesign designFrom(const std::string& presetOrFile);

// Ctrl-C and SIGTERM cancel `progress` while this lives. They are blocked in
// every thread (set before any is started, so the OpenCL runtime's and the
// kernel compiler's threads and handlers never see them) and taken by one
// thread that cancels the work; the work then removes what it had written.
class CancelOnSignals {
public:
  explicit CancelOnSignals(Progress& progress);
  ~CancelOnSignals();
  CancelOnSignals(const CancelOnSignals&) = delete;
  CancelOnSignals& operator=(const CancelOnSignals&) = delete;

private:
  sigset_t set_;
  std::atomic<bool> done_{false};
  std::thread waiter_;
};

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
