#pragma once
// Annotated cine loops out of the workstation: one front end of the frame
// pipeline. Every tile's frames come from its FramePipeline (composed from
// their full history, so the loop wraps without a jump); annotations are
// burned in with Qt's painter (each can be switched off; fonts scale with
// the output); render/export/LoopEncoder.h writes video, browser loops and
// PNG frames, dicom/SecondaryCapture.h the DICOM object. The format follows
// the extension of the output. Nothing is left half-written, and no
// patient identity goes into any byte: the study's pseudonym is the only
// label. Needs a QGuiApplication (the offscreen platform will do).
#include "FramePipeline.h"
#include "LoopEncoder.h"
#include "Progress.h"

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace motiontf::gui {

struct LoopAnnotations {
  bool phase = true;        // phase index and trigger time
  bool design = true;       // the design's name and expressions
  bool colourBar = true;    // with the expression driving the colour
  bool scaleBar = true;     // in mm, valid at the focal plane
  bool label = true;        // the study's pseudonym
  bool researchMark = true; // "research use only"
  std::string note;         // free text, none when empty
  bool any() const { return phase || design || colourBar || scaleBar || label || researchMark || !note.empty(); }
};

struct LoopTile {
  tf::TfDesign design;
  double azimuthDeg = 30, elevationDeg = 25;  // an orbit camera fitted to the study at the tile's size,
  std::optional<render::Camera> camera;       // unless a camera is given (the viewer's), resized to the tile
  int phaseOffset = 0;                        // phases unlinked in the viewer
};

struct LoopOptions {
  std::vector<LoopTile> tiles;  // 1, 2 (side by side) or 4 (2 x 2)
  int width = 1280, height = 720;
  int beats = 1;
  double fps = 0;               // 0: real time (the R-R interval over the phases) slowed down by `slowdown`
  double slowdown = 1;
  render::ComposeSettings compose;
  LoopAnnotations annotations;
  void validate() const;        // throws std::invalid_argument naming the option
};

struct LoopResult {
  render::LoopFormat format;
  std::size_t frames = 0;
  double fps = 0;               // as written
  int width = 0, height = 0;    // as encoded (video pads odd sizes)
  double seconds = 0, castSeconds = 0;  // all of it; the frame pipeline's share
  std::string fallbackReason;           // why the CPU reference made frames instead of the OpenCL device, if it did
};

// Throws std::invalid_argument (bad options, unknown format), std::runtime_error
// (one sentence: disk full, folder unwritable, codec missing) or Cancelled.
// Throws std::invalid_argument, in one sentence naming `out`, for a loop of
// a study of `phases` phases that cannot be made here: too large for one
// DICOM object, or frames that would take more memory than a study may
// (dicom::studyMemoryLimit). exportLoop calls it first; front ends call it
// too before computing motion for the loop.
void refuseLoopThatCannotFit(const LoopOptions& options, std::size_t phases, const std::filesystem::path& out);

LoopResult exportLoop(std::shared_ptr<render::StudyInputs> study, const LoopOptions& options, const std::filesystem::path& out,
                      Progress& progress = Progress::none());

// One sheet of that loop, at `phase`, as a PNG (a still for a figure, or the
// demo without a display): written whole or not at all. The result counts
// one frame, at the options' size. Throws as exportLoop does.
LoopResult exportStill(std::shared_ptr<render::StudyInputs> study, const LoopOptions& options, std::size_t phase, const std::filesystem::path& out);

} // namespace motiontf::gui
