#pragma once
// What StudyViewer's three source files share (private to gui/):
// StudyViewer.cpp (study, layout, views, sessions), StudyViewerDesign.cpp
// (the design editor) and StudyViewerFrames.cpp (frames and playback).
#include "BackgroundWork.h"
#include "DesignHistory.h"
#include "FramePipeline.h"
#include "FrameWorker.h"
#include "SessionFile.h"
#include "StudyViewer.h"
#include "ViewerControls.h"
#include "ViewportScene.h"

#include <QTimer>

#include <chrono>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <future>
#include <vector>

namespace motiontf::gui {

// One viewport: its design and history, its VTK scene, its frame worker.
struct Viewport {
  tf::TfDesign design = tf::preset("fig10-standard-dvr");
  DesignHistory history;
  std::unique_ptr<ViewportScene> scene;
  FrameWorker worker;
  bool standardDvr = false;
  int phaseOffset = 0;         // when phases are unlinked
  bool dirty = false;          // a frame was asked for while the worker was busy
  bool showing = false;        // the job in flight is one to show (not a background fill)
  bool fallbackSaid = false;   // the status said the CPU reference took over from the device (once a study)
  // Its design was edited: the next frame is a preview at half the size (a
  // quarter while `dragging`: the edit came under kDragPause after the one
  // before), refined as soon as it lands with no newer edit waiting (in a
  // drag, once kDragPause has passed since the last edit). A single edit
  // whose full frame comes within the edit budget goes straight to it
  // (StudyViewer::setEditBudgetMs).
  bool preview = false, dragging = false;
  double fullFrameMs = kNotMeasured;  // the last full-size frame shown: its time in the worker plus on screen
  double onScreenMs = kNotMeasured;   // the last frame shown: its time on the GUI thread
  static constexpr double kNotMeasured = std::numeric_limits<double>::infinity();
  bool refineDue = false;  // a drag's preview landed: its full frame waits for the edits to pause
  std::chrono::steady_clock::time_point lastEdit{};
  StudyViewer::ShownFrame shown;
};

struct StudyViewer::Impl {
  std::shared_ptr<const Cine4D> cine;
  std::shared_ptr<LoadedInput> loaded;           // keeps what the cine came with
  std::shared_ptr<render::StudyInputs> study;
  std::shared_ptr<const flow::MotionResult> motion;
  BackgroundWork* work = nullptr;
  ViewerControls ui;
  render::ComposeSettings compose;
  std::vector<std::unique_ptr<Viewport>> viewports;
  int phase = 0, visible = 1, active = 0;
  bool linked = true, phasesLinked = true;
  bool interactive = false;  // the camera is moving: half resolution, refined when it rests
  bool renderPending = false;
  std::uint64_t requests = 0;  // frames asked for so far (FrameJob::serial)
  // The cycle fills only once the viewer has rested this long after the last frame asked for
  // (an edit, a step, a camera move): the next edit then finds the worker free.
  static constexpr std::chrono::milliseconds kFillAfterRest{300};
  // Edits closer together than this are a drag (or typing).
  static constexpr std::chrono::milliseconds kDragPause{100};
  double editBudgetMs = 50;  // StudyViewer::setEditBudgetMs
  std::chrono::steady_clock::time_point lastShowRequest{};
  QTimer *refine = nullptr, *framePoll = nullptr, *playTimer = nullptr, *histogramPoll = nullptr;
  std::future<std::vector<double>> histogram;  // the opacity histogram being computed
  bool histogramAgain = false;                 // the design changed while it was
  bool histogramDeferred = false;              // asked for while frames were being made: made once they are
  QString error;
  std::string source;                  // what is open: an absolute path (the folder a reference led to, once loaded) or a scene
  std::optional<Session> pendingSession;  // applied once the study has loaded
  // Why this study has no motion when it was cancelled or failed (empty:
  // none was stopped); edits then leave it so, until Compute motion.
  QString motionStopped;
  QString loadNotes;  // " Note: ..." of the loader's warnings, kept after the status moves on
  std::string remembered;  // how the loaded study is remembered, without identity (StudyInput.h)
  // Undo steps: one per gesture, not per event. A drag of the curve (one
  // mouse press) is one step, and so is a run of keystrokes in one
  // expression field with no pause over kTypingPause.
  bool mergeEdit = false;   // set by the editors for the edit under way
  int lastCurveGesture = -1;
  int lastTextField = 0;    // 1 opacity, 2 colour: the field of the last edit, 0 another kind
  std::chrono::steady_clock::time_point lastTextEdit{};
  static constexpr std::chrono::milliseconds kTypingPause{1500};
  Viewport& current() { return *viewports[size_t(active)]; }
};

} // namespace motiontf::gui
