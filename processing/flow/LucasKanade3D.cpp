#include "LucasKanade3D.h"

#include "MotionEvidence.h"
#include "OpenCLContext.h"

#include <cmath>
#include <algorithm>
#include <sstream>
#include <stdexcept>

namespace motiontf::flow {

void FlowParams::validate() const {
  auto bad = [](const std::string& what) { throw std::invalid_argument("flow parameter " + what); };
  if (levels < 1 || levels > 8) bad("levels must be 1..8, got " + std::to_string(levels));
  for (int d = 0; d < 3; ++d) {
    const int w = windowVoxels[size_t(d)];
    if (w == 0 && d < 2) {
      if (!(windowMm >= 2 && windowMm <= 100)) bad("windowMm must be 2..100 mm where windowVoxels[" + std::to_string(d) + "] is 0, got " + std::to_string(windowMm));
      continue;
    }
    if (w < 1 || w > 31 || w % 2 == 0)
      bad("windowVoxels[" + std::to_string(d) + "] must be odd, 1..31" + (d < 2 ? std::string(", or 0 for windowMm") : std::string()) + ", got " + std::to_string(w));
  }
  if (!(smoothness >= 0 && smoothness < 1e3)) bad("smoothness must be in [0, 1000)");
  if (smoothSweeps < 0 || smoothSweeps > 1000) bad("smoothSweeps must be 0..1000, got " + std::to_string(smoothSweeps));
  if (iterations < 1 || iterations > 50) bad("iterations must be 1..50, got " + std::to_string(iterations));
  if (throughPlaneIterations < 0 || throughPlaneIterations > 50) bad("throughPlaneIterations must be 0..50, got " + std::to_string(throughPlaneIterations));
  if (!(epsilonMm > 0 && epsilonMm < 10)) bad("epsilonMm must be in (0, 10)");
  if (!(minEigenvalue > 0 && minEigenvalue < 1e3)) bad("minEigenvalue must be in (0, 1000)");
  if (finestWindowZ < 0 || finestWindowZ > 31 || (finestWindowZ > 0 && finestWindowZ % 2 == 0))
    bad("finestWindowZ must be 0 or odd, 1..31, got " + std::to_string(finestWindowZ));
  if (!(staticTest < 1e3)) bad("staticTest must be below 1000");
  if (!(noiseSigma >= 0 && noiseSigma < 1e6)) bad("noiseSigma must be in [0, 1e6)");
  if (!(minEigenRatio >= 0 && minEigenRatio < 1)) bad("minEigenRatio must be in [0, 1)");
  if (!(finestPriorMm == 0 || (finestPriorMm >= 1e-3 && finestPriorMm < 1e3))) bad("finestPriorMm must be 0 (off) or in [0.001, 1000) mm");
}

std::string FlowParams::key() const {
  std::ostringstream o;
  o.precision(17);
  o << "lk3d-v6 levels=" << levels << " window=" << windowVoxels[0] << "x" << windowVoxels[1] << "x" << windowVoxels[2]
    << " iterations=" << iterations << " throughPlaneIterations=" << throughPlaneIterations << " epsilonMm=" << epsilonMm << " minEigenvalue=" << minEigenvalue << " minEigenRatio=" << minEigenRatio
    << " aperture=" << (apertureNormalFlow ? "normal" : "zero") << " smoothness=" << smoothness << " sweeps=" << smoothSweeps << " smoothFinest=" << smoothFinestLevel << " symmetric=" << symmetricGradient << " finestPriorMm=" << finestPriorMm << " finestWindowZ=" << finestWindowZ << " finestInPlane=" << finestInPlane << " staticTest=" << staticTest << " noiseSigma=" << noiseSigma << " evidence=" << motionEvidence << " cycleClosure=" << cycleClosure << " median=" << medianFilter;
  if (windowInMm()) o << " windowMm=" << windowMm;  // only where it sets the window
  return o.str();
}

FlowParams FlowParams::previousDefault() {
  FlowParams p;
  p.levels = 2;
  p.windowVoxels = {13, 13, 3};
  p.iterations = 1;
  p.throughPlaneIterations = 0;
  p.minEigenvalue = 2e-4;
  p.smoothness = 1e-3;
  p.smoothSweeps = 6;
  p.smoothFinestLevel = true;
  p.symmetricGradient = false;
  p.finestWindowZ = 0;
  p.finestInPlane = false;
  p.motionEvidence = false;
  p.cycleClosure = false;
  p.staticTest = -1;
  p.medianFilter = false;
  return p;
}

bool thickSlices(const std::array<double, 3>& h) { return h[2] >= 2 * std::min(h[0], h[1]); }

std::array<int, 3> FlowParams::windowVoxelsFor(const std::array<double, 3>& h) const {
  std::array<int, 3> w = windowVoxels;
  for (std::size_t d = 0; d < 2; ++d)
    if (w[d] == 0) {
      const double pixels = h[d] > 0 && std::isfinite(h[d]) ? std::clamp(windowMm / h[d], 3.0, 31.0) : 13.0;
      w[d] = 2 * int(std::lround((pixels - 1) / 2)) + 1;
    }
  return w;
}

FlowParams FlowParams::resolvedFor(const std::array<double, 3>& h) const {
  FlowParams p = *this;
  p.windowVoxels = windowVoxelsFor(h);
  return p;
}

std::array<int, 3> FlowParams::windowAt(std::size_t level, const std::array<double, 3>& h) const {
  std::array<int, 3> w = windowVoxels;
  if (level == 0 && finestWindowZ > 0 && thickSlices(h)) w[2] = finestWindowZ;
  return w;
}

std::vector<PyramidLevel> pyramidLevels(const std::array<std::size_t, 3>& size, const std::array<double, 3>& spacing, int levels) {
  std::vector<PyramidLevel> out;
  out.push_back({size, spacing, {false, false, false}});
  for (int l = 1; l < levels; ++l) {
    PyramidLevel next = out.back();
    const double finest = std::min({next.spacingMm[0], next.spacingMm[1], next.spacingMm[2]});
    bool any = false;
    for (int d = 0; d < 3; ++d) {
      const bool halve = next.size[size_t(d)] >= 8 && next.spacingMm[size_t(d)] <= 1.01 * finest;
      next.halved[size_t(d)] = halve;
      if (halve) {
        next.size[size_t(d)] = (next.size[size_t(d)] + 1) / 2;
        next.spacingMm[size_t(d)] *= 2;
        any = true;
      }
    }
    if (!any) break;  // too small to go coarser
    out.push_back(next);
  }
  return out;
}

bool solvesInPlane(const FlowParams& P, std::size_t level, std::size_t levelCount, const std::array<double, 3>& h) {
  return P.finestInPlane && P.apertureNormalFlow && level == 0 && levelCount > 1 && thickSlices(h) && P.windowAt(0, h)[2] == 1;
}

int iterationsAt(const FlowParams& P, std::size_t level, std::size_t levelCount, const std::array<double, 3>& h) {
  if (!thickSlices(h) || solvesInPlane(P, level, levelCount, h) || P.throughPlaneIterations == 0) return P.iterations;
  return std::min(P.iterations, P.throughPlaneIterations);
}

double gradientSpacingZ(const FlowParams& P, std::size_t level, std::size_t levelCount, const std::array<double, 3>& h) {
  return solvesInPlane(P, level, levelCount, h) ? 0.0 : h[2];
}

FlowBounds flowBounds(const std::vector<PyramidLevel>& levels, std::size_t level, const FlowParams& given) {
  const FlowParams P = given.resolvedFor(levels.front().spacingMm);
  FlowBounds b{};
  for (int d = 0; d < 3; ++d) {
    const double half = std::max(1, P.windowAt(level, levels[level].spacingMm)[size_t(d)] / 2);
    b.stepMm[size_t(d)] = double(float(half * levels[level].spacingMm[size_t(d)]));
    double reach = 0;
    for (std::size_t l = level; l < levels.size(); ++l) reach += half * levels[l].spacingMm[size_t(d)];
    b.reachMm[size_t(d)] = double(float(reach));
  }
  return b;
}

double staticTestThreshold(const FlowParams& P, double sigma, const std::array<int, 3>& window) {
  const double n = double(window[0]) * window[1] * window[2];
  return 2 * sigma * sigma * (n + P.staticTest * std::sqrt(2 * n));
}

double levelSmoothness(const FlowParams& P, std::size_t level, std::size_t levelCount, const std::array<int, 3>& window, double sigma) {
  if (!(P.smoothness > 0) || P.smoothSweeps <= 0) return 0;
  if (level > 0 || P.smoothFinestLevel || levelCount == 1) return P.smoothness * (double(window[0]) * window[1] * window[2]);
  if (!(P.finestPriorMm > 0)) return 0;
  return 2 * sigma * sigma / (P.finestPriorMm * P.finestPriorMm);
}

double flowNoiseSigma(const Volume& I, const FlowParams& P) {
  if (P.noiseSigma > 0) return P.noiseSigma;
  return estimateNoise(I.data.data(), I.data.size()).sigma;
}

std::size_t sanitise(std::vector<float>& v) {
  std::size_t n = 0;
  for (auto& x : v)
    if (!std::isfinite(x)) x = 0.0f, ++n;
  return n;
}

std::string backendDescription() {
  if (auto* c = ocl::Context::shared())
    return "OpenCL " + c->info().type + " device '" + c->info().name + "' (" + c->info().platform + ", " + c->info().version + ")";
  return "CPU reference (" + ocl::Context::unavailableReason() + ")";
}

PairFlow lucasKanade3D(const Volume& I, const Volume& J, const FlowParams& params, Backend backend) {
  if (backend == Backend::Reference || (backend == Backend::Auto && !ocl::Context::shared())) return lucasKanade3DReference(I, J, params);
  return lucasKanade3DOpenCL(I, J, params);
}

} // namespace motiontf::flow
