#include "Commands.h"

#include "CommandSupport.h"

#include "PhantomWriter.h"

#include <chrono>
#include <cstdio>

namespace motiontf::app {

int runPhantom(const PhantomArgs& args) {
  return refusingBadInput([&]() -> int {
    const phantom::Scene scene = phantom::loadScene(args.scene);
    requireNewFolder(args.out);  // before the simulation, not after it
    Progress progress = progressLine();
    CancelOnSignals cancelOnSignals(progress);  // Ctrl-C and SIGTERM: the folder half written is removed
    try {
      const auto t0 = std::chrono::steady_clock::now();
      phantom::PhantomResult ph = phantom::simulatePhantom(scene, progress);
      const double simSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      phantom::writePhantom(ph, args.out, progress);
      endProgressLine();
      const auto& g = ph.image.geometry();
      std::printf("Phantom '%s': %zu x %zu x %zu voxels x %zu phases, simulated in %.2f s, written to %s\n", scene.name.c_str(), g.size[0],
                  g.size[1], g.size[2], g.size[3], simSeconds, args.out.c_str());
      std::string passes;
      for (const auto& p : ph.passesRun) passes += (passes.empty() ? "" : ", ") + p;
      std::printf("  effect passes run: %s\n", passes.empty() ? "none" : passes.c_str());
      return 0;
    } catch (const Cancelled&) {
      endProgressLine();
      std::fprintf(stderr, "motiontf: phantom cancelled; %s was not written\n", args.out.c_str());
      return 130;
    }
  });
}

} // namespace motiontf::app
