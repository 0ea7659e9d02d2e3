#pragma once
// The phantom's cardiac cycle: how far the left ventricle has contracted at a
// fraction tau in [0,1) of the R-R interval, 0 at end-diastole, 1 at
// end-systole. The shape follows a normal LV volume curve: ejection to end
// systole at ~1/3 of the cycle, rapid early filling (E wave), diastasis, atrial
// kick (A wave) back to the end-diastolic volume.
namespace motiontf::phantom {

struct CycleShape {
  double endSystole = 0.35;     // fraction of the cycle at end-systole
  double earlyFillingEnd = 0.55;
  double atrialKickStart = 0.80;
  double diastasisLevel = 0.25; // contraction left after early filling
  double preAtrialLevel = 0.20; // contraction left just before the atrial kick
};

// Periodic in tau (tau and tau + 1 give the same value); C1-continuous.
double contraction(double tau, const CycleShape& shape = {});

} // namespace motiontf::phantom
