// Pyramidal iterative 3D Lucas-Kanade, dense form (paper §5.3).
// Twin of processing/flow/LucasKanade3DReference.cpp: the same steps, in
// float (the tensor solve in double where the device has cl_khr_fp64).
// Every kernel works on one voxel per work item (solve_tensor on four); sums
// run in a fixed order, so results are bit-identical between runs.

#ifdef cl_khr_fp64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
typedef double4 realv;  // four voxels' values (solve_tensor)
typedef long4 maskv;
#define convert_realv convert_double4
#else
typedef float real;
typedef float4 realv;
typedef int4 maskv;
#define convert_realv convert_float4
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

// The eight corners of a trilinear sample at a continuous index, clamped to
// the grid, and their weights, corners in the order x fastest.
inline void trilinear_corners(float px, float py, float pz, int nx, int ny, int nz, int* corner, float* w) {
  px = clamp(px, 0.0f, (float)(nx - 1));
  py = clamp(py, 0.0f, (float)(ny - 1));
  pz = clamp(pz, 0.0f, (float)(nz - 1));
  const int x0 = min((int)floor(px), nx - 1), y0 = min((int)floor(py), ny - 1), z0 = min((int)floor(pz), nz - 1);
  const float tx = px - x0, ty = py - y0, tz = pz - z0;
  const int x1 = min(x0 + 1, nx - 1), y1 = min(y0 + 1, ny - 1), z1 = min(z0 + 1, nz - 1);
  corner[0] = idx3(x0, y0, z0, nx, ny); corner[1] = idx3(x1, y0, z0, nx, ny);
  corner[2] = idx3(x0, y1, z0, nx, ny); corner[3] = idx3(x1, y1, z0, nx, ny);
  corner[4] = idx3(x0, y0, z1, nx, ny); corner[5] = idx3(x1, y0, z1, nx, ny);
  corner[6] = idx3(x0, y1, z1, nx, ny); corner[7] = idx3(x1, y1, z1, nx, ny);
  w[0] = (1 - tx) * (1 - ty) * (1 - tz); w[1] = tx * (1 - ty) * (1 - tz);
  w[2] = (1 - tx) * ty * (1 - tz); w[3] = tx * ty * (1 - tz);
  w[4] = (1 - tx) * (1 - ty) * tz; w[5] = tx * (1 - ty) * tz;
  w[6] = (1 - tx) * ty * tz; w[7] = tx * ty * tz;
}

// Trilinear sample of component c of `comps` per voxel.
inline float sample_at(__global const float* f, int comps, int c, float px, float py, float pz, int nx, int ny, int nz) {
  int corner[8];
  float w[8];
  trilinear_corners(px, py, pz, nx, ny, nz, corner, w);
  float acc = 0.0f;
  for (int k = 0; k < 8; ++k) acc += w[k] * f[corner[k] * comps + c];
  return acc;
}

// The same for four values per voxel stored together (one load per corner).
inline float4 sample_at4(__global const float4* f, float px, float py, float pz, int nx, int ny, int nz) {
  int corner[8];
  float w[8];
  trilinear_corners(px, py, pz, nx, ny, nz, corner, w);
  float4 acc = (float4)(0.0f);
  for (int k = 0; k < 8; ++k) acc += w[k] * f[corner[k]];
  return acc;
}

// Flow is in mm: carried to the finer grid by interpolation, not scaled;
// the three components with one set of corners (the same sums as sample_at).
__kernel void upsample_flow(__global const float* coarse, __global float* fine, int cnx, int cny, int cnz, int fnx, int fny, int fnz, int hx, int hy, int hz) {
  const int i = get_global_id(0);
  if (i >= fnx * fny * fnz) return;
  const int x = i % fnx, y = (i / fnx) % fny, z = i / (fnx * fny);
  int corner[8];
  float w[8];
  trilinear_corners(hx ? 0.5f * x : (float)x, hy ? 0.5f * y : (float)y, hz ? 0.5f * z : (float)z, cnx, cny, cnz, corner, w);
  float a0 = 0.0f, a1 = 0.0f, a2 = 0.0f;
  for (int k = 0; k < 8; ++k) {
    a0 += w[k] * coarse[3 * corner[k]];
    a1 += w[k] * coarse[3 * corner[k] + 1];
    a2 += w[k] * coarse[3 * corner[k] + 2];
  }
  fine[3 * i] = a0; fine[3 * i + 1] = a1; fine[3 * i + 2] = a2;
}

