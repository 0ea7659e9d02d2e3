#include "LucasKanade3D.h"
#include <cmath>
#include <cstdio>
#include <cstdlib>
using namespace motiontf::flow;
int main(int argc, char** argv) {
  double dx = argc > 1 ? atof(argv[1]) : 3.0;
  int levels = argc > 2 ? atoi(argv[2]) : 1;
  Volume I, J; I.size = J.size = {48, 48, 12}; I.spacingMm = J.spacingMm = {1.4, 1.4, 8};
  auto f = [](double x, double y, double z) { double r2 = (x-33)*(x-33)+(y-33)*(y-33) + (z-44)*(z-44)*0.1; return std::exp(-r2/150.0) + 0.5*std::exp(-((x-20)*(x-20)+(y-40)*(y-40))/60.0); };
  for (size_t z = 0; z < 12; ++z) for (size_t y = 0; y < 48; ++y) for (size_t x = 0; x < 48; ++x) {
    double px = x * 1.4, py = y * 1.4, pz = z * 8.0;
    I.data.push_back(float(f(px, py, pz))); J.data.push_back(float(f(px - dx, py, pz)));
  }
  FlowParams p; p.levels = levels;
  for (auto be : {Backend::Reference, Backend::OpenCL}) {
    auto r = lucasKanade3D(I, J, p, be);
    double ex=0, ey=0, ez=0; int n=0;
    for (size_t y = 14; y < 34; ++y) for (size_t x = 14; x < 34; ++x) { size_t i = (6*48+y)*48+x; ex += r.displacementMm[3*i]-dx; ey += std::abs(r.displacementMm[3*i+1]); ez += std::abs(r.displacementMm[3*i+2]); ++n; }
    printf("mean err x %.4f |y| %.4f |z| %.4f\n", ex/n, ey/n, ez/n);
    size_t c = (6 * 48 + 24) * 48 + 24;
    printf("%s: v at centre = %.4f %.4f %.4f (unsolved %zu)\n", be == Backend::OpenCL ? "ocl" : "ref", r.displacementMm[3*c], r.displacementMm[3*c+1], r.displacementMm[3*c+2], r.unsolved);
  }
}
