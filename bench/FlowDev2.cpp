#include "LucasKanade3D.h"
#include <cmath>
#include <cstdio>
#include <cstdlib>
using namespace motiontf::flow;
double texture(double x, double y, double z) {
  return 0.5 + 0.2 * std::sin(x * 0.31 + 0.4 * y) + 0.15 * std::cos(y * 0.23 - 0.2 * z) + 0.15 * std::sin(z * 0.37 + 0.3 * x) + 0.05 * std::sin(x * 0.11) * std::cos(y * 0.13);
}
int main(int argc, char** argv) {
  int levels = argc > 1 ? atoi(argv[1]) : 1;
  double ratio = argc > 2 ? atof(argv[2]) : 0.01;
  Volume I, J; I.size = J.size = {32, 32, 24}; I.spacingMm = J.spacingMm = {1, 1, 1};
  for (size_t z = 0; z < 24; ++z) for (size_t y = 0; y < 32; ++y) for (size_t x = 0; x < 32; ++x) {
    I.data.push_back(float(texture(x, y, z))); J.data.push_back(float(texture(x - atof(getenv("DX")), y - atof(getenv("DY")), z - atof(getenv("DZ")))));
  }
  FlowParams p; p.levels = levels; p.windowVoxels = {7,7,7}; p.fillWindowVoxels = {0,0,0}; p.minEigenRatio = ratio;
  if (getenv("ITERS")) p.iterations = atoi(getenv("ITERS"));
  auto r = lucasKanade3D(I, J, p, Backend::Reference);
  for (size_t c : {(12 * 32 + 16) * 32 + 16, (8 * 32 + 10) * 32 + 20})
  printf("levels %d ratio %g: v = %.4f %.4f %.4f conf %.3f\n", levels, ratio, r.displacementMm[3*c], r.displacementMm[3*c+1], r.displacementMm[3*c+2], r.confidence[c]);
}
