#pragma once
// Motion estimators no one here wrote, run on the same volumes as ours:
// ITK's diffeomorphic demons (3D) and OpenCV's per-slice 2D dense flow
// (Farneback, DIS), which cannot see through-plane motion.
#include "LucasKanade3D.h"

namespace motiontf::bench {

// Each returns mm per voxel (x, y, z), I(x) ~ J(x + v), like our flow.
std::vector<float> itkDiffeomorphicDemons(const flow::Volume& I, const flow::Volume& J, int iterations, double sigmaVoxels);
std::vector<float> opencvFarnebackPerSlice(const flow::Volume& I, const flow::Volume& J);
std::vector<float> opencvDisPerSlice(const flow::Volume& I, const flow::Volume& J);

} // namespace motiontf::bench
