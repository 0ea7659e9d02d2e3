#pragma once
// Eigen-decomposition of the 3x3 structure tensor and its (pseudo-)inverse,
// as the kernel does it (resources/kernels/lucas_kanade_3d.cl, solve_tensor):
// cyclic Jacobi (at most 6 sweeps, stopping once off-diagonal terms vanish),
// then G+ = sum over eigenvalues above tau of e e^T / lambda.
#include <cmath>

namespace motiontf::flow {

struct PseudoInverse3 {
  double inverse[6];     // xx, xy, xz, yy, yz, zz
  double confidence;     // (directions solved / 3) * l / (l + tau), l the smallest solved eigenvalue
  int solvedDirections;  // eigenvalues above tau (all three needed when aperture is off)
};

inline constexpr int kJacobiSweeps = 6;

inline PseudoInverse3 pseudoInverse3(const double* g, double tauAbs, double ratio, bool aperture) {
  double a[3][3] = {{g[0], g[1], g[2]}, {g[1], g[3], g[4]}, {g[2], g[4], g[5]}};
  double V[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (int sweep = 0; sweep < kJacobiSweeps; ++sweep) {
    const double off = std::fabs(a[0][1]) + std::fabs(a[0][2]) + std::fabs(a[1][2]);
    const double diag = std::fabs(a[0][0]) + std::fabs(a[1][1]) + std::fabs(a[2][2]);
    if (off <= 1e-12 * diag || off == 0) break;  // diagonal to working precision
    for (int p = 0; p < 2; ++p)
      for (int q = p + 1; q < 3; ++q) {
        const double apq = a[p][q];
        if (std::fabs(apq) <= 1e-30 * (std::fabs(a[p][p]) + std::fabs(a[q][q])) || apq == 0.0) continue;
        const double theta = (a[q][q] - a[p][p]) / (2 * apq);
        const double t = (theta >= 0 ? 1.0 : -1.0) / (std::fabs(theta) + std::sqrt(theta * theta + 1));
        const double c = 1 / std::sqrt(t * t + 1), s = t * c;
        for (int k = 0; k < 3; ++k) {  // A <- J^T A J
          const double akp = a[k][p], akq = a[k][q];
          a[k][p] = c * akp - s * akq;
          a[k][q] = s * akp + c * akq;
        }
        for (int k = 0; k < 3; ++k) {
          const double apk = a[p][k], aqk = a[q][k];
          a[p][k] = c * apk - s * aqk;
          a[q][k] = s * apk + c * aqk;
        }
        for (int k = 0; k < 3; ++k) {
          const double vkp = V[k][p], vkq = V[k][q];
          V[k][p] = c * vkp - s * vkq;
          V[k][q] = s * vkp + c * vkq;
        }
      }
  }
  PseudoInverse3 r{{0, 0, 0, 0, 0, 0}, 0, 0};
  // A direction is observable when its eigenvalue passes the absolute floor
  // and is not negligible beside the strongest one (conditioning).
  const double lmax = std::fmax(a[0][0], std::fmax(a[1][1], a[2][2]));
  const double tau = std::fmax(tauAbs, ratio * lmax);
  double smallest = 0;
  for (int e = 0; e < 3; ++e) {
    const double l = a[e][e];
    if (!(l > tau)) continue;
    if (r.solvedDirections == 0 || l < smallest) smallest = l;
    ++r.solvedDirections;
  }
  if (r.solvedDirections == 0 || (!aperture && r.solvedDirections < 3)) {
    r.solvedDirections = aperture ? r.solvedDirections : 0;
    if (!aperture) return r;
  }
  for (int e = 0; e < 3; ++e) {
    const double l = a[e][e];
    if (!(l > tau)) continue;
    const double x = V[0][e], y = V[1][e], z = V[2][e];
    r.inverse[0] += x * x / l, r.inverse[1] += x * y / l, r.inverse[2] += x * z / l;
    r.inverse[3] += y * y / l, r.inverse[4] += y * z / l, r.inverse[5] += z * z / l;
  }
  r.confidence = r.solvedDirections ? (r.solvedDirections / 3.0) * smallest / (smallest + tau) : 0.0;
  return r;
}

} // namespace motiontf::flow
