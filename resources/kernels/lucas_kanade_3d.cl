// Pyramidal iterative 3D Lucas-Kanade, dense form (paper §5.3).
// Twin of processing/flow/LucasKanade3DReference.cpp: the same steps, in
// float (the tensor solve in double where the device has cl_khr_fp64).
// Every kernel works on one voxel per work item; sums run in a fixed order,
// so results are bit-identical between runs.

#ifdef cl_khr_fp64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
#else
typedef float real;
#endif

inline int idx3(int x, int y, int z, int nx, int ny) { return (z * ny + y) * nx + x; }

// [1 4 6 4 1]/16 along `axis`, clamped: comps values per voxel.
__kernel void smooth_axis(__global const float* in, __global float* out, int nx, int ny, int nz, int comps, int axis) {
  const int i = get_global_id(0);
  if (i >= nx * ny * nz) return;
  const int x = i % nx, y = (i / nx) % ny, z = i / (nx * ny);
  const float w[5] = {1.0f / 16, 4.0f / 16, 6.0f / 16, 4.0f / 16, 1.0f / 16};
  const int n = axis == 0 ? nx : axis == 1 ? ny : nz;
  const int p = axis == 0 ? x : axis == 1 ? y : z;
  for (int c = 0; c < comps; ++c) {
    float acc = 0.0f;
    for (int k = -2; k <= 2; ++k) {
      int q = clamp(p + k, 0, n - 1);
      int j = axis == 0 ? idx3(q, y, z, nx, ny) : axis == 1 ? idx3(x, q, z, nx, ny) : idx3(x, y, q, nx, ny);
      acc += w[k + 2] * in[j * comps + c];
    }
    out[i * comps + c] = acc;
  }
}

__kernel void subsample(__global const float* fine, __global float* coarse, int fnx, int fny, int cnx, int cny, int cnz, int hx, int hy, int hz) {
  const int i = get_global_id(0);
  if (i >= cnx * cny * cnz) return;
  const int x = i % cnx, y = (i / cnx) % cny, z = i / (cnx * cny);
  coarse[i] = fine[idx3(hx ? 2 * x : x, hy ? 2 * y : y, hz ? 2 * z : z, fnx, fny)];
}

// Trilinear sample at a continuous index, clamped to the grid.
inline float sample_at(__global const float* f, int comps, int c, float px, float py, float pz, int nx, int ny, int nz) {
  px = clamp(px, 0.0f, (float)(nx - 1));
  py = clamp(py, 0.0f, (float)(ny - 1));
  pz = clamp(pz, 0.0f, (float)(nz - 1));
  const int x0 = min((int)floor(px), nx - 1), y0 = min((int)floor(py), ny - 1), z0 = min((int)floor(pz), nz - 1);
  const float tx = px - x0, ty = py - y0, tz = pz - z0;
  const int x1 = min(x0 + 1, nx - 1), y1 = min(y0 + 1, ny - 1), z1 = min(z0 + 1, nz - 1);
  float acc = 0.0f;
  acc += (1 - tx) * (1 - ty) * (1 - tz) * f[idx3(x0, y0, z0, nx, ny) * comps + c];
  acc += tx * (1 - ty) * (1 - tz) * f[idx3(x1, y0, z0, nx, ny) * comps + c];
  acc += (1 - tx) * ty * (1 - tz) * f[idx3(x0, y1, z0, nx, ny) * comps + c];
  acc += tx * ty * (1 - tz) * f[idx3(x1, y1, z0, nx, ny) * comps + c];
  acc += (1 - tx) * (1 - ty) * tz * f[idx3(x0, y0, z1, nx, ny) * comps + c];
  acc += tx * (1 - ty) * tz * f[idx3(x1, y0, z1, nx, ny) * comps + c];
  acc += (1 - tx) * ty * tz * f[idx3(x0, y1, z1, nx, ny) * comps + c];
  acc += tx * ty * tz * f[idx3(x1, y1, z1, nx, ny) * comps + c];
  return acc;
}

