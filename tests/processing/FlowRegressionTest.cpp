// The default flow on the phantom against peers no one here wrote, run in
// the same test on the same normalised volumes, with the benchmark's
// metric (bench/PhantomFlowMetrics.h) over its two phase pairs: the
// phantom bars of the flow work. Through-plane, the myocardium's median
// end-point error is no worse than ITK's diffeomorphic demons (the other
// 3D method); on `noisy` the in-plane error is within 1.2 x that of
// OpenCV's Farneback per slice; on `clean` it beats demons too.
#include "FlowPeers.h"
#include "LucasKanade3D.h"
#include "OpenCLContext.h"
#include "PhantomFlowMetrics.h"
#include "TestData.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>
#include <ostream>
#include <string>

using namespace motiontf;

namespace {

// The benchmark's measure, mean over its phase pairs, of `estimate`'s flow.
template <class Estimate>
bench::PhantomFlowMetrics onBenchmarkPairs(const char* scene, Estimate estimate) {
  const auto ph = phantom::simulatePhantom(phantom::loadScene(scene));
  const auto scale = flow::robustScale(ph.image);
  const double sigma = bench::normalisedNoise(ph.image, scale);
  bench::PhantomFlowMetrics sum{0, 0, 0, 0, 0, 0};
  for (size_t t : bench::benchmarkPairs()) {
    const auto m = bench::measurePhantomFlow(estimate(flow::phaseVolume(ph.image, t, scale), flow::phaseVolume(ph.image, t + 1, scale), sigma), ph, t);
    sum.myoMedian += m.myoMedian, sum.myoInPlaneMedian += m.myoInPlaneMedian;
  }
  const double n = double(bench::benchmarkPairs().size());
  sum.myoMedian /= n, sum.myoInPlaneMedian /= n;
  return sum;
}

// Ours with the defaults, given the scene's noise as estimateMotion gives it.
bench::PhantomFlowMetrics ours(const char* scene, flow::FlowParams p = {}) {
  const flow::Backend backend = ocl::Context::shared() ? flow::Backend::OpenCL : flow::Backend::Reference;
  return onBenchmarkPairs(scene, [&](const flow::Volume& a, const flow::Volume& b, double sigma) {
    flow::FlowParams q = p;
    q.noiseSigma = sigma;
    return flow::lucasKanade3D(a, b, q, backend).displacementMm;
  });
}

// The peers with the benchmark's settings (bench/FlowAccuracy.cpp).
bench::PhantomFlowMetrics demons(const char* scene) {
  return onBenchmarkPairs(scene, [](const flow::Volume& a, const flow::Volume& b, double) { return bench::itkDiffeomorphicDemons(a, b, 30, 2.0); });
}
bench::PhantomFlowMetrics farneback(const char* scene) {
  return onBenchmarkPairs(scene, [](const flow::Volume& a, const flow::Volume& b, double) { return bench::opencvFarnebackPerSlice(a, b); });
}

// No motion at all: what a peer that failed silently (zeros) would score.
// Ours and the peer must each do far better, so that "ours <= peer" is
// never won against a broken peer.
bench::PhantomFlowMetrics zeroField(const char* scene) {
  return onBenchmarkPairs(scene, [](const flow::Volume& a, const flow::Volume&, double) { return std::vector<float>(3 * a.data.size(), 0.0f); });
}

double myocardiumMedian(const char* scene, flow::FlowParams p) { return ours(scene, p).myoMedian; }

} // namespace

TEST(FlowRegression, ThroughPlaneNoWorseThanItkDemons) {
  const double us = ours("through-plane").myoMedian, them = demons("through-plane").myoMedian, none = zeroField("through-plane").myoMedian;
  std::printf("through-plane: myocardium EPE median ours %.3f mm, ITK demons %.3f mm, no motion %.3f mm\n", us, them, none);
  EXPECT_LE(us, them);
  EXPECT_LT(them, 0.6 * none) << "the peer barely moved";
  EXPECT_LT(us, 0.6 * none);
}

TEST(FlowRegression, CleanBeatsItkDemons) {
  const double us = ours("clean").myoMedian, them = demons("clean").myoMedian, none = zeroField("clean").myoMedian;
  std::printf("clean: myocardium EPE median ours %.3f mm, ITK demons %.3f mm, no motion %.3f mm\n", us, them, none);
  EXPECT_LT(us, them);
  EXPECT_LT(them, 0.6 * none) << "the peer barely moved";
  EXPECT_LT(us, 0.6 * none);
}

