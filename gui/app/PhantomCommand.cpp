#include "Commands.h"

#include "PhantomWriter.h"

#include <chrono>
#include <cstdio>
#include <iostream>

namespace motiontf::app {

int runPhantom(const PhantomArgs& args) {
  try {
    const phantom::Scene scene = phantom::loadScene(args.scene);
    auto t0 = std::chrono::steady_clock::now();
    int lastPercent = -1;
    Progress progress([&](double f, const std::string& what) {
      const int p = int(f * 100);
      if (p / 10 != lastPercent / 10) std::fprintf(stderr, "\r%-24s %3d%%", what.c_str(), p);
      lastPercent = p;
    });
    phantom::PhantomResult ph = phantom::simulatePhantom(scene, progress);
    const double simSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    phantom::writePhantom(ph, args.out, progress);
    std::fprintf(stderr, "\n");
    const auto& g = ph.image.geometry();
    std::printf("Phantom '%s': %zu x %zu x %zu voxels x %zu phases, simulated in %.2f s, written to %s\n", scene.name.c_str(), g.size[0],
                g.size[1], g.size[2], g.size[3], simSeconds, args.out.c_str());
    std::string passes;
    for (const auto& p : ph.passesRun) passes += (passes.empty() ? "" : ", ") + p;
    std::printf("  effect passes run: %s\n", passes.empty() ? "none" : passes.c_str());
    return 0;
  } catch (const phantom::SceneError& e) {
    std::cerr << "motiontf: " << e.what() << "\n";
    return 2;
  }
}

} // namespace motiontf::app
