#include "Commands.h"

#include "CommandSupport.h"

#include "AtomicFile.h"

#include "CineLoader.h"
#include "HeartModel.h"
#include "LucasKanade3D.h"
#include "MotionCache.h"
#include "MotionFieldIO.h"
#include "OpenCLContext.h"
#include "PhantomSimulator.h"


#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <random>

namespace fs = std::filesystem;

namespace motiontf::app {
int runDevice() {
  if (auto* c = ocl::Context::shared()) {
    const auto& i = c->info();
    std::printf("OpenCL device: %s (%s)\n  platform: %s\n  version: %s, driver %s\n  compute units: %u, global memory: %.1f GiB, double precision: %s\n",
                i.name.c_str(), i.type.c_str(), i.platform.c_str(), i.version.c_str(), i.driver.c_str(), i.computeUnits,
                double(i.globalMemoryBytes) / (1024.0 * 1024 * 1024), i.doublePrecision ? "yes" : "no");
  } else {
    std::printf("OpenCL: none. %s\n", ocl::Context::unavailableReason().c_str());
  }
  return 0;
}

int runFlow(const FlowArgs& a) {
  return refusingBadInput([&]() -> int {
    flow::FlowParams p;
    p.levels = a.levels;
    p.iterations = a.iterations;
    p.throughPlaneIterations = a.throughPlaneIterations;
    if (a.windowMmGiven && (a.window[0] != 0 || a.window[1] != 0))
      throw std::invalid_argument("--window-mm sets the in-plane window where --window gives 0; --window " + std::to_string(a.window[0]) + " " +
                                  std::to_string(a.window[1]) + " names it in voxels already: give one of the two.");
    p.windowVoxels = a.window;
    p.windowMm = a.windowMm;
    p.smoothness = a.smoothness;
    p.smoothSweeps = a.sweeps;
    p.finestInPlane = !a.finestSolvesZ;
    p.validate();
    requireNewFolder(a.out);
    // Ctrl-C and SIGTERM cancel from here on (before the loader or the
    // OpenCL runtime start threads): the motion stops, and a folder half
    // written is removed.
    Progress progress = progressLine();
    CancelOnSignals cancelOnSignals(progress);
    try {
      auto [cine, truth, scan, source] = loadStudyOrScene(a.input, progress);
      endProgressLine();
      bool fromCache = false;
      flow::MotionResult m = a.noCache ? flow::estimateMotion(cine, p, progress, a.reference ? flow::Backend::Reference : flow::Backend::Auto)
                                       : flow::cachedMotion(cine, p, progress, &fromCache);
      endProgressLine();
      const auto nt = m.field.geometry.size[3];
      writeFolderAtomically(a.out, [&](const fs::path& tmp) {
        // One after the other: ITK's writers set up process-wide singletons on
        // first use, which two threads at once corrupt (a hang at exit).
        for (std::size_t t = 0; t < nt; ++t) {
          progress.checkCancelled();
          char name[64];
          std::snprintf(name, sizeof name, "displacement_t%02zu.mha", t);
          writeDisplacementMha(m.field, t, tmp / name);
        }
      });
      std::printf("Motion of %zu phases (%s, %.2f s per phase pair%s) written to %s\n", nt, m.backend.c_str(), m.secondsPerPair,
                  fromCache ? ", from the cache" : "", a.out.c_str());
      if (!fromCache)
        std::printf("  time: phase pairs %.2f s, cycle closure %.2f s, motion evidence %.2f s\n", m.seconds.pairs, m.seconds.closure, m.seconds.evidence);
      std::size_t unsolved = 0;
      for (auto u : m.unsolved) unsolved += u;
      std::printf("  unsolved voxels: %.1f%% (flat or featureless: zero flow, confidence 0)\n",
                  100.0 * double(unsolved) / double(cine.geometry().voxelsPerPhase() * nt));
      for (const auto& w : cine.warnings) std::printf("  note: %s\n", w.c_str());
      for (const auto& w : m.warnings) std::printf("  note: %s\n", w.c_str());
      if (truth) {
        // Beside what no motion at all would score (the truth's own length), for scale.
        std::vector<double> e, none;
        for (std::size_t t = 0; t < nt; ++t)
          for (std::size_t i = 0; i < cine.geometry().voxelsPerPhase(); ++i)
            if (truth->labelsOf(t)[i] == phantom::Myocardium) {
              const float* u = truth->displacement.phase(t) + 3 * i;
              const float* v = m.field.phase(t) + 3 * i;
              e.push_back(std::hypot(u[0] - v[0], u[1] - v[1], u[2] - v[2]));
              none.push_back(std::hypot(u[0], u[1], u[2]));
            }
        if (!e.empty()) {
          std::nth_element(e.begin(), e.begin() + long(e.size() / 2), e.end());
          std::nth_element(none.begin(), none.begin() + long(none.size() / 2), none.end());
          std::printf("  against the phantom's truth: myocardium end-point error median %.3f mm (no motion: %.3f mm)\n", e[e.size() / 2], none[none.size() / 2]);
        }
      }
      return 0;
    } catch (const Cancelled&) {
      endProgressLine();
      std::fprintf(stderr, "motiontf: flow cancelled; %s was not written\n", a.out.c_str());
      return 130;
    }
  });
}

} // namespace motiontf::app