// Flow is in mm: carried to the finer grid by interpolation, not scaled.
__kernel void upsample_flow(__global const float* coarse, __global float* fine, int cnx, int cny, int cnz, int fnx, int fny, int fnz, int hx, int hy, int hz) {
  const int i = get_global_id(0);
  if (i >= fnx * fny * fnz) return;
  const int x = i % fnx, y = (i / fnx) % fny, z = i / (fnx * fny);
  const float px = hx ? 0.5f * x : (float)x, py = hy ? 0.5f * y : (float)y, pz = hz ? 0.5f * z : (float)z;
  for (int c = 0; c < 3; ++c) fine[3 * i + c] = sample_at(coarse, 3, c, px, py, pz, cnx, cny, cnz);
}

// Central differences in mm; one-sided at borders; 0 across an axis of size 1.
// Also writes the six structure tensor products.
__kernel void gradient_products(__global const float* I, __global float* g, __global float* prod, int nx, int ny, int nz, float hx, float hy, float hz) {
  const int i = get_global_id(0);
  if (i >= nx * ny * nz) return;
  const int x = i % nx, y = (i / nx) % ny, z = i / (nx * ny);
  float gx = 0.0f, gy = 0.0f, gz = 0.0f;
  if (nx > 1) { int a = max(x - 1, 0), b = min(x + 1, nx - 1); gx = (I[idx3(b, y, z, nx, ny)] - I[idx3(a, y, z, nx, ny)]) / ((b - a) * hx); }
  if (ny > 1) { int a = max(y - 1, 0), b = min(y + 1, ny - 1); gy = (I[idx3(x, b, z, nx, ny)] - I[idx3(x, a, z, nx, ny)]) / ((b - a) * hy); }
  if (nz > 1) { int a = max(z - 1, 0), b = min(z + 1, nz - 1); gz = (I[idx3(x, y, b, nx, ny)] - I[idx3(x, y, a, nx, ny)]) / ((b - a) * hz); }
  g[3 * i] = gx; g[3 * i + 1] = gy; g[3 * i + 2] = gz;
  prod[6 * i] = gx * gx; prod[6 * i + 1] = gx * gy; prod[6 * i + 2] = gx * gz;
  prod[6 * i + 3] = gy * gy; prod[6 * i + 4] = gy * gz; prod[6 * i + 5] = gz * gz;
}

// Window sum along one axis, neighbours outside the grid left out. One
// kernel per (axis, components) so that the loops have constant bounds.
#define BOX_KERNEL(NAME, AXIS, COMPS)                                                                  \
  __kernel void NAME(__global const float* in, __global float* out, int nx, int ny, int nz, int r) {  \
    const int i = get_global_id(0);                                                                  \
    if (i >= nx * ny * nz) return;                                                                   \
    const int x = i % nx, y = (i / nx) % ny, z = i / (nx * ny);                                      \
    const int n = AXIS == 0 ? nx : AXIS == 1 ? ny : nz;                                              \
    const int p = AXIS == 0 ? x : AXIS == 1 ? y : z;                                                 \
    const int stride = AXIS == 0 ? 1 : AXIS == 1 ? nx : nx * ny;                                     \
    const int lo = max(p - r, 0), hi = min(p + r, n - 1);                                            \
    float acc[COMPS];                                                                                \
    for (int c = 0; c < COMPS; ++c) acc[c] = 0.0f;                                                   \
    for (int q = lo; q <= hi; ++q) {                                                                 \
      const int j = i + (q - p) * stride;                                                            \
      for (int c = 0; c < COMPS; ++c) acc[c] += in[j * COMPS + c];                                   \
    }                                                                                                \
    for (int c = 0; c < COMPS; ++c) out[i * COMPS + c] = acc[c];                                     \
  }
