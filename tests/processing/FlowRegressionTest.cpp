// The default flow's accuracy on the phantom may not drift from what
// docs/BENCHMARKS.md reports: the myocardium's median end-point error on
// `clean`, `noisy` and `through-plane`, over the benchmark's two phase pairs
// and with the same metric (bench/PhantomFlowMetrics.h), within 10 % of the
// figures written beside the phantom table there. A change that moves them
// further reruns the benchmark and updates both.
#include "LucasKanade3D.h"
#include "OpenCLContext.h"
#include "PhantomFlowMetrics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>
#include <ostream>
#include <string>

using namespace motiontf;

namespace {

struct Documented {
  const char* scene;
  double myoMedianMm;  // docs/BENCHMARKS.md, "Regression bounds"
};

void PrintTo(const Documented& d, std::ostream* os) { *os << d.scene << " " << d.myoMedianMm << " mm"; }

class FlowRegression : public ::testing::TestWithParam<Documented> {};

// The benchmark's measure: the myocardium's median end-point error, mean
// over its phase pairs, of the flow with `p` (given the scene's noise).
// The benchmark's figures are OpenCL's; the reference gives the same
// medians (the table's reference rows).
double myocardiumMedian(const char* scene, flow::FlowParams p) {
  const auto ph = phantom::simulatePhantom(phantom::loadScene(scene));
  const auto scale = flow::robustScale(ph.image);
  p.noiseSigma = bench::normalisedNoise(ph.image, scale);
  const flow::Backend backend = ocl::Context::shared() ? flow::Backend::OpenCL : flow::Backend::Reference;
  double sum = 0;
  for (size_t t : bench::benchmarkPairs()) {
    const auto f = flow::lucasKanade3D(flow::phaseVolume(ph.image, t, scale), flow::phaseVolume(ph.image, t + 1, scale), p, backend);
    sum += bench::measurePhantomFlow(f.displacementMm, ph, t).myoMedian;
  }
  return sum / double(bench::benchmarkPairs().size());
}

} // namespace

TEST_P(FlowRegression, MyocardiumErrorStaysWithinTenPercentOfTheBenchmark) {
  const Documented d = GetParam();
  const double got = myocardiumMedian(d.scene, flow::FlowParams{});
  std::printf("%s: myocardium EPE median %.3f mm (documented %.3f)\n", d.scene, got, d.myoMedianMm);
  EXPECT_LE(got, 1.1 * d.myoMedianMm) << d.scene << ": the default flow got worse than docs/BENCHMARKS.md says";
  EXPECT_GE(got, 0.9 * d.myoMedianMm) << d.scene << ": better than docs/BENCHMARKS.md says; rerun bench/flow_accuracy and update it";
}

INSTANTIATE_TEST_SUITE_P(Phantom, FlowRegression,
                         ::testing::Values(Documented{"clean", 0.268}, Documented{"noisy", 0.296}, Documented{"through-plane", 0.557}),
                         [](const auto& info) { std::string s = info.param.scene; std::replace(s.begin(), s.end(), '-', '_'); return s; });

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
  }
}