// Central differences in mm at voxel (x, y, z); one-sided at borders; 0
// across an axis of size 1, and along z when hz is 0 (a level that solves
// in-plane).
inline float3 central_gradient(__global const float* I, int x, int y, int z, int nx, int ny, int nz, float hx, float hy, float hz) {
  float gx = 0.0f, gy = 0.0f, gz = 0.0f;
  if (nx > 1) { int a = max(x - 1, 0), b = min(x + 1, nx - 1); gx = (I[idx3(b, y, z, nx, ny)] - I[idx3(a, y, z, nx, ny)]) / ((b - a) * hx); }
  if (ny > 1) { int a = max(y - 1, 0), b = min(y + 1, ny - 1); gy = (I[idx3(x, b, z, nx, ny)] - I[idx3(x, a, z, nx, ny)]) / ((b - a) * hy); }
  if (nz > 1 && hz > 0.0f) { int a = max(z - 1, 0), b = min(z + 1, nz - 1); gz = (I[idx3(x, y, b, nx, ny)] - I[idx3(x, y, a, nx, ny)]) / ((b - a) * hz); }
  return (float3)(gx, gy, gz);
}

// The gradient and the six structure tensor products.
__kernel void gradient_products(__global const float* I, __global float* g, __global float* prod, int nx, int ny, int nz, float hx, float hy, float hz) {
  const int i = get_global_id(0);
  if (i >= nx * ny * nz) return;
  const int x = i % nx, y = (i / nx) % ny, z = i / (nx * ny);
  const float3 d = central_gradient(I, x, y, z, nx, ny, nz, hx, hy, hz);
  const float gx = d.x, gy = d.y, gz = d.z;
  g[3 * i] = gx; g[3 * i + 1] = gy; g[3 * i + 2] = gz;
  prod[6 * i] = gx * gx; prod[6 * i + 1] = gx * gy; prod[6 * i + 2] = gx * gz;
  prod[6 * i + 3] = gy * gy; prod[6 * i + 4] = gy * gz; prod[6 * i + 5] = gz * gz;
}

// J and its gradient side by side, for symmetric_products to sample all
// four at once.
__kernel void gradient_packed(__global const float* J, __global float4* out, int nx, int ny, int nz, float hx, float hy, float hz) {
  const int i = get_global_id(0);
  if (i >= nx * ny * nz) return;
  const int x = i % nx, y = (i / nx) % ny, z = i / (nx * ny);
  const float3 d = central_gradient(J, x, y, z, nx, ny, nz, hx, hy, hz);
  out[i] = (float4)(J[i], d.x, d.y, d.z);
}

// Window sum along one axis, neighbours outside the grid left out, as a
// running sum: one work item per grid line, O(1) per voxel whatever the
// window (accumulated in double where the device has it, so that adding and
// removing along a line leaves no drift). One kernel per (axis, components)
// so that the loops have constant bounds. Work items: the number of lines,
// ny*nz (x), nx*nz (y) or nx*ny (z).
#define BOX_KERNEL(NAME, AXIS, COMPS)                                                                  \
  __kernel void NAME(__global const float* in, __global float* out, int nx, int ny, int nz, int r) {  \
    const int k = get_global_id(0);                                                                  \
    int base, stride, n;                                                                             \
    if (AXIS == 0) { if (k >= ny * nz) return; base = k * nx; stride = 1; n = nx; }                  \
    else if (AXIS == 1) { if (k >= nx * nz) return; base = (k / nx) * nx * ny + k % nx; stride = nx; n = ny; } \
    else { if (k >= nx * ny) return; base = k; stride = nx * ny; n = nz; }                           \
    real acc[COMPS];                                                                                 \
    for (int c = 0; c < COMPS; ++c) acc[c] = 0;                                                      \
    for (int q = 0; q <= min(r, n - 1); ++q)                                                         \
      for (int c = 0; c < COMPS; ++c) acc[c] += in[(base + q * stride) * COMPS + c];                 \
    for (int p = 0; p < n; ++p) {                                                                    \
      for (int c = 0; c < COMPS; ++c) out[(base + p * stride) * COMPS + c] = (float)acc[c];          \
      if (p + r + 1 < n)                                                                             \
        for (int c = 0; c < COMPS; ++c) acc[c] += in[(base + (p + r + 1) * stride) * COMPS + c];     \
      if (p - r >= 0)                                                                                \
        for (int c = 0; c < COMPS; ++c) acc[c] -= in[(base + (p - r) * stride) * COMPS + c];         \
    }                                                                                                \
  }