TEST(FlowRegression, NoisyInPlaneWithinAFifthOfFarneback) {
  const double us = ours("noisy").myoInPlaneMedian, them = farneback("noisy").myoInPlaneMedian, none = zeroField("noisy").myoInPlaneMedian;
  std::printf("noisy: myocardium in-plane EPE median ours %.3f mm, OpenCV Farneback per slice %.3f mm, no motion %.3f mm\n", us, them, none);
  EXPECT_LE(us, 1.2 * them);
  EXPECT_LT(them, 0.6 * none) << "the peer barely moved";
  EXPECT_LT(us, 0.6 * none);
}

// A level that solves z on thick slices takes one step
// (FlowParams::throughPlaneIterations): iterating there, as the in-plane
// level does, gives a larger myocardium error on `clean` (by more than a
// sixth) and on `through-plane`.
TEST(FlowRegression, OneStepWhereZIsSolvedOnThickSlicesBeatsIterating) {
  flow::FlowParams iterating;
  iterating.throughPlaneIterations = 0;
  const double cleanOne = myocardiumMedian("clean", {}), cleanIterated = myocardiumMedian("clean", iterating);
  const double tpOne = myocardiumMedian("through-plane", {}), tpIterated = myocardiumMedian("through-plane", iterating);
  std::printf("myocardium EPE median, one step / iterated where z is solved: clean %.3f / %.3f mm, through-plane %.3f / %.3f mm\n", cleanOne, cleanIterated,
              tpOne, tpIterated);
  EXPECT_LT(cleanOne, 0.85 * cleanIterated);
  EXPECT_LT(tpOne, tpIterated);
}

// The finest level's sweeps weighted by the noise (FlowParams::finestPriorMm,
// off by default: docs/BENCHMARKS.md measures them). Their weight
// 2 sigma^2 / s^2 follows the noise: on the near noise-free `clean` scene
// the myocardium's error stays within 5 % of where it is without them, on
// `noisy` it falls by more than a tenth; both backends agree. (Where a direction is unobservable, z across thick slices, even a
// small weight fills it in from the neighbours: the flow there does change. So the finest level here solves z
// too, as it does without finestInPlane; solving in-plane, it leaves z to the sweeps whatever the noise.)
TEST(FlowRegression, NoiseWeightedFinestSweepsActWhereThereIsNoise) {
  auto run = [](const char* scene, double priorMm, flow::Backend backend, double* myo) {
    const auto ph = phantom::simulatePhantom(phantom::loadScene(scene));
    const auto scale = flow::robustScale(ph.image);
    flow::FlowParams p;
    p.noiseSigma = bench::normalisedNoise(ph.image, scale);
    p.finestPriorMm = priorMm;
    p.finestInPlane = false;
    const size_t t = bench::benchmarkPairs().front();
    auto f = flow::lucasKanade3D(flow::phaseVolume(ph.image, t, scale), flow::phaseVolume(ph.image, t + 1, scale), p, backend);
    if (myo) *myo = bench::measurePhantomFlow(f.displacementMm, ph, t).myoMedian;
    return f.displacementMm;
  };
  const flow::Backend backend = ocl::Context::shared() ? flow::Backend::OpenCL : flow::Backend::Reference;
  double cleanOff = 0, cleanOn = 0, off = 0, on = 0;
  run("clean", 0, backend, &cleanOff);
  run("clean", 0.07, backend, &cleanOn);
  run("noisy", 0, backend, &off);
  const auto noisyOn = run("noisy", 0.07, backend, &on);
  std::printf("myocardium EPE median without / with the sweeps: clean %.3f / %.3f mm, noisy %.3f / %.3f mm\n", cleanOff, cleanOn, off, on);
  EXPECT_LT(std::abs(cleanOn - cleanOff), 0.05 * cleanOff);
  EXPECT_LT(on, 0.9 * off);
  if (ocl::Context::shared()) {
    const auto ref = run("noisy", 0.07, flow::Backend::Reference, nullptr);
    std::vector<double> d;
    for (size_t i = 0; i + 2 < ref.size(); i += 3) d.push_back(std::hypot(ref[i] - noisyOn[i], ref[i + 1] - noisyOn[i + 1], ref[i + 2] - noisyOn[i + 2]));
    std::sort(d.begin(), d.end());
    EXPECT_LT(d[size_t(0.999 * double(d.size() - 1))], 1e-3);
  } else {
    test::openCLHalfSkipped(ocl::Context::unavailableReason());
  }
}
