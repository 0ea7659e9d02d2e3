#pragma once
// The cardiac cycle is periodic: tissue chained once round all phases must
// come back to where it started. Pair-by-pair flow does not know that, and
// its small errors add up round the cycle. This spreads each trajectory's
// drift evenly over its steps: for every voxel y of phase t, the chain of
// fields from t round the cycle ends at y + d_t(y); the field of phase t is
// corrected by -d_t(y) / phases. One pass removes the drift to first order
// (the chain is re-sampled along moved trajectories only at second order).
// It reads the fields as they were before any correction, so the result
// does not depend on the order of the phases. Two implementations of the
// same chains, both in float: resources/kernels/cycle_closure.cl (Auto's
// choice on a GPU) and the plain C++ here (on every core, trajectories side
// by side in the processor's vector lanes; Auto's choice on a CPU device,
// where it is the faster).
#include "Backend.h"
#include "MotionField4D.h"
#include "Progress.h"

#include <array>
#include <cstddef>
#include <string>
#include <vector>

namespace motiontf::flow {

void closeCycle(MotionField4D& field, Progress& progress = Progress::none(), Backend backend = Backend::Auto);

namespace detail {

// The C++ chains' step is built once per instruction set (AVX-512, AVX2,
// the baseline), and the widest this processor runs is used: their names,
// the widest first, and one step of trajectories X, Y, Z (voxels) through
// a field (mm, LPS; `toVoxels` row-major, LPS mm to voxels) in a named one,
// for tests that they give the same bits.
std::vector<std::string> closureStepVariants();
void closureStep(const std::string& variant, const float* field, const std::array<std::size_t, 3>& size, const float* toVoxels, std::vector<float>& X,
                 std::vector<float>& Y, std::vector<float>& Z);

} // namespace detail

} // namespace motiontf::flow