BOX_KERNEL(box_x3, 0, 3) BOX_KERNEL(box_y3, 1, 3) BOX_KERNEL(box_z3, 2, 3)
BOX_KERNEL(box_x6, 0, 6) BOX_KERNEL(box_y6, 1, 6) BOX_KERNEL(box_z6, 2, 6)

// G+ in closed form, as processing/flow/SymmetricEigen3.h (see there).
// Four voxels per work item in vector types, with no branch on the data
// (every case is computed and the right one selected) and no library call
// (acos and cos as polynomials): CPU runtimes such as PoCL run a kernel
// one work item at a time, so its SIMD lanes come from here.
// Taylor series, truncated where the error is below 1e-13: asin on
// [0, 1/2] to x^37, cos on [0, pi/3] to x^16. The tensor comes in float
// (1e-7), so they lose nothing the input had.
inline realv asin_half(realv x) {
  const realv t = x * x;
  realv a = (real)0.0035692053938259347;
  a = a * t + (real)0.003880964558837669; a = a * t + (real)0.004240907093679363; a = a * t + (real)0.004660143486915096;
  a = a * t + (real)0.005153309682319905; a = a * t + (real)0.005740037670841924; a = a * t + (real)0.006447210311889649;
  a = a * t + (real)0.0073125258735988454; a = a * t + (real)0.008390335809616815; a = a * t + (real)0.009761609529194078;
  a = a * t + (real)0.011551800896139705; a = a * t + (real)0.01396484375; a = a * t + (real)0.017352764423076924;
  a = a * t + (real)0.022372159090909092; a = a * t + (real)0.030381944444444444; a = a * t + (real)0.044642857142857144;
  a = a * t + (real)0.075; a = a * t + (real)0.16666666666666666; a = a * t + (real)1;
  return a * x;
}
inline realv acos_poly(realv r) {  // r in [-1, 1]
  const real h = (real)1.5707963267948966;
  const realv a = fabs(r);
  const maskv big = a > (real)0.5;  // asin(a) = pi/2 - 2 asin(sqrt((1 - a) / 2))
  const realv s = asin_half(select(a, sqrt(((real)1 - a) * (real)0.5), big));
  const realv asinA = select(s, h - 2 * s, big);
  return select(h + asinA, h - asinA, r >= (real)0);
}
inline realv cos_poly(realv x) {  // x in [0, pi/3]
  const realv t = x * x;
  realv c = (real)(1.0 / 20922789888000.0);
  c = c * t - (real)(1.0 / 87178291200.0); c = c * t + (real)(1.0 / 479001600.0); c = c * t - (real)(1.0 / 3628800.0);
  c = c * t + (real)(1.0 / 40320.0); c = c * t - (real)(1.0 / 720.0); c = c * t + (real)(1.0 / 24.0); c = c * t - (real)0.5;
  return c * t + (real)1;
}

// A unit eigenvector of g for eigenvalue lambda: the first longest cross
// product of two rows of g - lambda 1 (as the reference); ok = 0 when all
// three vanish.
inline void eigenvector3(const realv* g, realv lambda, realv* e, maskv* ok) {
  const realv a0 = g[0] - lambda, a3 = g[3] - lambda, a5 = g[5] - lambda;
  const realv r0[3] = {a0, g[1], g[2]}, r1[3] = {g[1], a3, g[4]}, r2[3] = {g[2], g[4], a5};
  const realv c0[3] = {r0[1] * r1[2] - r0[2] * r1[1], r0[2] * r1[0] - r0[0] * r1[2], r0[0] * r1[1] - r0[1] * r1[0]};
  const realv c1[3] = {r0[1] * r2[2] - r0[2] * r2[1], r0[2] * r2[0] - r0[0] * r2[2], r0[0] * r2[1] - r0[1] * r2[0]};
  const realv c2[3] = {r1[1] * r2[2] - r1[2] * r2[1], r1[2] * r2[0] - r1[0] * r2[2], r1[0] * r2[1] - r1[1] * r2[0]};
  const realv n0 = c0[0] * c0[0] + c0[1] * c0[1] + c0[2] * c0[2];
  const realv n1 = c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2];
  const realv n2 = c2[0] * c2[0] + c2[1] * c2[1] + c2[2] * c2[2];
  const maskv p1 = n1 > n0;
  const realv b01 = select(n0, n1, p1);
  const maskv p2 = n2 > b01;
  const realv best = select(b01, n2, p2);
  *ok = best > (real)0;
  const realv s = select((realv)0, (real)1 / sqrt(select((realv)1, best, *ok)), *ok);
  for (int k = 0; k < 3; ++k) e[k] = select(select(c0[k], c1[k], p1), c2[k], p2) * s;
}