BOX_KERNEL(box_x3, 0, 3) BOX_KERNEL(box_y3, 1, 3) BOX_KERNEL(box_z3, 2, 3)
BOX_KERNEL(box_x6, 0, 6) BOX_KERNEL(box_y6, 1, 6) BOX_KERNEL(box_z6, 2, 6)

// G+ by cyclic Jacobi (6 sweeps), as SymmetricEigen3.h.
__kernel void solve_tensor(__global const float* G, __global float* Ginv, __global float* conf, __global int* none, int n, float tauAbs, float ratio, int aperture) {
  const int i = get_global_id(0);
  if (i >= n) return;
  real a[3][3], V[3][3];
  a[0][0] = G[6 * i]; a[0][1] = a[1][0] = G[6 * i + 1]; a[0][2] = a[2][0] = G[6 * i + 2];
  a[1][1] = G[6 * i + 3]; a[1][2] = a[2][1] = G[6 * i + 4]; a[2][2] = G[6 * i + 5];
  for (int r = 0; r < 3; ++r) for (int c = 0; c < 3; ++c) V[r][c] = r == c ? 1 : 0;
  // Rotations written out for each (p, q) so that every index is a constant
  // and the matrices stay in registers.
#define JACOBI_ROTATE(P, Q)                                                                          \
  {                                                                                                  \
    const real apq = a[P][Q];                                                                        \
    if (!(fabs(apq) <= (real)1e-30 * (fabs(a[P][P]) + fabs(a[Q][Q])) || apq == 0)) {                 \
      const real theta = (a[Q][Q] - a[P][P]) / (2 * apq);                                            \
      const real t = (theta >= 0 ? (real)1 : (real)-1) / (fabs(theta) + sqrt(theta * theta + 1));    \
      const real c = 1 / sqrt(t * t + 1), s = t * c;                                                 \
      for (int k = 0; k < 3; ++k) { const real akp = a[k][P], akq = a[k][Q]; a[k][P] = c * akp - s * akq; a[k][Q] = s * akp + c * akq; } \
      for (int k = 0; k < 3; ++k) { const real apk = a[P][k], aqk = a[Q][k]; a[P][k] = c * apk - s * aqk; a[Q][k] = s * apk + c * aqk; } \
      for (int k = 0; k < 3; ++k) { const real vkp = V[k][P], vkq = V[k][Q]; V[k][P] = c * vkp - s * vkq; V[k][Q] = s * vkp + c * vkq; } \
    }                                                                                                \
  }
  for (int sweep = 0; sweep < 6; ++sweep) {
    const real off = fabs(a[0][1]) + fabs(a[0][2]) + fabs(a[1][2]);
    const real diag = fabs(a[0][0]) + fabs(a[1][1]) + fabs(a[2][2]);
    if (off <= (real)1e-12 * diag || off == 0) break;  // diagonal to working precision (same rule as the reference)
    JACOBI_ROTATE(0, 1)
    JACOBI_ROTATE(0, 2)
    JACOBI_ROTATE(1, 2)
  }
  const real lmax = fmax(a[0][0], fmax(a[1][1], a[2][2]));
  const real tau = fmax((real)tauAbs, (real)ratio * lmax);
  int solved = 0;
  real smallest = 0;
  for (int e = 0; e < 3; ++e) {
    const real l = a[e][e];
    if (!(l > tau)) continue;
    if (solved == 0 || l < smallest) smallest = l;
    ++solved;
  }
  real inv[6] = {0, 0, 0, 0, 0, 0};
  const int use = (solved > 0 && (aperture || solved == 3));
  if (use)
    for (int e = 0; e < 3; ++e) {
      const real l = a[e][e];
      if (!(l > tau)) continue;
      const real x = V[0][e], y = V[1][e], z = V[2][e];
      inv[0] += x * x / l; inv[1] += x * y / l; inv[2] += x * z / l;
      inv[3] += y * y / l; inv[4] += y * z / l; inv[5] += z * z / l;
    }
  for (int c = 0; c < 6; ++c) Ginv[6 * i + c] = (float)inv[c];
  conf[i] = use ? (float)((solved / (real)3) * smallest / (smallest + tau)) : 0.0f;
  none[i] = use ? 0 : 1;
}

