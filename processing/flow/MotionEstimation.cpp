#include "MotionEstimation.h"

#include "OpenCLContext.h"

#include "CycleClosure.h"
#include "MotionEvidence.h"
#include "Parallel.h"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace motiontf::flow {

IntensityScale robustScale(const Cine4D& cine) {
  const auto& g = cine.geometry();
  const std::size_t n = g.voxelsPerPhase() * g.size[3];
  const std::size_t stride = std::max<std::size_t>(1, n >> 20);
  std::vector<float> s;
  s.reserve(n / stride + 1);
  for (std::size_t i = 0; i < n; i += stride)
    if (std::isfinite(cine.voxels()[i])) s.push_back(cine.voxels()[i]);
  IntensityScale r;
  if (s.empty()) return r;
  auto pct = [&](double p) {
    auto k = std::size_t(p * double(s.size() - 1));
    std::nth_element(s.begin(), s.begin() + long(k), s.end());
    return double(s[k]);
  };
  r.low = pct(0.01);
  r.high = pct(0.99);
  if (!(r.high > r.low)) {  // flat or mostly-constant study: fall back to the full range
    auto [lo, hi] = std::minmax_element(s.begin(), s.end());
    r.low = *lo;
    r.high = *hi > *lo ? double(*hi) : r.low + 1.0;
  }
  return r;
}

Volume phaseVolume(const Cine4D& cine, std::size_t t, const IntensityScale& scale) {
  const auto& g = cine.geometry();
  Volume v;
  v.size = {g.size[0], g.size[1], g.size[2]};
  v.spacingMm = g.spacingMm;
  v.data.resize(g.voxelsPerPhase());
  const float* src = cine.phase(t);
  const double inv = 1.0 / (scale.high - scale.low);
  for (std::size_t i = 0; i < v.data.size(); ++i) v.data[i] = float((double(src[i]) - scale.low) * inv);  // NaN stays NaN: sanitised by the flow
  return v;
}

MotionResult estimateMotion(const Cine4D& cine, const FlowParams& params, Progress& progress, Backend backend) {
  params.validate();
  const auto& g = cine.geometry();
  const std::size_t nt = g.size[3], n = g.voxelsPerPhase();
  MotionResult r;
  r.field = MotionField4D(g);
  r.backend = backend == Backend::Reference ? "CPU reference (requested)" : backendDescription();
  const IntensityScale scale = robustScale(cine);
  std::size_t nonFinite = 0;
  for (std::size_t i = 0; i < n * nt; ++i) nonFinite += !std::isfinite(cine.voxels()[i]);
  if (nonFinite) r.warnings.push_back(std::to_string(nonFinite) + " voxels of the study are NaN or Inf; they were treated as 0 for motion.");
  // The noise model in the units of the flow volumes.
  NoiseEstimate noise;
  const NoiseEstimate raw = estimateNoise(cine);
  const double span = scale.high - scale.low;
  FlowParams pairParams = params;  // the static test's noise: the study's, not each phase's own estimate
  if (pairParams.noiseSigma <= 0) pairParams.noiseSigma = raw.sigma / span;
  if (params.motionEvidence) {
    noise.sigma = raw.sigma / span;
    noise.tissueLow = (raw.tissueLow - scale.low) / span;
    noise.tissueHigh = (raw.tissueHigh - scale.low) / span;
  }
  // The stages' shares of the progress bar, from their times on a real study
  // (phase pairs about 84 %, the closure 12 %, the evidence the rest).
  constexpr double kPairsEnd = 0.84, kClosureEnd = 0.96;
  auto t0 = std::chrono::steady_clock::now();
  Volume cur = phaseVolume(cine, 0, scale);
  for (std::size_t t = 0; t < nt; ++t) {
    progress.checkCancelled();
    progress.report(kPairsEnd * double(t) / double(nt), "motion: phase " + std::to_string(t + 1) + " of " + std::to_string(nt));
    Volume next = phaseVolume(cine, (t + 1) % nt, scale);
    PairFlow f;
    try {
      f = lucasKanade3D(cur, next, pairParams, backend);
    } catch (const ocl::OpenCLError& e) {
      // A device too small for this study, or one that cannot build the
      // kernels: the reference computes the same motion, only slower.
      if (backend != Backend::Auto) throw;
      backend = Backend::Reference;
      r.backend = "CPU reference (the OpenCL device failed)";
      r.warnings.push_back(std::string(e.what()) + " The CPU reference computed the motion instead.");
      f = lucasKanade3D(cur, next, pairParams, backend);
    }
    // Flow runs along the image axes; the field is kept in patient axes.
    r.field.setPhaseFromImageAxes(t, f.displacementMm);
    r.unsolved.push_back(f.unsolved);
    cur = std::move(next);
  }
  auto since = [](std::chrono::steady_clock::time_point& t) {
    const auto now = std::chrono::steady_clock::now();
    const double s = std::chrono::duration<double>(now - t).count();
    t = now;
    return s;
  };
  auto mark = t0;
  r.seconds.pairs = since(mark);
  if (params.cycleClosure) {
    Progress closure(progress, kPairsEnd, kClosureEnd);
    try {
      closeCycle(r.field, closure, backend);
    } catch (const ocl::OpenCLError& e) {
      // The closure on the device holds the whole field at once; the field is untouched until it succeeds.
      if (backend != Backend::Auto) throw;
      backend = Backend::Reference;
      r.warnings.push_back(std::string(e.what()) + " The CPU reference closed the cycle instead.");
      closeCycle(r.field, closure, backend);
    }
  }
  r.seconds.closure = since(mark);
  if (params.motionEvidence) {
    // Per phase t, from both pairs that meet there: t -> t+1 (its own flow)
    // and t -> t-1 (the previous pair's flow reversed). A moving boundary
    // changes the voxels ahead of it in the first and those behind it in the
    // second. The pair behind uses the previous phase's field negated, read
    // at this phase's voxels: exact for uniform motion, and close where the
    // field varies smoothly; across a sharp edge of the field (moving tissue
    // beside still), within the band the tissue swept, it reads the wrong
    // side's motion. Their mean is symmetric in time (measured on the distractors
    // phantom: the share of mu on myocardium is the same for either alone).
    // The phases are independent: each thread takes the next one, with its
    // own three phase volumes.
    progress.report(kClosureEnd, "motion evidence");
    r.field.evidence.assign(n * nt, 0.0f);
    parallelFor(nt, [&](std::size_t t) {
      progress.checkCancelled();
      const Volume here = phaseVolume(cine, t, scale);
      const std::vector<float> fwd = motionEvidence(here, phaseVolume(cine, (t + 1) % nt, scale), r.field, t, 1, noise);
      const std::vector<float> bwd = motionEvidence(here, phaseVolume(cine, (t + nt - 1) % nt, scale), r.field, (t + nt - 1) % nt, -1, noise);
      float* e = r.field.evidence.data() + t * n;
      for (std::size_t i = 0; i < n; ++i) e[i] = 0.5f * (fwd[i] + bwd[i]);
    });
  }
  r.seconds.evidence = since(mark);
  r.secondsPerPair = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / double(nt);
  progress.report(1.0, "motion done");
  return r;
}

} // namespace motiontf::flow
