// Import speed beside dcm2niix on the same series, same run, same machine.
// Usage: bench_import [--repeat N] SERIES_DIR...   (prints a Markdown table)
// dcm2niix converts to an uncompressed NIfTI in a temporary folder; we scan
// and load into a Cine4D in memory. Both read every file of the series.
#include "CineLoader.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <unistd.h>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

static double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

int main(int argc, char** argv) {
  int repeat = 7;
  std::vector<fs::path> dirs;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--repeat" && i + 1 < argc) repeat = std::max(1, std::atoi(argv[++i]));
    else dirs.emplace_back(a);
  }
  if (dirs.empty()) {
    std::fprintf(stderr, "usage: bench_import [--repeat N] SERIES_DIR...\n");
    return 2;
  }
  const fs::path tmp = fs::temp_directory_path() / ("motiontf-bench-" + std::to_string(::getpid()));
  std::printf("| series | voxels | motiontf scan+load (ms, median of %d) | of which header scan (ms) | dcm2niix (ms, median of %d) | ratio |\n", repeat, repeat);
  std::printf("|---|---|---|---|---|---|\n");
  for (const auto& d : dirs) {
    std::vector<double> ours, scans, theirs;
    size_t voxels = 0;
    // One warm-up each so both read from the page cache.
    (void)motiontf::dicom::loadCineFromPath(d);
    fs::create_directories(tmp);
    const std::string cmd = "dcm2niix -z n -b n -f bench -o '" + tmp.string() + "' '" + d.string() + "' > /dev/null 2>&1";
    if (std::system(cmd.c_str()) != 0) std::fprintf(stderr, "dcm2niix failed on %s\n", d.c_str());
    for (int r = 0; r < repeat; ++r) {
      auto t0 = Clock::now();
      auto scan = motiontf::dicom::scanPath(d);
      auto t1 = Clock::now();
      auto cine = motiontf::dicom::loadCine(*scan.bestCine());
      auto t2 = Clock::now();
      voxels = cine.geometry().voxelsPerPhase() * cine.geometry().size[3];
      scans.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
      ours.push_back(std::chrono::duration<double, std::milli>(t2 - t0).count());
      fs::remove_all(tmp);
      fs::create_directories(tmp);
      auto t3 = Clock::now();
      int rc = std::system(cmd.c_str());
      auto t4 = Clock::now();
      if (rc != 0) std::fprintf(stderr, "dcm2niix failed on %s\n", d.c_str());
      theirs.push_back(std::chrono::duration<double, std::milli>(t4 - t3).count());
    }
    double a = median(ours), b = median(theirs);
    std::printf("| %s | %zu | %.1f | %.1f | %.1f | %.2f |\n", d.filename().c_str(), voxels, a, median(scans), b, a / b);
  }
  fs::remove_all(tmp);
  return 0;
}
