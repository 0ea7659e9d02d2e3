#pragma once
// Real hearts as the judge of motion: the Sunnybrook expert contours
// (final_data/contourfiles, mapped to the DICOM series by link.csv), carried
// through a chain of per-phase displacement fields and compared with the
// expert contour of the target phase. Also the mass concentration of an
// attribute inside the epicardium and the closure of the chain round the
// cycle. Pure geometry on a Cine4D and plain arrays: any motion estimator
// (ours or a peer) is judged the same way.
#include "Cine4D.h"
#include "MotionField4D.h"

#include <array>
#include <filesystem>
#include <string>
#include <vector>

namespace motiontf::bench {

using Point2 = std::array<double, 2>;   // (x = column, y = row), pixels
using Point3 = std::array<double, 3>;   // continuous voxel index (x, y, z)
using Polygon = std::vector<Point2>;

// One slice with its expert contours: the inner contour at end-diastole (the
// larger cavity) and at end-systole, and the outer contour where drawn.
struct ContouredSlice {
  std::size_t slice = 0;
  std::size_t edPhase = 0, esPhase = 0;
  Polygon edInner, esInner;
  Polygon outer;                       // empty when not drawn
  std::size_t outerPhase = 0;
  std::string region;                  // base, mid or apex (thirds of the contoured slices)
};

struct ContouredStudy {
  std::string patient;                 // the CAP id of the shared data (SCD0000101), not a person
  Cine4D cine;
  std::vector<ContouredSlice> slices;  // ordered by slice index
};

// `finalData` is the folder holding dicoms/, contourfiles/ and link.csv.
// Throws std::runtime_error with one sentence when something is missing.
ContouredStudy loadContouredStudy(const std::filesystem::path& finalData, const std::string& patient);

// The same study as a lesser scan would have given it, to see whether a
// method's ranking holds beyond the two shared series:
//   binInPlane: k x k in-plane voxels averaged into one (coarser pixels);
//   dropPhases: every other phase left out (twice the motion per phase
//               step), except the phases that carry a contour: where one
//               of those is next, the step stays one phase;
//   noiseSigma: Rician noise of this scale (raw units) added to every
//               voxel, I' = |I + n1 + i n2| (a lower signal-to-noise ratio);
//   sliceShift: each slice moved in-plane by a whole number of pixels, up to
//               this many along each axis, the same in every phase: slices
//               held in different breaths (edges repeat).
// The contours follow: pixel coordinates scaled and shifted, phases
// renumbered. The noise and the shifts are the same for the same seed.
struct Degradation {
  std::size_t binInPlane = 1;
  bool dropPhases = false;
  double noiseSigma = 0;
  int sliceShift = 0;
  unsigned seed = 1;
};
ContouredStudy degradeStudy(const ContouredStudy& s, const Degradation& d);

// Per phase t: the displacement (mm along the image axes x, y, z) of every
// voxel centre of phase t to phase t + 1 (the last to the first).
using PhaseFields = std::vector<std::vector<float>>;

// The field of a study (patient LPS axes) in image axes.
PhaseFields imageAxisFields(const MotionField4D& field);

// Carries points (voxel index) from phase `from` forward through the fields
// to phase `to` (wrapping round the cycle), trilinear sampling.
std::vector<Point3> propagate(std::vector<Point3> points, std::size_t from, std::size_t to, const PhaseFields& fields, const CineGeometry& g);

struct ContourError {
  double meanMm = 0;       // mean symmetric point-to-polygon distance
  double hausdorffMm = 0;  // symmetric Hausdorff distance
  double dice = 0;         // of the two polygons
};
// Compared in the target image plane (the in-plane coordinates; the
// through-plane component is dropped), in mm.
ContourError compareContours(const std::vector<Point3>& carried, const Polygon& expert, const CineGeometry& g);

std::vector<Point3> onSlice(const Polygon& p, std::size_t slice);
double polygonAreaPx(const Polygon& p);
bool insidePolygon(const Polygon& p, double x, double y);

// Share of `values`' mass (one phase, x fastest, non-negative) on `slice`
// that lies inside `outer`, divided by the polygon's share of the slice area.
// 1 = no concentration.
double massConcentration(const std::vector<float>& values, const CineGeometry& g, std::size_t slice, const Polygon& outer);

// Every voxel centre in `starts` (linear index at phase `from`) chained once
// round the whole cycle; the distance (mm) from where it started.
std::vector<double> cycleClosureMm(const std::vector<std::size_t>& starts, std::size_t from, const PhaseFields& fields, const CineGeometry& g);

// Linear voxel indices of the myocardium on the contoured slices at the
// outer contour's phase: inside the outer contour, outside the inner one of that phase.
std::vector<std::size_t> myocardiumVoxels(const ContouredStudy& s);

// A label volume (1 = inside an outer contour) for `phase`: every contoured
// slice whose outer contour was drawn at that phase.
std::vector<std::uint8_t> epicardiumLabels(const ContouredStudy& s, std::size_t phase);

} // namespace motiontf::bench
