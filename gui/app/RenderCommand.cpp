// motiontf render: one frame of a TF design, written as PNG (and the motion
// buffer as a two-component float .mha when asked), or the whole cycle
// composed through the chain of flow. Flow is computed, through the cache,
// only when the design reads motion (mu, gmu or ev) or the chain needs it.
#include "Commands.h"

#include "CommandSupport.h"

#include "AtomicFile.h"
#include "FrameImage.h"
#include "FramePipeline.h"
#include "HeartModel.h"
#include "MotionCache.h"
#include "MotionFieldIO.h"
#include "PhantomSimulator.h"

#include <QImage>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>

namespace fs = std::filesystem;

namespace motiontf::app {

int runRender(const RenderArgs& a) {
  return refusingBadInput([&]() -> int {
    const tf::TfDesign design = designFrom(a.design);
    render::RenderSettings s;
    s.stepFraction = a.step;
    s.classification = a.pre ? render::Classification::Pre : render::Classification::Post;
    s.shading = a.shading;
    s.validate();
    if (a.width < 1 || a.height < 1 || a.width > 16384 || a.height > 16384) throw std::invalid_argument("--size must be 1 to 16384 pixels per side");
    if (a.out.empty() == a.cineOut.empty()) throw std::invalid_argument("give either --out FRAME.png or --cine FOLDER");
    if (!a.out.empty() && a.out.extension() != ".png") throw std::invalid_argument(a.out.string() + ": the image is written as PNG; name it *.png");
    if (a.out.empty()) requireNewFolder(a.cineOut);
    else requireNewFile(a.out);
    if (!a.motionOut.empty() && a.motionOut.extension() != ".mha")
      throw std::invalid_argument(a.motionOut.string() + ": the motion buffer is written as MetaImage; name it *.mha");
    if (!a.motionOut.empty()) requireNewFile(a.motionOut);
    render::ComposeSettings cs;
    cs.history = a.history;
    cs.chain = !a.noChain;
    cs.validate();
    // Ctrl-C and SIGTERM cancel from here on (before the loader or the
    // OpenCL runtime start threads): nothing half written is left.
    Progress progress = progressLine();
    CancelOnSignals cancelOnSignals(progress);
    try {
      auto loaded = std::make_shared<gui::LoadedInput>(gui::loadStudyOrScene(a.input, progress));
      const Cine4D& cine = loaded->cine;
      const auto& g = cine.geometry();
      endProgressLine();
      for (const auto& w : cine.warnings) std::fprintf(stderr, "note: %s\n", w.c_str());
      if (a.phase >= g.size[3]) throw std::invalid_argument("--phase " + std::to_string(a.phase) + " is beyond the study's " + std::to_string(g.size[3]) + " phases");
      auto study = std::make_shared<render::StudyInputs>(cine, loaded);
      if (design.usesMotion() || !a.motionOut.empty() || (!a.cineOut.empty() && cs.chain)) {
        bool cached = false;
        auto motion = std::make_shared<flow::MotionResult>(flow::cachedMotion(cine, flow::FlowParams{}, progress, &cached));
        endProgressLine();
        std::fprintf(stderr, "%s\n", cached ? "motion: from the cache" : "motion: computed and cached");
        study->setMotion(std::shared_ptr<const MotionField4D>(motion, &motion->field));
      }
      if (loaded->truth) study->setLabels([loaded](std::size_t t) { return loaded->truth->labelsOf(t); }, phantom::Myocardium);
      render::FramePipeline pipeline(study, a.reference ? Backend::Reference : Backend::Auto, cs);
      const render::View view{design, render::orbitCamera(study->grid(), a.width, a.height, a.azimuth, a.elevation, !a.parallel), s};
      if (!a.cineOut.empty()) {
        // The whole cycle through the pipeline: each phase composed with its
        // full history (the cycle is periodic, so phase 0's is the last phases).
        const std::size_t T = g.size[3];
        const auto c0 = std::chrono::steady_clock::now();
        writeFolderAtomically(a.cineOut, [&](const fs::path& tmp) {
          for (std::size_t t = 0; t < T; ++t) {
            progress.checkCancelled();
            const render::ComposedFrame f = pipeline.frame(view, t);
            char name[32];
            std::snprintf(name, sizeof name, "phase_%03zu.png", t);
            const QImage img(f.rgb.data(), f.width, f.height, 3 * f.width, QImage::Format_RGB888);
            if (!img.save(QString::fromStdString((tmp / name).string()), "PNG")) throw std::runtime_error((tmp / name).string() + ": could not be written");
          }
        });
        const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - c0).count();
        sayFallback(pipeline.fallbackReason());
        std::printf("Rendered the cycle of '%s' (%zu phases, %dx%d, chain of flow %s, history %d, KDE window %.1f px) in %.0f ms per frame: %s\n", design.name.c_str(),
                    T, a.width, a.height, cs.chain ? "on" : "off", cs.history, pipeline.kdeRadius(view.camera), ms / double(T), a.cineOut.c_str());
        return 0;
      }
      progress.checkCancelled();
      const auto t0 = std::chrono::steady_clock::now();
      const render::FrameBuffers fb = pipeline.raycast(view, a.phase);
      progress.checkCancelled();
      const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      sayFallback(pipeline.fallbackReason());
      const QImage img = gui::frameToImage(fb.colour, a.width, a.height);
      writeFileAtomically(a.out, [&](const fs::path& p) { return img.save(QString::fromStdString(p.string()), "PNG"); });
      std::printf("Rendered '%s' (colour %s, opacity %s, %s map) at phase %zu, %dx%d, in %.0f ms (%s): %s\n", design.name.c_str(), design.colour.text().c_str(),
                  design.opacity.text().c_str(), design.colourMap.name().c_str(), a.phase, a.width, a.height, ms, pipeline.backendDescription().c_str(), a.out.c_str());
      if (!a.motionOut.empty()) {
        // Two float components per pixel (pixels per frame), MetaImage.
        writeFileAtomically(a.motionOut, [&](const fs::path& p) {
          writeScreenMotionMha(fb.motion.data(), std::size_t(a.width), std::size_t(a.height), p);
          return true;
        });
        std::printf("  motion buffer (pixels per frame, rows bottom-up): %s\n", a.motionOut.c_str());
      }
      if (loaded->truth) {
        double total = 0, heart = 0;
        for (std::size_t i = 0; i < fb.opacity.size(); ++i) total += fb.opacity[i], heart += fb.labelOpacity[i];
        std::printf("  heart visibility: %.1f%% of the composited opacity comes from myocardium\n", total > 0 ? 100 * heart / total : 0.0);
      }
      return 0;
    } catch (const Cancelled&) {
      endProgressLine();
      std::fprintf(stderr, "motiontf: render cancelled; %s was not written\n", (a.out.empty() ? a.cineOut : a.out).c_str());
      return 130;
    }
  });
}

} // namespace motiontf::app
