// motiontf render: one frame of a TF design, written as PNG (and the motion
// buffer as a two-component float .mha when asked). Flow is computed, through
// the cache, only when the design reads mu or gmu.
#include "Commands.h"

#include "CommandSupport.h"

#include "Attributes.h"
#include "CineLoader.h"
#include "Compose.h"
#include "FrameImage.h"
#include "FrameVolumes.h"
#include "HeartModel.h"
#include "MotionCache.h"
#include "OpenCLContext.h"
#include "PhantomSimulator.h"
#include "RayCaster.h"
#include "RayCasterOpenCL.h"

#include <QImage>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <optional>
#include <random>

namespace fs = std::filesystem;

namespace motiontf::app {

namespace {

tf::TfDesign designFrom(const std::string& name) {
  std::error_code ec;
  if (fs::is_regular_file(name, ec)) return tf::loadDesign(name);
  const auto presets = tf::presetNames();
  if (std::find(presets.begin(), presets.end(), name) != presets.end()) return tf::preset(name);
  std::string list;
  for (const auto& p : presets) list += (list.empty() ? "" : ", ") + p;
  throw std::invalid_argument("'" + name + "' is neither a design file nor a preset (presets: " + list + ")");
}

// Atomic: written beside the target, then renamed.
void writeAtomically(const fs::path& target, const std::function<bool(const fs::path&)>& write) {
  std::random_device rd;
  const fs::path tmp = target.string() + ".partial-" + std::to_string(rd());
  if (!write(tmp)) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw std::runtime_error(target.string() + ": could not be written");
  }
  fs::rename(tmp, target);
}

} // namespace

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
    std::error_code ec0;
    if (!a.cineOut.empty() && fs::exists(a.cineOut, ec0) && !fs::is_empty(a.cineOut, ec0))
      throw std::invalid_argument(a.cineOut.string() + " already exists and is not empty; choose a new folder");
    render::ComposeSettings cs;
    cs.history = a.history;
    cs.chain = !a.noChain;
    cs.validate();
    auto [cine, truth, scan] = loadStudyOrScene(a.input);
    const auto& g = cine.geometry();
    if (a.phase >= g.size[3]) throw std::invalid_argument("--phase " + std::to_string(a.phase) + " is beyond the study's " + std::to_string(g.size[3]) + " phases");
    std::optional<flow::MotionResult> motion;
    Progress progress([](double f, const std::string& what) { std::fprintf(stderr, "\r%-28s %3d%%", what.c_str(), int(f * 100)); });
    if (design.usesMotion() || !a.motionOut.empty() || (!a.cineOut.empty() && cs.chain)) {
      bool cached = false;
      motion = flow::cachedMotion(cine, flow::FlowParams{}, progress, &cached);
      std::fprintf(stderr, "\n%s\n", cached ? "motion: from the cache" : "motion: computed and cached");
    }
    Attributes attrs(cine, [&]() -> const MotionField4D& { return motion->field; });
    unsigned uses = design.attributes() | (a.shading ? unsigned(tf::UsesI) : 0u);
    const auto scales = render::studyScales(attrs, g.size[3], uses);
    render::FrameVolumes fv = render::frameVolumes(attrs, g, a.phase, uses, scales, motion ? &motion->field : nullptr);
    if (truth) {
      fv.labels.assign(truth->labelsOf(a.phase), truth->labelsOf(a.phase) + g.voxelsPerPhase());
      fv.heartLabel = phantom::Myocardium;
    }
    const render::Camera cam = render::orbitCamera(fv.grid, a.width, a.height, a.azimuth, a.elevation, !a.parallel);
    if (!a.cineOut.empty()) {
      // The whole cycle through the composer; the last n-1 phases play first
      // (the cycle is periodic), so phase 0 already has its full history.
      cs.kdeRadiusPx = render::kdeRadiusForFlowWindow(cam, fv.grid, flow::FlowParams{}.windowVoxels);
      render::Composer composer(cs);
      const std::size_t T = g.size[3], pre = std::min<std::size_t>(T - 1, std::size_t(cs.history - 1));
      std::random_device rd;
      const fs::path tmp = a.cineOut.string() + ".partial-" + std::to_string(rd());
      fs::create_directories(tmp);
      std::optional<render::OpenCLRayCaster> rc;
      if (!a.reference && ocl::Context::shared()) rc.emplace();
      double ms = 0;
      for (std::size_t k = 0; k < pre + T; ++k) {
        const std::size_t t = (k + T - pre) % T;
        const render::FrameVolumes f = render::frameVolumes(attrs, g, t, uses, scales, motion ? &motion->field : nullptr);
        const auto c0 = std::chrono::steady_clock::now();
        render::FrameBuffers fb;
        if (rc) {
          rc->setInputs(design, f.inputs(), s);
          fb = rc->render(cam);
        } else {
          fb = render::raycastReference(design, f.inputs(), cam, s);
        }
        const std::vector<float> composed = composer.push(std::move(fb), {cine.seriesInstanceUid, design.key(), "orbit", t, T});
        ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - c0).count();
        if (k < pre) continue;
        char name[32];
        std::snprintf(name, sizeof name, "phase_%03zu.png", t);
        if (!gui::frameToImage(composed, a.width, a.height).save(QString::fromStdString((tmp / name).string()), "PNG")) {
          fs::remove_all(tmp, ec0);
          throw std::runtime_error((tmp / name).string() + ": could not be written");
        }
      }
      fs::rename(tmp, a.cineOut);
      std::printf("Rendered the cycle of '%s' (%zu phases, %dx%d, chain of flow %s, history %d, KDE window %.1f px) in %.0f ms per frame: %s\n", design.name.c_str(),
                  T, a.width, a.height, cs.chain ? "on" : "off", cs.history, cs.kdeRadiusPx, ms / double(pre + T), a.cineOut.c_str());
      return 0;
    }
    const auto t0 = std::chrono::steady_clock::now();
    render::FrameBuffers fb = (a.reference || !ocl::Context::shared()) ? render::raycastReference(design, fv.inputs(), cam, s)
                                                                        : render::raycastOpenCL(design, fv.inputs(), cam, s);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    const QImage img = gui::frameToImage(fb.colour, a.width, a.height);
    writeAtomically(a.out, [&](const fs::path& p) { return img.save(QString::fromStdString(p.string()), "PNG"); });
    std::printf("Rendered '%s' (colour %s, opacity %s, %s map) at phase %zu, %dx%d, in %.0f ms (%s): %s\n", design.name.c_str(), design.colour.text().c_str(),
                design.opacity.text().c_str(), design.colourMap.name().c_str(), a.phase, a.width, a.height, ms,
                (a.reference || !ocl::Context::shared()) ? "double-precision reference" : ocl::Context::shared()->info().name.c_str(), a.out.c_str());
    if (!a.motionOut.empty()) {
      // Two float components per pixel (pixels per frame), MetaImage.
      writeAtomically(a.motionOut, [&](const fs::path& p) {
        std::ofstream o(p, std::ios::binary);
        o << "ObjectType = Image\nNDims = 2\nDimSize = " << a.width << " " << a.height
          << "\nElementNumberOfChannels = 2\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n";
        o.write(reinterpret_cast<const char*>(fb.motion.data()), std::streamsize(fb.motion.size() * sizeof(float)));
        return bool(o.flush());
      });
      std::printf("  motion buffer (pixels per frame, rows bottom-up): %s\n", a.motionOut.c_str());
    }
    if (truth) {
      double total = 0, heart = 0;
      for (std::size_t i = 0; i < fb.opacity.size(); ++i) total += fb.opacity[i], heart += fb.labelOpacity[i];
      std::printf("  heart visibility: %.1f%% of the composited opacity comes from myocardium\n", total > 0 ? 100 * heart / total : 0.0);
    }
    return 0;
  });
}

} // namespace motiontf::app