inline void inverse3(const realv* A, realv* out, maskv* ok) {
  const realv c00 = A[3] * A[5] - A[4] * A[4], c01 = A[2] * A[4] - A[1] * A[5], c02 = A[1] * A[4] - A[2] * A[3];
  const realv c11 = A[0] * A[5] - A[2] * A[2], c12 = A[1] * A[2] - A[0] * A[4], c22 = A[0] * A[3] - A[1] * A[1];
  const realv det = A[0] * c00 + A[1] * c01 + A[2] * c02;
  *ok = det > (real)0;
  const realv d = select((realv)0, (real)1 / select((realv)1, det, *ok), *ok);
  out[0] = c00 * d; out[1] = c01 * d; out[2] = c02 * d; out[3] = c11 * d; out[4] = c12 * d; out[5] = c22 * d;
}

// Work items: ceil(n / 4). full = 0: conf and none are not written (only
// the finest level's last tensor needs them).
// Without `full`, voxels already converged are left alone: their inverse is
// read by no one until the full solve.
__kernel void solve_tensor(__global const float* G, __global float* Ginv, __global float* conf, __global int* none, int n, float tauAbs, float ratio, int aperture,
                           int full, __global const uchar* converged) {
  const int i0 = 4 * get_global_id(0);
  if (i0 >= n) return;
  const int lane[4] = {i0, min(i0 + 1, n - 1), min(i0 + 2, n - 1), min(i0 + 3, n - 1)};
  if (!full && converged[lane[0]] && converged[lane[1]] && converged[lane[2]] && converged[lane[3]]) return;
  realv g[6];
  for (int c = 0; c < 6; ++c) g[c] = convert_realv((float4)(G[6 * lane[0] + c], G[6 * lane[1] + c], G[6 * lane[2] + c], G[6 * lane[3] + c]));
  const realv trace = g[0] + g[3] + g[5];
  if (!any(trace > (real)tauAbs)) {
    // Four voxels of empty space (most of a study): nothing solvable, the
    // values the full solve gives there.
    for (int j = 0; j < 4 && i0 + j < n; ++j) {
      for (int c = 0; c < 6; ++c) Ginv[6 * (i0 + j) + c] = 0.0f;
      if (full) conf[i0 + j] = 0.0f, none[i0 + j] = 1;
    }
    return;
  }
  // Eigenvalues, descending (trigonometric method).
  const realv p1 = g[1] * g[1] + g[2] * g[2] + g[4] * g[4];
  const realv q = trace / (real)3;
  const realv b0 = g[0] - q, b1 = g[3] - q, b2 = g[5] - q;
  const realv p2 = b0 * b0 + b1 * b1 + b2 * b2 + 2 * p1;
  const maskv spread = p2 > (real)0;
  const realv p = select((realv)1, sqrt(p2 / (real)6), spread);
  const realv det = b0 * (b1 * b2 - g[4] * g[4]) - g[1] * (g[1] * b2 - g[4] * g[2]) + g[2] * (g[1] * g[4] - b1 * g[2]);
  const realv r = fmin((realv)1, fmax((realv)-1, det / (2 * p * p * p)));
  const realv phi = acos_poly(r) / (real)3;  // in [0, pi/3]; cos(phi + 2 pi / 3) = -cos(pi / 3 - phi)
  const realv l0 = select(q, q + 2 * p * cos_poly(phi), spread);
  const realv l2 = select(q, q - 2 * p * cos_poly((real)1.0471975511965976 - phi), spread);
  const realv l1 = select(q, 3 * q - l0 - l2, spread);
  const realv tau = fmax((realv)tauAbs, (real)ratio * l0);
  // No eigenvalue exceeds the trace: below the floor nothing is solvable
  // (most of a study is empty space).
  maskv solved = -((l0 > tau) + (l1 > tau) + (l2 > tau));
  solved = select((maskv)0, solved, trace > (real)tauAbs);
  if (!aperture) solved = select((maskv)0, solved, solved == 3);
  // Three solved: G^-1. Two: (G + (l0 - l2) e e^T)^-1 - e e^T / l0, e the
  // unsolved direction. One: e e^T / l0, e the solved one.
  const maskv s3 = solved == 3, s2 = solved == 2, s1 = solved == 1;
  realv e[3], inv3[6], inv2[6], M[6];
  maskv okE, ok3, ok2;
  eigenvector3(g, select(l0, l2, s2), e, &okE);
  inverse3(g, inv3, &ok3);
  const realv k = l0 - l2;
  M[0] = g[0] + k * e[0] * e[0]; M[1] = g[1] + k * e[0] * e[1]; M[2] = g[2] + k * e[0] * e[2];
  M[3] = g[3] + k * e[1] * e[1]; M[4] = g[4] + k * e[1] * e[2]; M[5] = g[5] + k * e[2] * e[2];
  inverse3(M, inv2, &ok2);
  const maskv ok = (s3 & ok3) | (s2 & okE & ok2) | (s1 & okE);
  const realv il0 = select((realv)0, (real)1 / select((realv)1, l0, ok), ok);
  const realv ee[6] = {e[0] * e[0] * il0, e[0] * e[1] * il0, e[0] * e[2] * il0, e[1] * e[1] * il0, e[1] * e[2] * il0, e[2] * e[2] * il0};
  solved = select((maskv)0, solved, ok);
  real out[4];
  for (int c = 0; c < 6; ++c) {
    const realv v = select((realv)0, select(select(ee[c], inv2[c] - ee[c], s2), inv3[c], s3), ok);
    vstore4(v, 0, out);
    for (int j = 0; j < 4; ++j)
      if (i0 + j < n) Ginv[6 * (i0 + j) + c] = (float)out[j];
  }
  if (!full) return;
  const realv smallest = select(select(l0, l1, s2), l2, s3);
  const realv cv = select((realv)0, (convert_realv(solved) / (real)3) * smallest / (smallest + tau), solved > 0);
  real count[4];
  vstore4(cv, 0, out);
  vstore4(convert_realv(solved), 0, count);
  for (int j = 0; j < 4; ++j)
    if (i0 + j < n) {
      conf[i0 + j] = (float)out[j];
      none[i0 + j] = count[j] > 0 ? 0 : 1;
    }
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

// The symmetric form of the two kernels above: the gradient is the mean of
// grad I(q) and grad J(q + v(q)), so the window tensor is rebuilt each
// iteration: writes its six products and the mismatch terms.
// Jg: J and grad J (gradient_packed).
__kernel void symmetric_products(__global const float* I, __global const float4* Jg, __global const float* gI,
                                 __global const float* v, __global float* prod, __global float* mis, int nx, int ny, int nz,
                                 float hx, float hy, float hz) {
  const int i = get_global_id(0);
  if (i >= nx * ny * nz) return;
  const int x = i % nx, y = (i / nx) % ny, z = i / (nx * ny);
  const float px = x + v[3 * i] / hx, py = y + v[3 * i + 1] / hy, pz = z + v[3 * i + 2] / hz;
  const float4 w = sample_at4(Jg, px, py, pz, nx, ny, nz);
  const float wj = w.x;
  const float gx = 0.5f * (gI[3 * i] + w.y);
  const float gy = 0.5f * (gI[3 * i + 1] + w.z);
  const float gz = 0.5f * (gI[3 * i + 2] + w.w);
  const float d = I[i] - wj + gx * v[3 * i] + gy * v[3 * i + 1] + gz * v[3 * i + 2];
  prod[6 * i] = gx * gx; prod[6 * i + 1] = gx * gy; prod[6 * i + 2] = gx * gz;
  prod[6 * i + 3] = gy * gy; prod[6 * i + 4] = gy * gz; prod[6 * i + 5] = gz * gz;
  mis[3 * i] = d * gx; mis[3 * i + 1] = d * gy; mis[3 * i + 2] = d * gz;
}

// v += G+ (b - G v) for voxels still moving (directions G cannot see keep
// their value); `moving` is set to 1 when any voxel moved by epsilon or
// more (every writer stores the same value).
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
  else *moving = 1;
}

