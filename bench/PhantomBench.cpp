// Phantom generation time per shipped scene (256 x 256 x 12 x 25), and the
// time to write it (DICOM + truth .mha). Median of N runs, all threads.
#include "PhantomSimulator.h"
#include "PhantomWriter.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <thread>
#include <vector>
#include <unistd.h>

using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;

int main(int argc, char** argv) {
  int repeat = argc > 1 ? std::max(1, std::atoi(argv[1])) : 3;
  std::printf("| scene | effect passes | simulate (s, median of %d, %u threads) | write DICOM + truth (s) |\n", repeat,
              std::max(1u, std::thread::hardware_concurrency()));
  std::printf("|---|---|---|---|\n");
  for (const auto& name : motiontf::phantom::builtInSceneNames()) {
    auto scene = motiontf::phantom::loadScene(name);
    std::vector<double> times;
    motiontf::phantom::PhantomResult last;
    for (int r = 0; r < repeat; ++r) {
      auto t0 = Clock::now();
      last = motiontf::phantom::simulatePhantom(scene);
      times.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
    }
    std::sort(times.begin(), times.end());
    const fs::path out = fs::temp_directory_path() / ("motiontf-bench-phantom-" + std::to_string(::getpid()));
    auto t0 = Clock::now();
    motiontf::phantom::writePhantom(last, out);
    const double w = std::chrono::duration<double>(Clock::now() - t0).count();
    fs::remove_all(out);
    std::string passes;
    for (const auto& p : last.passesRun) passes += (passes.empty() ? "" : ", ") + p;
    std::printf("| %s | %s | %.2f | %.2f |\n", name.c_str(), passes.empty() ? "none" : passes.c_str(), times[times.size() / 2], w);
  }
  return 0;
}
