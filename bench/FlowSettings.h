#pragma once
// Flow settings named on a benchmark's command line, so that a candidate can
// be measured beside the defaults in the same run:
//   "NAME:levels=2,window=13x13x1 (or windowMm=17.5),finestWindowZ=1,finestInPlane=1,iterations=3,smoothness=0,sweeps=6,smoothFinest=0,static=1,evidence=1,median=1"
// Keys not given keep the defaults. `inplane=1` (where the caller passes
// `inPlaneOnly`) asks it to drop the through-plane component afterwards.
#include "LucasKanade3D.h"

#include <algorithm>
#include <cstdio>
#include <sstream>
#include <stdexcept>
#include <string>

namespace motiontf::bench {

inline flow::FlowParams parseFlowSettings(const std::string& spec, std::string& name, bool* inPlaneOnly = nullptr) {
  if (inPlaneOnly) *inPlaneOnly = false;
  flow::FlowParams p;
  const auto colon = spec.find(':');
  name = colon == std::string::npos ? spec : spec.substr(0, colon);
  std::stringstream ss(colon == std::string::npos ? "" : spec.substr(colon + 1));
  std::string kv;
  bool inVoxels = false, inMm = false;
  while (std::getline(ss, kv, ',')) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos) throw std::invalid_argument("flow setting '" + kv + "' is not key=value");
    const std::string k = kv.substr(0, eq), v = kv.substr(eq + 1);
    if (k == "levels") p.levels = std::stoi(v);
    else if (k == "iterations") p.iterations = std::stoi(v);
    else if (k == "throughPlaneIterations") p.throughPlaneIterations = std::stoi(v);
    else if (k == "smoothness") p.smoothness = std::stod(v);
    else if (k == "sweeps") p.smoothSweeps = std::stoi(v);
    else if (k == "minEigenvalue") p.minEigenvalue = std::stod(v);
    else if (k == "evidence") p.motionEvidence = std::stoi(v) != 0;
    else if (k == "static") p.staticTest = std::stod(v);
    else if (k == "closure") p.cycleClosure = std::stoi(v) != 0;
    else if (k == "window") {
      inVoxels = true;
      if (std::sscanf(v.c_str(), "%dx%dx%d", &p.windowVoxels[0], &p.windowVoxels[1], &p.windowVoxels[2]) != 3)
        throw std::invalid_argument("window must be XxYxZ, got " + v);
    } else if (k == "windowMm") {
      inMm = true;
      p.windowMm = std::stod(v);
      p.windowVoxels[0] = p.windowVoxels[1] = 0;
    } else if (k == "symmetric") p.symmetricGradient = std::stoi(v) != 0;
    else if (k == "smoothFinest") p.smoothFinestLevel = std::stoi(v) != 0;
    else if (k == "finestWindowZ") p.finestWindowZ = std::stoi(v);
    else if (k == "finestInPlane") p.finestInPlane = std::stoi(v) != 0;
    else if (k == "median") p.medianFilter = std::stoi(v) != 0;
    else if (k == "prior") p.finestPriorMm = std::stod(v);
    else if (k == "inplane" && inPlaneOnly) *inPlaneOnly = std::stoi(v) != 0;
    else throw std::invalid_argument("unknown flow setting " + k);
  }
  if (inVoxels && inMm)
    throw std::invalid_argument("give window=XxYxZ (voxels) or windowMm= (mm in-plane), not both");
  p.validate();
  return p;
}

inline std::string describeFlowSettings(const flow::FlowParams& p) {
  char w[48];
  if (p.windowInMm()) std::snprintf(w, sizeof w, "%g mm in-plane x %d", p.windowMm, p.windowVoxels[2]);
  else std::snprintf(w, sizeof w, "%dx%dx%d", p.windowVoxels[0], p.windowVoxels[1], p.windowVoxels[2]);
  char s[320];
  std::snprintf(s, sizeof s, "levels=%d window=%s (finest z %d%s) iterations=%d (at most %d where a level solves z on thick slices) smoothness=%g sweeps=%d (finest level %s) %s gradient, static test %g, evidence=%d closure=%d median=%d", p.levels,
                w, p.finestWindowZ, p.finestInPlane ? ", in-plane on thick slices" : "", p.iterations, p.throughPlaneIterations ? std::min(p.iterations, p.throughPlaneIterations) : p.iterations, p.smoothness, p.smoothSweeps,
                p.smoothFinestLevel ? "too" : "not", p.symmetricGradient ? "symmetric" : "grad I", p.staticTest, int(p.motionEvidence), int(p.cycleClosure), int(p.medianFilter));
  std::string out = s;
  if (p.finestPriorMm > 0 && !p.smoothFinestLevel) out += ", finest sweeps under a " + std::to_string(p.finestPriorMm).substr(0, 5) + " mm prior";
  return out;
}

} // namespace motiontf::bench
