#pragma once
// The beating heart as a continuous deformation of an end-diastolic anatomy.
// Material point X (end-diastole) moves to phi(X, c) at contraction c in [0,1]
// (CardiacCycle.h). In heart coordinates (r, angle, h about the LV long axis,
// h = 0 at the LV centre):
//  - radial: inside the cavity r' = alpha r; outside r' = sqrt(r^2 + k) with
//    k = rho(h)^2 (alpha^2 - 1), rho the cavity radius at h. The second keeps
//    each ring's area (2D incompressibility), so the wall thickens in systole.
//  - longitudinal: h' = h - s c (h - h_apex) above the apex (base moves toward
//    the fixed apex: through-plane motion);
//  - twist: rotation by twist c (h - h_apex)/(h_base - h_apex).
//  alpha^2 (1 - s c) = 1 - EF c makes the cavity volume follow 1 - EF c exactly.
// All of it is weighted by w, 1 over the heart and falling smoothly to 0 a
// taper width outside it, so tissue placed beyond that moves by exactly 0.
#include "Scene.h"

#include <array>
#include <cstdint>

namespace motiontf::phantom {

using Vec3 = std::array<double, 3>;

enum Label : std::uint8_t { Background = 0, StaticTissue = 1, Myocardium = 2, BloodPool = 3 };

struct AnatomySample {
  double intensity = 0;
  Label label = Background;
  bool myocardium = false;   // soft myocardium weight > 0 (strain effect applies)
  double myocardiumWeight = 0;
};

class HeartModel {
public:
  HeartModel(const Scene& scene, const Vec3& lvCentreMm);

  // Where material point X (end-diastole) is at contraction c, the heart
  // also shifted rigidly by `driftMm` (breathing), with the same weight w.
  Vec3 forward(const Vec3& X, double c, const Vec3& driftMm = {0, 0, 0}) const;
  // The material point at x (fixed-point iteration X <- X + x - phi(X): the
  // map is identity plus a displacement whose gradient stays well below 1).
  // Also gives the myocardial radial strain r/r' - 1 at X when asked.
  // `offsetGuess` (X - x of a neighbouring voxel) starts the iteration close
  // to the answer: a few iterations instead of a dozen.
  Vec3 inverse(const Vec3& x, double c, const Vec3& driftMm = {0, 0, 0}, double* radialStrain = nullptr,
               const Vec3* offsetGuess = nullptr) const;
  // True when x can be moved by the heart at all (inside the tapered domain, widened by `marginMm`).
  bool inMovingDomain(const Vec3& x, double marginMm = 0) const;
  // True when heart tissue can be seen at x at all: within the heart's extent
  // widened by the largest displacement the scene can cause plus `marginMm`.
  bool mayShowHeart(const Vec3& x, double marginMm = 0) const;

  // End-diastolic anatomy at material point X: heart only (distractors are separate).
  AnatomySample heart(const Vec3& X) const;
  // Static tissue at a world point (never moves).
  AnatomySample distractors(const Vec3& x) const;

  // The cavity volume the model gives at contraction c, in mm^3 (analytic).
  double cavityVolumeMm3(double c) const;

private:
  double weight(double r, double h) const;
  double alpha(double c) const;

  const Scene& scene_;
  Vec3 c_;
  double Re_, Le_, T_, hBase_, hApex_, ef_, ls_, twistRad_;
  double heartRadius_, taper_, maxDisplacement_;
  bool rv_;
  double rvCentreX_, rvCentreY_, rvRadius_, rvWall_;
};

} // namespace motiontf::phantom
