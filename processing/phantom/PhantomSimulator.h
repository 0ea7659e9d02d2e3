#pragma once
// Renders a scene into a 4D cine, its true motion and its labels. Each
// effect is a separate pass that runs only when the scene lists it; the
// result records which passes ran.
#include "Cine4D.h"
#include "MotionField4D.h"
#include "Progress.h"
#include "Scene.h"

#include <cstdint>
#include <string>
#include <vector>

namespace motiontf::phantom {

struct PhantomResult {
  Scene scene;
  Cine4D image;                       // integer signal units, as a scanner stores them
  MotionField4D displacement;         // truth: phase t -> t + 1 (last -> first), mm
  std::vector<std::uint8_t> labels;   // [t][voxel]: 0 background, 1 static tissue, 2 myocardium, 3 blood pool
  std::vector<std::string> passesRun; // effect passes in the order they ran
  std::vector<double> contraction;    // per phase (nominal timing), 0 end-diastole .. 1 end-systole
  std::vector<double> cavityVolumeMm3;// LV cavity volume per phase as the scene defines it (analytic)
  std::size_t voxelsPerPhase = 0;     // of the grid, kept when the image is moved out

  const std::uint8_t* labelsOf(std::size_t t) const { return labels.data() + t * voxelsPerPhase; }
};

struct SimulateOptions {
  int threads = 0;                    // 0: hardware threads
};

PhantomResult simulatePhantom(const Scene& scene, Progress& progress = Progress::none(), const SimulateOptions& options = {});

// The DICOM Series Instance UID of a scene (2.25 root + a hash of the scene):
// the same scene always gives the same UID, so caches keyed by it are reused.
std::string phantomSeriesUid(const Scene& scene);

} // namespace motiontf::phantom
