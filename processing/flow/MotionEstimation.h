#pragma once
// Flow for a whole cine study: every phase to the next (the last to the
// first: the cycle is periodic), on intensities normalised per study.
#include "Cine4D.h"
#include "LucasKanade3D.h"
#include "MotionField4D.h"
#include "Progress.h"

#include <string>
#include <vector>

namespace motiontf::flow {

struct IntensityScale {
  double low = 0, high = 1;  // the 1st and 99th percentiles of the study: I' = (I - low) / (high - low)
};
// Robust percentiles over the finite voxels of the study (at most 2^20 samples, evenly strided).
IntensityScale robustScale(const Cine4D& cine);

// Phase t of a study as a flow volume, normalised by `scale`.
Volume phaseVolume(const Cine4D& cine, std::size_t t, const IntensityScale& scale);

struct MotionResult {
  MotionField4D field;                       // mm, patient (LPS) axes, phase t -> t + 1
  std::vector<std::size_t> unsolved;         // per phase
  std::vector<std::string> warnings;
  std::string backend;                       // what computed it
  double secondsPerPair = 0;                 // all of it over the phases
  struct {
    double pairs = 0, closure = 0, evidence = 0;
  } seconds;                                 // wall time of each stage (0 when not run or from the cache)
};

// Throws Cancelled when progress is cancelled; then nothing is returned.
MotionResult estimateMotion(const Cine4D& cine, const FlowParams& params, Progress& progress = Progress::none(),
                            Backend backend = Backend::Auto);

} // namespace motiontf::flow
