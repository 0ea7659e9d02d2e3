// motiontf export: an annotated cine loop of one to four designs, through
// the frame pipeline, as MP4, WebM, an animated PNG, PNG frames or a DICOM
// secondary capture (by the extension of --out). No display needed; Ctrl-C
// cancels and leaves nothing behind.
#include "Commands.h"

#include "CommandSupport.h"

#include "LoopExport.h"
#include "MotionCache.h"

#include <atomic>
#include <csignal>
#include <cstdio>
#include <thread>


namespace motiontf::app {


int runExport(const ExportArgs& a) {
  return refusingBadInput([&]() -> int {
    gui::LoopOptions o;
    for (const auto& d : a.designs) o.tiles.push_back({designFrom(d), a.azimuth, a.elevation, std::nullopt, 0});
    o.width = a.width, o.height = a.height, o.beats = a.beats, o.fps = a.fps, o.slowdown = a.slowdown;
    o.compose.chain = !a.noChain;
    o.compose.history = a.history;
    o.annotations.note = a.note;
    for (const auto& h : a.hide) {
      if (h == "phase") o.annotations.phase = false;
      else if (h == "design") o.annotations.design = false;
      else if (h == "colourbar") o.annotations.colourBar = false;
      else if (h == "scalebar") o.annotations.scaleBar = false;
      else if (h == "label") o.annotations.label = false;
      else if (h == "mark") o.annotations.researchMark = false;
      else if (h == "all") o.annotations = gui::LoopAnnotations{false, false, false, false, false, false, ""};
      else throw std::invalid_argument("--hide " + h + ": name phase, design, colourbar, scalebar, label, mark or all");
    }
    o.validate();
    // An unknown format, or a folder that cannot take the loop, is refused before any work.
    if (render::loopFormatFor(a.out) == render::LoopFormat::PngFrames) requireNewFolder(a.out);
    else requireNewFile(a.out);
    Progress progress = progressLine();
    CancelOnSignals cancelOnSignals(progress);
    HeadlessGui headless;
    try {
      auto loaded = std::make_shared<gui::LoadedInput>(loadStudyOrScene(a.input, progress, false));
      endProgressLine();
      for (const auto& w : loaded->cine.warnings) std::fprintf(stderr, "note: %s\n", w.c_str());
      auto study = std::make_shared<render::StudyInputs>(loaded->cine, loaded);
      gui::refuseLoopThatCannotFit(o, study->phases(), a.out);  // before the motion
      bool needsMotion = o.compose.chain;
      for (const auto& t : o.tiles) needsMotion = needsMotion || t.design.usesMotion();
      if (needsMotion) {
        bool cached = false;
        auto motion = std::make_shared<flow::MotionResult>(flow::cachedMotion(loaded->cine, flow::FlowParams{}, progress, &cached));
        endProgressLine();
        std::fprintf(stderr, "%s\n", cached ? "motion: from the cache" : "motion: computed and cached");
        study->setMotion(std::shared_ptr<const MotionField4D>(motion, &motion->field));
      }
      const gui::LoopResult r = gui::exportLoop(study, o, a.out, progress);
      endProgressLine();
      sayFallback(r.fallbackReason);
      std::printf("Exported %zu frames (%d beat%s, %.3f frames/s, %dx%d, %s, chain of flow %s) in %.1f s (casting and composing %.1f s): %s\n", r.frames, o.beats,
                  o.beats == 1 ? "" : "s", r.fps, r.width, r.height, render::loopFormatName(r.format), o.compose.chain ? "on" : "off", r.seconds, r.castSeconds,
                  a.out.c_str());
      return 0;
    } catch (const Cancelled&) {
      endProgressLine();
      std::fprintf(stderr, "motiontf: export cancelled; %s was not written\n", a.out.c_str());
      return 130;
    }
  });
}

} // namespace motiontf::app
