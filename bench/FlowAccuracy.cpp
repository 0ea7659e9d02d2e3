// Accuracy costs time: end-point error against phantom truth vs milliseconds
// per phase pair, for a grid of our settings, the double-precision reference,
// and the peers (ITK demons, OpenCV Farneback and DIS per slice), all on the
// same volumes in the same run.
//   flow_accuracy [--quick | --essentials] [--csv FILE] [--scene NAME ...] [--ours "NAME:key=value,..." ...]
// --essentials: the default, the previous default, the --ours rows, the
// reference and the peers, without the grid of settings.
#include "FlowPeers.h"
#include "FlowSettings.h"
#include "HeartModel.h"
#include "MotionEstimation.h"
#include "MotionEvidence.h"
#include "PhantomFlowMetrics.h"
#include "PhantomSimulator.h"

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

using namespace motiontf;
using Clock = std::chrono::steady_clock;

namespace {

using Metrics = bench::PhantomFlowMetrics;

struct Method {
  std::string name, settings;
  std::function<std::vector<float>(const flow::Volume&, const flow::Volume&)> run;
  bool isDefault = false;
};

} // namespace

int main(int argc, char** argv) {
  bool quick = false, essentials = false;
  std::string csvPath = "flow_accuracy.csv";
  std::vector<std::string> scenes, extra;
  CLI::App cli{"3D flow on the phantoms against their true displacement, beside ITK demons and OpenCV"};
  cli.add_flag("--quick", quick, "fewer settings in the grid");
  cli.add_flag("--essentials", essentials, "the defaults and the peers only, no grid of settings");
  cli.add_option("--ours", extra, "another row of ours, NAME:key=value,... (bench/FlowSettings.h); repeatable");
  cli.add_option("--csv", csvPath, "where the CSV goes")->capture_default_str();
  cli.add_option("--scene", scenes, "a phantom scene (default: clean, noisy, through-plane, hard); repeatable");
  CLI11_PARSE(cli, argc, argv);
  if (scenes.empty()) scenes = {"clean", "noisy", "through-plane", "hard"};
  std::vector<Method> methods;
  const flow::FlowParams defaults;
  // The scenes' grid: a window named in voxels is the default's where it resolves to the same count.
  const std::array<double, 3> phantomSpacing = phantom::GridSpec{}.spacingMm;
  auto isDefault = [&](const flow::FlowParams& p) { return p.resolvedFor(phantomSpacing).key() == defaults.resolvedFor(phantomSpacing).key(); };
  // The scene's noise scale, as estimateMotion gives it to each pair (from the whole study).
  double sceneSigma = 0;
  auto withNoise = [&sceneSigma](flow::FlowParams p) {
    if (p.noiseSigma <= 0) p.noiseSigma = sceneSigma;
    return p;
  };
  auto ours = [&](flow::FlowParams p, const std::string& name) {
    const bool isDef = isDefault(p);
    methods.push_back({name, bench::describeFlowSettings(p), [p, &withNoise](const flow::Volume& a, const flow::Volume& b) { return flow::lucasKanade3D(a, b, withNoise(p), flow::Backend::OpenCL).displacementMm; }, isDef});
  };
  std::vector<std::array<int, 3>> windows = {{5, 5, 1}, {9, 9, 1}, {9, 9, 3}, {13, 13, 3}};
  if (essentials) windows.clear();
  for (int levels : {1, 2, 3})
    for (int iterations : {1, 3, 5})
      for (const auto& w : windows) {
        if (quick && !(iterations == 5)) continue;
        flow::FlowParams p = defaults;
        p.levels = levels, p.iterations = iterations, p.windowVoxels = w;
        ours(p, "motiontf LK3D (OpenCL)");
      }
  // The combined local-global term: plain Lucas-Kanade (0) and its weight and sweeps.
  for (double smooth : {0.0, 3e-4, 1e-3, 3e-3, 1e-2})
    for (int sweeps : {3, 6, 10}) {
      if (essentials) continue;
      if ((smooth == 0 && sweeps != 3) || (quick && sweeps != 6 && smooth != 0)) continue;
      flow::FlowParams p = defaults;
      p.smoothness = smooth, p.smoothSweeps = smooth > 0 ? sweeps : 0;
      if (!isDefault(p)) ours(p, "motiontf LK3D (OpenCL)");
    }
  if (std::none_of(methods.begin(), methods.end(), [](auto& m) { return m.isDefault; })) ours(defaults, "motiontf LK3D (OpenCL)");
  ours(flow::FlowParams::previousDefault(), "motiontf LK3D previous default (OpenCL)");
  for (const auto& spec : extra) {
    std::string name;
    ours(bench::parseFlowSettings(spec, name), name);
  }
  methods.push_back({"motiontf LK3D reference (double)", "defaults", [&](const flow::Volume& a, const flow::Volume& b) {
                       return flow::lucasKanade3D(a, b, withNoise(defaults), flow::Backend::Reference).displacementMm;
                     }});
  methods.push_back({"ITK diffeomorphic demons", "single level, sigma 2 voxels, 30 iterations",
                     [](const flow::Volume& a, const flow::Volume& b) { return bench::itkDiffeomorphicDemons(a, b, 30, 2.0); }});
  methods.push_back({"OpenCV Farneback per slice", "pyr 0.5 x3, win 15, 3 it, poly 5/1.2",
                     [](const flow::Volume& a, const flow::Volume& b) { return bench::opencvFarnebackPerSlice(a, b); }});
  methods.push_back({"OpenCV DIS per slice", "PRESET_MEDIUM",
                     [](const flow::Volume& a, const flow::Volume& b) { return bench::opencvDisPerSlice(a, b); }});

  std::ofstream csv(csvPath);
  csv << "scene,method,settings,default,ms_per_pair,myo_epe_median_mm,myo_epe_p95_mm,myo_inplane_median_mm,outside_epe_median_mm,outside_epe_p95_mm,static_median_speed_mm\n";
  std::printf("OpenCL: %s\n", flow::backendDescription().c_str());
  const std::vector<size_t>& pairs = bench::benchmarkPairs();
  for (const std::string& sceneStr : scenes) {
    const char* sceneName = sceneStr.c_str();
    const auto ph = phantom::simulatePhantom(phantom::loadScene(sceneName));
    const auto scale = flow::robustScale(ph.image);
    {
      const auto v = flow::phaseVolume(ph.image, 0, scale);
      const double sigma = sceneSigma = bench::normalisedNoise(ph.image, scale);
      std::printf("\n(%s: Rician noise %.4f of the normalised range, gradient noise energy per in-plane axis %.2e /mm^2)\n", sceneName, sigma,
                  sigma * sigma / (2 * v.spacingMm[0] * v.spacingMm[0]));
    }
    std::printf("\n## %s\n\n| method | settings | ms/pair | myo EPE median | myo EPE p95 | myo in-plane median | outside median | static median |v| |\n|---|---|---|---|---|---|---|---|\n", sceneName);
    // Warm the OpenCL program cache so that no row pays the kernel build.
    {
      auto a = flow::phaseVolume(ph.image, 0, scale), b = flow::phaseVolume(ph.image, 1, scale);
      (void)flow::lucasKanade3D(a, b, withNoise(defaults), flow::Backend::OpenCL);
    }
    for (const auto& m : methods) {
      double ms = 0;
      Metrics sum{0, 0, 0, 0, 0, 0};
      for (size_t t : pairs) {
        auto a = flow::phaseVolume(ph.image, t, scale), b = flow::phaseVolume(ph.image, t + 1, scale);
        auto t0 = Clock::now();
        auto est = m.run(a, b);
        ms += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        Metrics k = bench::measurePhantomFlow(est, ph, t);
        sum.myoMedian += k.myoMedian, sum.myoP95 += k.myoP95, sum.myoInPlaneMedian += k.myoInPlaneMedian;
        sum.outsideMedian += k.outsideMedian, sum.outsideP95 += k.outsideP95;
        sum.staticMedian += std::isnan(k.staticMedian) ? 0 : k.staticMedian;
      }
      const double n = double(pairs.size());
      const bool hasStatic = std::string(sceneName) == "hard";
      std::printf("| %s%s | %s | %.0f | %.3f | %.3f | %.3f | %.3f | %s |\n", m.name.c_str(), m.isDefault ? " **default**" : "", m.settings.c_str(),
                  ms / n, sum.myoMedian / n, sum.myoP95 / n, sum.myoInPlaneMedian / n, sum.outsideMedian / n,
                  hasStatic ? std::to_string(sum.staticMedian / n).substr(0, 5).c_str() : "-");
      std::fflush(stdout);
      csv << sceneName << ",\"" << m.name << "\",\"" << m.settings << "\"," << (m.isDefault ? 1 : 0) << "," << ms / n << "," << sum.myoMedian / n
          << "," << sum.myoP95 / n << "," << sum.myoInPlaneMedian / n << "," << sum.outsideMedian / n << "," << sum.outsideP95 / n << ","
          << (hasStatic ? sum.staticMedian / n : NAN) << "\n";
    }
  }
  std::printf("\nCSV written to %s\n", csvPath.c_str());
  return 0;
}
