#pragma once
// Pyramidal iterative 3D Lucas-Kanade (Bouguet's formulation) in physical
// units: the paper's Build stage (paper §5.3). Dense form: per voxel the
// structure tensor G and the mismatch b are window sums of per-voxel terms,
// so a level costs a few separable box filters instead of a window loop per
// voxel. Two implementations of the same steps:
//   LucasKanade3DOpenCL.cpp  + resources/kernels/lucas_kanade_3d.cl  (float; the default)
//   LucasKanade3DReference.cpp                                        (double, plain loops; tests compare)
#include "Backend.h"
#include "Cine4D.h"

#include <array>
#include <cstddef>
#include <string>
#include <vector>

namespace motiontf::flow {

// One 3D volume: its grid (the flow works along the grid's axes, so only
// size and spacing matter to it) and its voxels, x fastest.
struct Volume : Grid3 {
  std::vector<float> data;
};

struct FlowParams {
  // Defaults chosen on real hearts (bench/contour_bench: Sunnybrook expert
  // contours carried through the fields) while keeping the phantom bars of
  // bench/flow_accuracy (docs/BENCHMARKS.md).
  int levels = 2;                            // pyramid levels (1 = single level)
  std::array<int, 3> windowVoxels{0, 0, 3};  // odd window per axis, or 0 in-plane: windowMm's width in the study's
                                             // pixels (windowVoxelsFor); see finestWindowZ
  double windowMm = 17.5;                    // in-plane window width where windowVoxels gives 0: anatomy has a size
                                             // in mm, not in pixels, so a scan with coarser pixels gets fewer of
                                             // them. 13 pixels at the 1.3-1.4 mm the defaults were chosen at; 7 at
                                             // 2.6-2.7 mm (bench/contour_bench --degrade inplane=2 measures it).
                                             // Every pyramid level uses the finest level's count. The count
                                             // is clamped to 3..31 pixels (windowVoxelsFor)
  int iterations = 3;                        // per level, at most (paper: 5); see throughPlaneIterations
  int throughPlaneIterations = 1;            // at most, at a level that solves through-plane motion on a thick-slice
                                             // grid (iterationsAt; 0 = iterations). Its z data term is the slices'
                                             // linear interpolation, 8-10 mm between samples: one Gauss-Newton step
                                             // from the coarser estimate moves z by what the three slices' gradient
                                             // says; re-linearising at the moved estimate and stepping again walks
                                             // on to the nearest match, a whole slice away where the wall leaves a
                                             // slice. In-plane levels iterate as usual
  double epsilonMm = 0.01;                   // a voxel stops once its update is below this
  double minEigenvalue = 1e-4;               // per window voxel, (normalised intensity / mm)^2: intensities are
                                             // normalised to the study's 1st-99th percentiles, so this is a share
                                             // of the study's contrast, the same for every study
  double minEigenRatio = 0.01;                // an eigenvalue below this share of the largest is not solved
  bool apertureNormalFlow = true;            // solve the observable directions of a rank-deficient G
                                             // (false: Bouguet's rule, zero flow unless all three are)
  double smoothness = 1e-3;                  // combined local-global: weight of |grad v|^2 against the window's
                                             // data term, per window voxel in the units of minEigenvalue; it carries
                                             // motion into directions a window cannot observe (z across thick
                                             // slices). 0 = plain Lucas-Kanade (then unobserved directions are 0)
  int smoothSweeps = 6;                      // red-black SOR sweeps per level when smoothness > 0
  bool smoothFinestLevel = false;            // the sweeps run at the finest level too (false: coarser levels only;
                                             // the finest level then adds what it observes to their estimate, so
                                             // the wall's motion is not averaged with its static neighbours')
  double finestPriorMm = 0;                  // finest level, when smoothFinestLevel is off (and smoothness, sweeps
                                             // and two or more levels are on): sweeps whose weight comes from the
                                             // noise, not a constant (levelSmoothness): the
                                             // maximum a posteriori weight for flow measured with the study's
                                             // noise under a prior that neighbouring voxels' flow differs by about
                                             // this much (mm). Quiet studies get almost none, noisy ones more.
                                             // 0 = off
  bool symmetricGradient = true;             // each iteration linearises with (grad I(x) + grad J(x + v)) / 2 and
                                             // re-solves the window tensor (efficient second-order minimisation):
                                             // less bias for motion of a pixel or more per phase
  int finestWindowZ = 1;                     // window extent along z at the finest level of thick-slice grids (odd;
                                             // 0 = windowVoxels[2]).
                                             // CMR slices are 8-10 mm apart: a window of 3 slices there mixes
                                             // anatomy 20-30 mm apart, so the finest level looks in-plane
  bool finestInPlane = true;                 // where the finest window is one slice thick on a thick-slice grid
                                             // (windowAt), a coarser level exists and apertureNormalFlow is on: the
                                             // finest level solves the in-plane components only and carries the
                                             // coarser levels' through-plane one (solvesInPlane). A one-slice
                                             // window's z gradient is a central difference across two slice gaps
                                             // (16-20 mm), beyond the anatomy its window sees; at the base, where
                                             // the wall leaves a slice between two phases, the nearest match is a
                                             // whole slice away. A voxel with no in-plane structure in its window is
                                             // then unsolved (no flow), as where a level sees nothing at all
  double staticTest = 1.0;                   // finest level: a voxel keeps its flow only where its window changed
                                             // between the two phases by more than noise does, by this many
                                             // deviations (staticTestThreshold); else its flow is 0. Coarse levels
                                             // carry the heart's motion into static tissue a window away (their
                                             // windows and sweeps span both), and in tissue with no texture the
                                             // finest level cannot undo it: it keeps what it cannot see. < 0 = off
  double noiseSigma = 0;                     // Rician noise scale in the units of the volumes given (0: estimated from I,
                                             // MotionEvidence.h); the static test's noise
  bool medianFilter = true;                  // finest result: the separable 5-tap median of each component, along x
                                             // then y (Narendra 1981; the robust step of Sun, Roth & Black's
                                             // Classic+NL is a 5 x 5 median). Window flow is smooth; this removes
                                             // its outliers (noise, a window straddling a moving and a static
                                             // structure) without blurring motion edges
  bool cycleClosure = true;                  // estimateMotion spreads each trajectory's drift round the cycle over
                                             // its steps (CycleClosure.h)
  bool motionEvidence = true;                // estimateMotion also weighs every voxel by the evidence that it
                                             // moved as its flow says (MotionEvidence.h): what mu is made of