// The static test (processing/flow/LucasKanade3D.h), finest level: the
// squared frame difference per voxel (window sums by box_x3..), then the
// flow is kept where the window's sum exceeds what noise reaches.
__kernel void static_residuals(__global const float* I, __global const float* J, __global float* res, int n) {
  const int i = get_global_id(0);
  if (i >= n) return;
  const float r0 = I[i] - J[i];
  res[3 * i] = r0 * r0;
  res[3 * i + 1] = res[3 * i + 2] = 0.0f;
}

__kernel void static_select(__global const float* E, __global float* v, int n, float threshold) {
  const int i = get_global_id(0);
  if (i >= n) return;
  if (!(E[3 * i] > threshold)) v[3 * i] = v[3 * i + 1] = v[3 * i + 2] = 0.0f;
}

// The finished field's separable median (medianFilter; medianFilterReference
// is its twin): per component the 5-tap median along x, then along y of
// that. Windows are clipped to the image; entries outside are padded, the
// lower half of them with -inf and the rest with +inf, so the middle of the
// five is the middle of the entries inside (the upper of two for an even
// count). The x pass reads each neighbour as the host will copy it out: 0
// where unsolved or not finite. Compares and selects, with no library call
// (PoCL runs a work item that calls one, fmin included, on one SIMD lane);
// only the loads of the border taps are guarded.
inline float median5(float a0, float a1, float a2, float a3, float a4) {
  float a[5] = {a0, a1, a2, a3, a4};
#pragma unroll
  for (int round = 0; round < 5; ++round)  // odd-even transposition: sorted after 5 rounds
#pragma unroll
    for (int j = round & 1; j + 1 < 5; j += 2) {
      const float p = a[j], q = a[j + 1];
      const int swap = q < p;
      a[j] = swap ? q : p;
      a[j + 1] = swap ? p : q;
    }
  return a[2];
}