// Each voxel's constraint linearised at its own estimate v(q):
// grad I(q) . w = delta(q) + grad I(q) . v(q), delta = I(q) - J(q + v(q)).
// m = grad I (delta + grad I . v); its window sum b gives the window's least
// squares solution w = G+ b, consistent when v varies across the window.
__kernel void mismatch(__global const float* I, __global const float* J, __global const float* g, __global const float* v, __global float* mis,
                       int nx, int ny, int nz, float hx, float hy, float hz) {
  const int i = get_global_id(0);
  if (i >= nx * ny * nz) return;
  const int x = i % nx, y = (i / nx) % ny, z = i / (nx * ny);
  const float wj = sample_at(J, 1, 0, x + v[3 * i] / hx, y + v[3 * i + 1] / hy, z + v[3 * i + 2] / hz, nx, ny, nz);
  const float d = I[i] - wj + g[3 * i] * v[3 * i] + g[3 * i + 1] * v[3 * i + 1] + g[3 * i + 2] * v[3 * i + 2];
  mis[3 * i] = d * g[3 * i]; mis[3 * i + 1] = d * g[3 * i + 1]; mis[3 * i + 2] = d * g[3 * i + 2];
}

// v += G+ (b - G v) for voxels still moving (directions G cannot see keep
// their value); counts those that moved by epsilon or more.
__kernel void update_flow(__global const float* G, __global const float* Ginv, __global const float* b, __global float* v, __global uchar* converged,
                          __global int* moving, int n, float eps2, float limx, float limy, float limz,
                          float stepx, float stepy, float stepz) {
  const int i = get_global_id(0);
  if (i >= n || converged[i]) return;
  __global const float* M = Ginv + 6 * i;
  __global const float* S = G + 6 * i;
  const float vx = v[3 * i], vy = v[3 * i + 1], vz = v[3 * i + 2];
  const float bx = b[3 * i] - (S[0] * vx + S[1] * vy + S[2] * vz);
  const float by = b[3 * i + 1] - (S[1] * vx + S[3] * vy + S[4] * vz);
  const float bz = b[3 * i + 2] - (S[2] * vx + S[4] * vy + S[5] * vz);
  // One step cannot be trusted beyond the window it was measured in.
  const float dx = clamp(M[0] * bx + M[1] * by + M[2] * bz, -stepx, stepx);
  const float dy = clamp(M[1] * bx + M[3] * by + M[4] * bz, -stepy, stepy);
  const float dz = clamp(M[2] * bx + M[4] * by + M[5] * bz, -stepz, stepz);
  v[3 * i] = clamp(v[3 * i] + dx, -limx, limx);
  v[3 * i + 1] = clamp(v[3 * i + 1] + dy, -limy, limy);
  v[3 * i + 2] = clamp(v[3 * i + 2] + dz, -limz, limz);
  if (dx * dx + dy * dy + dz * dz < eps2) converged[i] = 1;
  else atomic_inc(moving);
}

// Finest level only: v <- G+ G v, the part of the flow the data can see.
// Directions a coarser level guessed but this level cannot observe (z across
// thick slices, along an edge) are dropped rather than kept unchecked.
__kernel void project_observable(__global const float* G, __global const float* Ginv, __global float* v, int n) {
  const int i = get_global_id(0);
  if (i >= n) return;
  __global const float* S = G + 6 * i;
  __global const float* M = Ginv + 6 * i;
  const float vx = v[3 * i], vy = v[3 * i + 1], vz = v[3 * i + 2];
  const float gx = S[0] * vx + S[1] * vy + S[2] * vz;
  const float gy = S[1] * vx + S[3] * vy + S[4] * vz;
  const float gz = S[2] * vx + S[4] * vy + S[5] * vz;
  v[3 * i] = M[0] * gx + M[1] * gy + M[2] * gz;
  v[3 * i + 1] = M[1] * gx + M[3] * gy + M[4] * gz;
  v[3 * i + 2] = M[2] * gx + M[4] * gy + M[5] * gz;
}

