#include "MotionEstimation.h"
#include "PhantomSimulator.h"
#include "HeartModel.h"
#include <chrono>
#include <cstdio>
#include <algorithm>
#include <cstdlib>
#include <cmath>
using namespace motiontf;
int main(int argc, char** argv) {
  auto scene = phantom::loadScene(argc > 1 ? argv[1] : "clean");
  auto ph = phantom::simulatePhantom(scene);
  flow::FlowParams p;
  if (argc > 2) p.levels = atoi(argv[2]);
  if (argc > 3) p.windowVoxels = {atoi(argv[3]), atoi(argv[3]), atoi(argv[4])};
  if (argc > 5) p.minEigenvalue = atof(argv[5]);
  if (argc > 6) p.minEigenRatio = atof(argv[6]);
  if (getenv("FILL")) { int a, b, c; sscanf(getenv("FILL"), "%d,%d,%d", &a, &b, &c); p.fillWindowVoxels = {a, b, c}; }
  if (getenv("ITERS")) p.iterations = atoi(getenv("ITERS"));
  if (getenv("EPS")) p.epsilonMm = atof(getenv("EPS"));
  auto sc = flow::robustScale(ph.image);
  size_t t = 5;
  auto I = flow::phaseVolume(ph.image, t, sc), J = flow::phaseVolume(ph.image, t+1, sc);
  for (auto be : {flow::Backend::OpenCL, flow::Backend::OpenCL, flow::Backend::Reference}) {
    if (be == flow::Backend::Reference && getenv("NOREF")) continue;
    auto t0 = std::chrono::steady_clock::now();
    auto f = flow::lucasKanade3D(I, J, p, be);
    double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    std::vector<double> myo, stat, bg, myoXY, myoZ;
    const float* u = ph.displacement.phase(t);
    const auto* lab = ph.labelsOf(t);
    for (size_t i = 0; i < I.count(); ++i) {
      double e = std::sqrt(std::pow(f.displacementMm[3*i]-u[3*i],2)+std::pow(f.displacementMm[3*i+1]-u[3*i+1],2)+std::pow(f.displacementMm[3*i+2]-u[3*i+2],2));
      if (lab[i] == 2) { myo.push_back(e); myoXY.push_back(std::hypot(f.displacementMm[3*i]-u[3*i], f.displacementMm[3*i+1]-u[3*i+1])); myoZ.push_back(std::abs(f.displacementMm[3*i+2]-u[3*i+2])); }
      if (lab[i] == 1) stat.push_back(std::sqrt(std::pow(f.displacementMm[3*i],2)+std::pow(f.displacementMm[3*i+1],2)+std::pow(f.displacementMm[3*i+2],2)));
    }
    auto med = [](std::vector<double> v) { if (v.empty()) return -1.0; std::nth_element(v.begin(), v.begin()+v.size()/2, v.end()); return v[v.size()/2]; };
    double truthMed; { std::vector<double> tm; for (size_t i=0;i<I.count();++i) if (lab[i]==2) tm.push_back(std::sqrt(u[3*i]*u[3*i]+u[3*i+1]*u[3*i+1]+u[3*i+2]*u[3*i+2])); truthMed = med(tm);}
    printf("  xy %.3f z %.3f\n", med(myoXY), med(myoZ));
    printf("%s: %.0f ms, myo EPE median %.3f (truth |u| median %.3f), static |v| median %.4f, unsolved %zu\n", be==flow::Backend::OpenCL?"OpenCL":"ref", ms, med(myo), truthMed, med(stat), f.unsolved);
  }
}