// The five taps along one axis at position p of n, padded as above: the
// outside slots in the order -2, -1, +1, +2, the first lowPads of them -inf.
#define MEDIAN_TAPS(READ, p, n)                                                        \
  const int lo = (p) < 2 ? (p) : 2, hi = (n) - 1 - (p) < 2 ? (n) - 1 - (p) : 2;     \
  const int lowPads = (4 - lo - hi) / 2;                                              \
  const float t0 = lo >= 2 ? READ(-2) : 0 < lowPads ? -INFINITY : INFINITY;           \
  const float t1 = lo >= 1 ? READ(-1) : 1 < lowPads ? -INFINITY : INFINITY;           \
  const float t2 = READ(0);                                                           \
  const float t3 = hi >= 1 ? READ(1) : 2 - lo < lowPads ? -INFINITY : INFINITY;       \
  const float t4 = hi >= 2 ? READ(2) : 2 - lo + (hi < 1) < lowPads ? -INFINITY : INFINITY;

inline float copied_component(__global const float* v, __global const int* none, int j, int c) {
  const float x = v[3 * j + c];
  return none[j] || !((x - x) == 0.0f) ? 0.0f : x;  // inf - inf and NaN are NaN
}

__kernel void median_x(__global const float* v, __global const int* none, __global float* tmp, int nx, int n) {
  const int i = get_global_id(0);
  if (i >= n) return;
  const int x = i % nx;
  for (int c = 0; c < 3; ++c) {
#define READ_X(d) copied_component(v, none, i + (d), c)
    MEDIAN_TAPS(READ_X, x, nx)
#undef READ_X
    tmp[3 * i + c] = median5(t0, t1, t2, t3, t4);
  }
}

__kernel void median_y(__global const float* tmp, __global const float* v, __global const float* conf, __global float* out, int nx, int ny, int n) {
  const int i = get_global_id(0);
  if (i >= n) return;
  const int y = (i / nx) % ny;
  const int keep = !(conf[i] > 0.0f);
  for (int c = 0; c < 3; ++c) {
#define READ_Y(d) tmp[3 * (i + (d) * nx) + c]
    MEDIAN_TAPS(READ_Y, y, ny)
#undef READ_Y
    out[3 * i + c] = keep ? v[3 * i + c] : median5(t0, t1, t2, t3, t4);
  }
}

// Finest level only: v <- G+ G v, the part of the flow the data can see.
// Directions a coarser level guessed but this level cannot observe (z across
// thick slices, along an edge) are dropped rather than kept unchecked;
// keepZ (a level that solves in-plane): z is the coarser levels' on purpose
// and is kept.
__kernel void project_observable(__global const float* G, __global const float* Ginv, __global float* v, int n, int keepZ) {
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
  if (!keepZ) v[3 * i + 2] = M[2] * gx + M[4] * gy + M[5] * gz;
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