// Combined local-global flow (Bruhn, Weickert & Schnorr 2005), one red-black
// SOR half-sweep: minimises sum (v - vd)' G (v - vd) + alpha sum |v_i - v_j|^2
// over the 6-neighbour voxel graph, where vd is the level's Lucas-Kanade
// estimate and G its window tensor. Where the window sees a direction, G
// holds v there; where it does not (z in the mid-ventricle, along an edge),
// the neighbours carry it in. Voxels of one parity read only the other
// parity, so the in-place update is race-free and deterministic. One work
// item per voxel of the given parity: ceil(nx/2) * ny * nz items.
__kernel void regularise_rb(__global const float* G, __global const float* vd, __global float* v, int nx, int ny, int nz, int parity,
                            float alpha, float omega, float limx, float limy, float limz) {
  const int hx = (nx + 1) / 2;
  const int k = get_global_id(0);
  if (k >= hx * ny * nz) return;
  const int y = (k / hx) % ny, z = k / (hx * ny);
  const int x = 2 * (k % hx) + ((y + z + parity) & 1);
  if (x >= nx) return;
  const int i = idx3(x, y, z, nx, ny);
  real s[3] = {0, 0, 0};
  int cnt = 0;
  const int nb[6] = {x > 0 ? i - 1 : -1, x + 1 < nx ? i + 1 : -1, y > 0 ? i - nx : -1, y + 1 < ny ? i + nx : -1,
                     z > 0 ? i - nx * ny : -1, z + 1 < nz ? i + nx * ny : -1};
  for (int m = 0; m < 6; ++m) {
    if (nb[m] < 0) continue;
    s[0] += v[3 * nb[m]]; s[1] += v[3 * nb[m] + 1]; s[2] += v[3 * nb[m] + 2];
    ++cnt;
  }
  if (cnt == 0) return;
  __global const float* S = G + 6 * i;
  const real a = (real)alpha * cnt;
  const real m00 = S[0] + a, m01 = S[1], m02 = S[2], m11 = S[3] + a, m12 = S[4], m22 = S[5] + a;
  const real dx = vd[3 * i], dy = vd[3 * i + 1], dz = vd[3 * i + 2];
  const real r0 = S[0] * dx + S[1] * dy + S[2] * dz + (real)alpha * s[0];
  const real r1 = S[1] * dx + S[3] * dy + S[4] * dz + (real)alpha * s[1];
  const real r2 = S[2] * dx + S[4] * dy + S[5] * dz + (real)alpha * s[2];
  // Symmetric positive definite (G >= 0 plus a > 0): the adjugate solve is safe.
  const real c00 = m11 * m22 - m12 * m12, c01 = m02 * m12 - m01 * m22, c02 = m01 * m12 - m02 * m11;
  const real c11 = m00 * m22 - m02 * m02, c12 = m01 * m02 - m00 * m12, c22 = m00 * m11 - m01 * m01;
  const real det = m00 * c00 + m01 * c01 + m02 * c02;
  if (!(det > 0)) return;
  const real u0 = (c00 * r0 + c01 * r1 + c02 * r2) / det;
  const real u1 = (c01 * r0 + c11 * r1 + c12 * r2) / det;
  const real u2 = (c02 * r0 + c12 * r1 + c22 * r2) / det;
  const real w = omega;
  v[3 * i] = (float)clamp(v[3 * i] + w * (u0 - v[3 * i]), (real)-limx, (real)limx);
  v[3 * i + 1] = (float)clamp(v[3 * i + 1] + w * (u1 - v[3 * i + 1]), (real)-limy, (real)limy);
  v[3 * i + 2] = (float)clamp(v[3 * i + 2] + w * (u2 - v[3 * i + 2]), (real)-limz, (real)limz);
}
