#pragma once
// Eigenvalues of the 3x3 structure tensor and its (pseudo-)inverse, in
// closed form, as the kernel does it (resources/kernels/lucas_kanade_3d.cl,
// solve_tensor): the eigenvalues by the trigonometric method (Smith 1961);
// G+ = sum over eigenvalues above tau of e e^T / lambda, written without
// an iterative decomposition:
//   three solved: G^-1 by the adjugate;
//   two solved:   (G + (l0 - l2) e2 e2^T)^-1 - e2 e2^T / l0 (e2: the unsolved direction);
//   one solved:   e0 e0^T / l0;
// an eigenvector as the largest cross product of two rows of G - l I.
#include <cmath>

namespace motiontf::flow {

struct PseudoInverse3 {
  double inverse[6];     // xx, xy, xz, yy, yz, zz
  double confidence;     // (directions solved / 3) * l / (l + tau), l the smallest solved eigenvalue
  int solvedDirections;  // eigenvalues above tau (all three needed when aperture is off)
};

// Descending eigenvalues of the symmetric matrix (a00 a01 a02 a11 a12 a22).
inline void eigenvalues3(const double* g, double* l) {
  const double p1 = g[1] * g[1] + g[2] * g[2] + g[4] * g[4];
  const double q = (g[0] + g[3] + g[5]) / 3;
  const double b0 = g[0] - q, b1 = g[3] - q, b2 = g[5] - q;
  const double p2 = b0 * b0 + b1 * b1 + b2 * b2 + 2 * p1;
  if (!(p2 > 0)) {
    l[0] = l[1] = l[2] = q;
    return;
  }
  const double p = std::sqrt(p2 / 6);
  const double det = b0 * (b1 * b2 - g[4] * g[4]) - g[1] * (g[1] * b2 - g[4] * g[2]) + g[2] * (g[1] * g[4] - b1 * g[2]);
  const double r = std::fmin(1.0, std::fmax(-1.0, det / (2 * p * p * p)));
  const double phi = std::acos(r) / 3;
  l[0] = q + 2 * p * std::cos(phi);
  l[2] = q + 2 * p * std::cos(phi + 2.0943951023931957);  // 2 pi / 3
  l[1] = 3 * q - l[0] - l[2];
}

// A unit eigenvector of eigenvalue `lambda`; false when G - lambda I has rank < 2.
inline bool eigenvector3(const double* g, double lambda, double* e) {
  const double r[3][3] = {{g[0] - lambda, g[1], g[2]}, {g[1], g[3] - lambda, g[4]}, {g[2], g[4], g[5] - lambda}};
  double best = 0;
  for (int a = 0; a < 2; ++a)
    for (int b = a + 1; b < 3; ++b) {
      const double c[3] = {r[a][1] * r[b][2] - r[a][2] * r[b][1], r[a][2] * r[b][0] - r[a][0] * r[b][2], r[a][0] * r[b][1] - r[a][1] * r[b][0]};
      const double n = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
      if (n > best) best = n, e[0] = c[0], e[1] = c[1], e[2] = c[2];
    }
  if (!(best > 0)) return false;
  const double s = 1 / std::sqrt(best);
  e[0] *= s, e[1] *= s, e[2] *= s;
  return true;
}

// Inverse of a symmetric 3x3 by its adjugate; false when not positive definite.
inline bool inverse3(const double* A, double* out) {
  const double c00 = A[3] * A[5] - A[4] * A[4], c01 = A[2] * A[4] - A[1] * A[5], c02 = A[1] * A[4] - A[2] * A[3];
  const double c11 = A[0] * A[5] - A[2] * A[2], c12 = A[1] * A[2] - A[0] * A[4], c22 = A[0] * A[3] - A[1] * A[1];
  const double det = A[0] * c00 + A[1] * c01 + A[2] * c02;
  if (!(det > 0)) return false;
  out[0] = c00 / det, out[1] = c01 / det, out[2] = c02 / det, out[3] = c11 / det, out[4] = c12 / det, out[5] = c22 / det;
  return true;
}

inline PseudoInverse3 pseudoInverse3(const double* g, double tauAbs, double ratio, bool aperture) {
  PseudoInverse3 r{{0, 0, 0, 0, 0, 0}, 0, 0};
  // No eigenvalue exceeds the trace: below the floor nothing is solvable.
  if (!(g[0] + g[3] + g[5] > tauAbs)) return r;
  double l[3];
  eigenvalues3(g, l);
  // A direction is observable when its eigenvalue passes the absolute floor
  // and is not negligible beside the strongest one (conditioning).
  const double tau = std::fmax(tauAbs, ratio * l[0]);
  const int solved = (l[0] > tau) + (l[1] > tau) + (l[2] > tau);
  if (solved == 0 || (!aperture && solved < 3)) return r;
  double e[3];
  if (solved == 3) {
    if (!inverse3(g, r.inverse)) return r;
  } else if (solved == 2) {
    if (!eigenvector3(g, l[2], e)) return r;
    const double k = l[0] - l[2];
    const double M[6] = {g[0] + k * e[0] * e[0], g[1] + k * e[0] * e[1], g[2] + k * e[0] * e[2],
                         g[3] + k * e[1] * e[1], g[4] + k * e[1] * e[2], g[5] + k * e[2] * e[2]};
    if (!inverse3(M, r.inverse)) return r;
    r.inverse[0] -= e[0] * e[0] / l[0], r.inverse[1] -= e[0] * e[1] / l[0], r.inverse[2] -= e[0] * e[2] / l[0];
    r.inverse[3] -= e[1] * e[1] / l[0], r.inverse[4] -= e[1] * e[2] / l[0], r.inverse[5] -= e[2] * e[2] / l[0];
  } else {
    if (!eigenvector3(g, l[0], e)) return r;
    r.inverse[0] = e[0] * e[0] / l[0], r.inverse[1] = e[0] * e[1] / l[0], r.inverse[2] = e[0] * e[2] / l[0];
    r.inverse[3] = e[1] * e[1] / l[0], r.inverse[4] = e[1] * e[2] / l[0], r.inverse[5] = e[2] * e[2] / l[0];
  }
  r.solvedDirections = solved;
  const double smallest = l[solved - 1];
  r.confidence = (solved / 3.0) * smallest / (smallest + tau);
  return r;
}

} // namespace motiontf::flow
