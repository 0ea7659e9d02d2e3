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
// choice on a GPU) and the plain C++ here (on every core, a voxel's three
// components as one vector; Auto's choice on a CPU device, where it is the
// faster).
#include "Backend.h"
#include "MotionField4D.h"
#include "Progress.h"

namespace motiontf::flow {

void closeCycle(MotionField4D& field, Progress& progress = Progress::none(), Backend backend = Backend::Auto);

} // namespace motiontf::flow