  // The defaults before real-heart contours judged them (kept for the benchmarks' side-by-side rows).
  static FlowParams previousDefault();
  // The window in voxels on a grid of this finest spacing: windowVoxels,
  // with an in-plane 0 replaced by the odd count nearest windowMm / spacing
  // (3 to 31).
  std::array<int, 3> windowVoxelsFor(const std::array<double, 3>& finestSpacingMm) const;
  // Whether windowMm sets the in-plane window (windowVoxels gives 0 in-plane).
  bool windowInMm() const { return windowVoxels[0] == 0 || windowVoxels[1] == 0; }
  // These parameters with windowVoxels resolved for that grid: what both
  // implementations run with.
  FlowParams resolvedFor(const std::array<double, 3>& finestSpacingMm) const;
  // The window used at a pyramid level (0 = finest) of the given spacing, on
  // resolved parameters: finestWindowZ applies on thick-slice grids
  // (thickSlices).
  std::array<int, 3> windowAt(std::size_t level, const std::array<double, 3>& spacingMm) const;

  void validate() const;                     // throws std::invalid_argument naming the field
  std::string key() const;                   // canonical text, for caches
};

struct PairFlow {
  std::vector<float> displacementMm;         // 3 per voxel (x, y, z), I(x) ~ J(x + v)
  std::vector<float> confidence;             // per voxel in [0,1]; 0 where unsolved (directions solved / 3: at most
                                             // 2/3 where the finest level solves in-plane)
  std::size_t unsolved = 0;                  // voxels where no direction was observable
  std::vector<std::string> warnings;         // e.g. non-finite input voxels replaced
};

// Pyramid geometry used by both implementations: z (or any axis) is halved
// only while it keeps at least 4 samples and is not coarser than the finest
// axis of that level (CMR slices are already 5-6x coarser than pixels).
struct PyramidLevel {
  std::array<std::size_t, 3> size;
  std::array<double, 3> spacingMm;
  std::array<bool, 3> halved;                // halved from the next finer level
};
std::vector<PyramidLevel> pyramidLevels(const std::array<std::size_t, 3>& size, const std::array<double, 3>& spacingMm, int levels);

// A thick-slice grid: slices at least twice as far apart as pixels.
bool thickSlices(const std::array<double, 3>& spacingMm);
// Whether a level solves the in-plane components only (finestInPlane): the
// finest of two or more levels, whose window is one slice thick on a
// thick-slice grid (FlowParams::windowAt), with aperture normal flow (under
// Bouguet's rule a voxel needs all three directions, which an in-plane
// level never has).
bool solvesInPlane(const FlowParams& params, std::size_t level, std::size_t levelCount, const std::array<double, 3>& spacingMm);
// The iterations of a level: throughPlaneIterations (when > 0, and below
// iterations) where the level solves z on a thick-slice grid (thickSlices of
// the level's spacing, and not solvesInPlane), else iterations.
int iterationsAt(const FlowParams& params, std::size_t level, std::size_t levelCount, const std::array<double, 3>& spacingMm);
// The z spacing a level's image gradients divide by; 0 where it solves
// in-plane: the z gradient is then 0, so z is unobserved and the solve does
// not update it; z goes on as the level started it, through the same static
// test, sweeps and median as the other components.
double gradientSpacingZ(const FlowParams& params, std::size_t level, std::size_t levelCount, const std::array<double, 3>& spacingMm);

// Bounds both implementations apply at a level: one update moves at most
// the window's half-width (what the step was measured over), and the total
// at most what the pyramid can reach (the coarsest half-window, in mm, plus
// the same at each finer level).
struct FlowBounds {
  std::array<double, 3> stepMm, reachMm;
};
FlowBounds flowBounds(const std::vector<PyramidLevel>& levels, std::size_t level, const FlowParams& params);

using motiontf::Backend;  // opencl/Backend.h

// I and J must have the same grid. Non-finite voxels are replaced by 0 with
// a warning. Auto: OpenCL when a device is available, else the reference.
PairFlow lucasKanade3D(const Volume& I, const Volume& J, const FlowParams& params, Backend backend = Backend::Auto);
PairFlow lucasKanade3DReference(const Volume& I, const Volume& J, const FlowParams& params);
PairFlow lucasKanade3DOpenCL(const Volume& I, const Volume& J, const FlowParams& params);

// The static test of both implementations, finest level: with
// E0 = sum over the window of (I(q) - J(q))^2, a window that changed no more
// than noise does shows no motion, and its voxel's flow is set to 0. In a
// static window I - J is the difference of two noise samples, so
// E0 / (2 sigma^2) follows chi^2 with n degrees (n window voxels): mean n,
// deviation sqrt(2 n). The flow is kept where E0 > 2 sigma^2 (n + staticTest
// sqrt(2 n)). At 0 half of the static windows keep their flow; at 1, about
// one in six; at 3 the noisy phantom lost in-plane accuracy on the heart
// (docs/BENCHMARKS.md). The test uses no flow, so neither interpolation nor
// spatially correlated noise (zero-filled reconstructions) biases it.
double staticTestThreshold(const FlowParams& params, double sigma, const std::array<int, 3>& window);
// sigma from params.noiseSigma (estimateMotion gives the study's), or from
// I's background (MotionEvidence.h: one volume has no phases to compare).
double flowNoiseSigma(const Volume& I, const FlowParams& params);
// The smoothness weight of a level, per neighbour pair, in the units of the
// window tensor (0: no sweeps there). Coarse levels (and the finest with
// smoothFinestLevel): smoothness per window voxel. The finest otherwise,
// with finestPriorMm = s > 0: the window's least-squares flow has covariance
// 2 sigma^2 G^-1 (each voxel's frame difference carries the noise of two
// frames), so the posterior under a Gaussian prior on neighbour differences
// of deviation s is minimised by the sweeps at weight 2 sigma^2 / s^2.
double levelSmoothness(const FlowParams& params, std::size_t level, std::size_t levelCount, const std::array<int, 3>& window, double sigma);

// Over-relaxation of the smoothness sweeps, shared by both implementations.
constexpr double kSorOmega = 1.8;

// Name of what Auto runs on: the OpenCL device, or why the reference is used.
std::string backendDescription();

// The median filter of both implementations (medianFilter), in place on a
// finished field (3 per voxel, x fastest): per component the median of
// kMedianTaps along x (every voxel), then of that along y, kept at the
// voxels with confidence > 0 (the others keep their value). Windows are
// clipped to the image; an even count takes the upper of the two middle
// values. Neighbours count whatever their confidence; non-finite values count as 0.
constexpr int kMedianTaps = 5;
void medianFilterReference(std::vector<float>& displacementMm, const std::vector<float>& confidence, const std::array<std::size_t, 3>& size);
// The same through the OpenCL kernels (median_x, median_y), on a field in host memory.
void medianFilterOpenCL(std::vector<float>& displacementMm, const std::vector<float>& confidence, const std::array<std::size_t, 3>& size);

// Replaces NaN/Inf by 0; returns how many were replaced.
std::size_t sanitise(std::vector<float>& v);

} // namespace motiontf::flow
