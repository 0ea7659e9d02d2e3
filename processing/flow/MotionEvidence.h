#pragma once
// What mu is made of besides |v|: per voxel, the evidence that the voxel is
// tissue and moved the way its flow says. Window flow gives every voxel its
// window's motion, so the heart's motion spreads a half-window into empty
// space and into static tissue beside it; the evidence stops mu at the wall.
//   tissue:    magnitude MR noise is Rician, Rayleigh where there is no
//              signal (Sijbers et al. 1998). Its scale sigma is the mode of
//              the background (the histogram's peak below the median); voxels below 2 sigma count as background,
//              above 4 sigma as tissue, linearly in between.
//   changed:   change detection against that noise: the frame difference
//              r0 = I(x) - J(x), as energy over the 3 x 3 in-plane
//              neighbourhood, must exceed what noise alone reaches with
//              probability 0.01 (2 sigma^2 times the chi^2_9 quantile);
//              the weight ramps from 0 there to 1 at twice it.
//   explained: the share of that change the displacement explains,
//              (E0 - Ev) / E0 clamped to [0, 1], E0 and Ev the energies of
//              r0 and of rv = I(x) - J(x + v) over the same neighbourhood. Static tissue (r0 ~ rv ~ noise), a
//              featureless region (r0 ~ 0) and a voxel carried along by a
//              neighbour's motion (rv >= r0) get ~0.
// evidence = tissue * changed * explained. Plain C++ for both flow backends: it reads
// the finished flow, one sample per voxel (across voxels in vector lanes
// where J is finite everywhere, with the same values as voxel by voxel).
#include "Cine4D.h"
#include "LucasKanade3D.h"
#include "MotionField4D.h"

#include <vector>

namespace motiontf::flow {

struct NoiseEstimate {
  double sigma = 0;       // Rician noise scale (raw units)
  double zero = 0;        // the intensity of no signal
  double tissueLow = 0;   // below this a voxel is background (zero + 2 sigma)
  double tissueHigh = 0;  // above this it is tissue (zero + 4 sigma)
  double floor = 0;       // the least sigma: 1/1000 of the 99th percentile
};

// First from the histogram of the whole study (about 2^20 evenly strided
// samples). Voxels at the study's lowest value are left out (masked or
// zero-filled regions carry no noise); sigma is the floor when the peak lies
// above a tenth of the 99th percentile (no dark background in view).
// Never below 1/1000 of the study's 99th percentile, so that a noise-free
// phantom still has a floor.
// Where the study has phases, the scale is also measured where it is seen
// directly: a static voxel differs between two phases by noise alone, so
// 1.4826 times the median of |I_t - I_t+1| / sqrt 2 is sigma. Over voxels in
// signal (both values above the tissue ramp and above the median: the
// Gaussian regime of Rician noise), of those the flatter half by in-plane
// gradient, where motion changes little, and in the quietest pair of phases
// (diastasis). Each estimate fails upward only: this one where most of the
// view moves (a heart-filled view), the mode where the scanner masked the
// air outside the body so that what is left below the median is dark
// tissue. The lower is used; this one alone where no mode was found, the
// mode alone with one phase or under 2000 voxels in signal. Neither is
// lowered by spatially correlated noise (zero-filled reconstructions). The
// tissue ramp follows the scale used.
NoiseEstimate estimateNoise(const Cine4D& cine);
NoiseEstimate estimateNoise(const float* values, std::size_t count);
// The middle of the tissue ramp (3 sigma): raw units.
double noiseFloor(const NoiseEstimate& e);
double noiseFloor(const Cine4D& cine);  // of estimateNoise(cine)

// I, J: one phase pair (any common intensity units, those of `noise`) on
// the grid of `field`. The displacement from I to J is the field of phase
// `fieldPhase` times `scale`, read voxel by voxel: for the pair t -> t + 1
// phase t's, scale 1; for t -> t - 1 phase t - 1's reversed, scale -1.
// Returns one weight per voxel in [0, 1].
std::vector<float> motionEvidence(const Volume& I, const Volume& J, const MotionField4D& field, std::size_t fieldPhase, double scale, const NoiseEstimate& noise);

} // namespace motiontf::flow
