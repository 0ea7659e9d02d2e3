// The Raycast stage (paper §5.1): front-to-back under-operator compositing
// of a TF design, writing the colour buffer (premultiplied RGBA) and the
// motion buffer (composited 3D motion projected to pixels per frame).
// Twin of render/raycast/RayCasterReference.cpp: the same steps in float.
// The host prepends the design (RayCasterOpenCL.cpp): USES_I/GI/MU/GMU/EV,
// tf_opacity(a_I, a_gI, a_mu, a_gmu, a_ev) and tf_colour(..., colours),
// whose lut() reads the colour map's table.
//
// P (floats): 0 invPV[16], 16 PV[16], 32 worldToIndex[12], 44 boxLo[3],
// 47 boxHi[3], 50 stepMm, 51 opacity exponent (step / unit; applied through
// the correction table), 52 early
// termination, 53 spacing[3], 56 direction[9] (row-major), 65 occupied box
// lo[3], 68 hi[3].
// Q (ints): 0 nx, 1 ny, 2 nz, 3 width, 4 height, 5..7 blocks per axis,
// 8 pre-classified, 9 shading, 10 skipping, 11 has motion, 12 has labels,
// 13 heart label, 14 curve points, 15 colour map points, 16..18 block size,
// 19 any block occupied; for the interpreter: 20 attributes read (bits I,
// gI, mu, gmu, ev), 21 / 22 opacity / colour program lengths, 23 the colour
// program is RGB-valued; 24 the row stride of the work-groups' blocks,
// 25 tiles per block side (see raycast); 26 tiles per row of tileRange
// (kTileSide pixels a side). classify reads 0..2, 14, 15 and 20..23.

inline float unit_clamp(float v) { return fmin(fmax(v, 0.0f), 1.0f); }  // NaN -> 0

inline float curve_at(__global const float* cv, int n, float x) {
  x = unit_clamp(x);
  if (x <= cv[0]) return cv[1];
  for (int i = 1; i < n; ++i)
    if (x <= cv[2 * i]) {
      const float x0 = cv[2 * i - 2], a0 = cv[2 * i - 1], x1 = cv[2 * i], a1 = cv[2 * i + 1];
      return a0 + (x - x0) / (x1 - x0) * (a1 - a0);
    }
  return cv[2 * n - 1];
}

// The opacity correction for the step, 1 - (1 - a)^(step / unit), from a
// table of kCorrection + 1 values over a in [0, 1] (linear between them; the
// first entry is 0, so a zero opacity stays exactly zero, as the block table
// assumes).
#define kCorrection 4096  // RaySetup.h kCorrectionTable
inline float corrected_opacity(__global const float* tab, float a) {
  const float u = fmin(a, 1.0f) * kCorrection;
  const int i = min((int)u, kCorrection - 1);
  const float t = u - i;
  return tab[i] + t * (tab[i + 1] - tab[i]);
}

// The colour map from a table of kColours + 1 RGB(A) entries over [0, 1].
#define kColours 1024  // RaySetup.h kColourTable
inline float3 cmap_table(__global const float4* tab, float x) {
  const float u = unit_clamp(x) * kColours;
  const int i = min((int)u, kColours - 1);
  const float t = u - i;
  const float4 a = tab[i], b = tab[i + 1];
  return (a + t * (b - a)).xyz;
}

// The interpreter: a design's expression as a postfix program (float2:
// opcode, constant; tf::Expression::toProgram), for designs whose kernel is
// not built yet. The same operations in the same order as the generated
// code. Opcodes: 0 number, 1 I, 2 gI, 3 mu, 4 gmu, 5 ev, 6 neg, 7 +, 8 -,
// 9 *, 10 /, 11 min, 12 max, 13 clamp, 14 pow, 15 lut.
// One interpreter, written once for a scalar stack (opacity, scalar
// colours) and for an RGB one (colour programs: scalars are carried as
// (v, v, v), lut gives the map's RGB; a scalar program has no lut).
#define DEFINE_INTERPRETER(NAME, T, LUT)                                                                                      \
  inline T NAME(__global const float2* prog, int n, float a_I, float a_gI, float a_mu, float a_gmu, float a_ev,               \
                __global const float4* colours) {                                                                             \
    T st[16];                                                                                                                  \
    int sp = 0;                                                                                                                \
    for (int k = 0; k < n; ++k) {                                                                                              \
      const float2 ins = prog[k];                                                                                              \
      const int op = (int)ins.x;                                                                                               \
      if (op <= 5) {                                                                                                           \
        st[sp++] = (T)(op == 0 ? ins.y : op == 1 ? a_I : op == 2 ? a_gI : op == 3 ? a_mu : op == 4 ? a_gmu : a_ev);           \
      } else if (op == 6) {                                                                                                    \
        st[sp - 1] = -st[sp - 1];                                                                                              \
      } else if (op == 13) {                                                                                                   \
        sp -= 2;                                                                                                               \
        st[sp - 1] = fmin(fmax(st[sp - 1], st[sp]), st[sp + 1]);                                                               \
      } else if (op == 15) {                                                                                                   \
        st[sp - 1] = LUT(st[sp - 1]);                                                                                          \
      } else {                                                                                                                 \
        --sp;                                                                                                                  \
        const T a = st[sp - 1], b = st[sp];                                                                                    \
        st[sp - 1] = op == 7 ? a + b : op == 8 ? a - b : op == 9 ? a * b : op == 10 ? a / b : op == 11 ? fmin(a, b) : op == 12 ? fmax(a, b) : pow(a, b); \
      }                                                                                                                        \
    }                                                                                                                          \
    return st[0];                                                                                                              \
  }
#define SCALAR_LUT(v) clamp((v), 0.0f, 1.0f)
#define COLOUR_LUT(v) cmap_table(colours, clamp((v).x, 0.0f, 1.0f))
DEFINE_INTERPRETER(run_scalar, float, SCALAR_LUT)
DEFINE_INTERPRETER(run_colour, float3, COLOUR_LUT)

inline float3 program_colour(__global const float2* prog, int n, int isColour, float a_I, float a_gI, float a_mu, float a_gmu, float a_ev,
                             __global const float4* colours) {
  if (isColour) return clamp(run_colour(prog, n, a_I, a_gI, a_mu, a_gmu, a_ev, colours), 0.0f, 1.0f);
  return cmap_table(colours, clamp(run_scalar(prog, n, a_I, a_gI, a_mu, a_gmu, a_ev, colours), 0.0f, 1.0f));
}

@DESIGN@

// The 8 corners and weights of a trilinear sample, set up once per sample
// point and gathered from every volume read there.
typedef struct { int i[8]; float w[8]; } Corners;

__attribute__((always_inline)) inline Corners corners_at(int nx, int ny, int nz, float3 p) {
  Corners c;
  // fmin / fmax and a cast rather than clamp and floor: PoCL inlines the
  // former, while the latter are calls into its library at every sample.
  // The cast of a non-negative value is its floor.
  const float qx = fmin(fmax(p.x, 0.0f), (float)(nx - 1)), qy = fmin(fmax(p.y, 0.0f), (float)(ny - 1)), qz = fmin(fmax(p.z, 0.0f), (float)(nz - 1));
  const int x0 = min((int)qx, nx - 1), y0 = min((int)qy, ny - 1), z0 = min((int)qz, nz - 1);
  const float tx = qx - x0, ty = qy - y0, tz = qz - z0;
  const int x1 = min(x0 + 1, nx - 1), y1 = min(y0 + 1, ny - 1), z1 = min(z0 + 1, nz - 1);
  const int r00 = (z0 * ny + y0) * nx, r01 = (z0 * ny + y1) * nx, r10 = (z1 * ny + y0) * nx, r11 = (z1 * ny + y1) * nx;
  c.i[0] = r00 + x0; c.i[1] = r00 + x1; c.i[2] = r01 + x0; c.i[3] = r01 + x1;
  c.i[4] = r10 + x0; c.i[5] = r10 + x1; c.i[6] = r11 + x0; c.i[7] = r11 + x1;
  const float ux = 1.0f - tx, uy = 1.0f - ty, uz = 1.0f - tz;
  c.w[0] = ux * uy * uz; c.w[1] = tx * uy * uz; c.w[2] = ux * ty * uz; c.w[3] = tx * ty * uz;
  c.w[4] = ux * uy * tz; c.w[5] = tx * uy * tz; c.w[6] = ux * ty * tz; c.w[7] = tx * ty * tz;
  return c;
}

// Summed pairwise, so that the eight loads and products feed three levels
// of additions instead of one chain of eight dependent ones (the loads'
// latency is most of a sample's time). A zero weight adds an exact zero
// (the volumes hold finite values), so no branch is needed to skip it.
#define GATHER_PAIRWISE(LOAD)                                                                                  \
  ((c->w[0] * LOAD(c->i[0]) + c->w[1] * LOAD(c->i[1])) + (c->w[2] * LOAD(c->i[2]) + c->w[3] * LOAD(c->i[3]))) + \
      ((c->w[4] * LOAD(c->i[4]) + c->w[5] * LOAD(c->i[5])) + (c->w[6] * LOAD(c->i[6]) + c->w[7] * LOAD(c->i[7])))

__attribute__((always_inline)) inline float gather1(__global const float* v, const Corners* c) {
#define LOAD1(i) v[i]
  return GATHER_PAIRWISE(LOAD1);
#undef LOAD1
}

// Three components per voxel (the displacement), the same corners.
__attribute__((always_inline)) inline float3 gather3(__global const float* v, const Corners* c) {
#define LOAD3(i) vload3((i), v)
  return GATHER_PAIRWISE(LOAD3);
#undef LOAD3
}

// Four components per voxel (pre-classified RGBA), the same corners.
__attribute__((always_inline)) inline float4 gather4(__global const float* v, const Corners* c) {
#define LOAD4(i) vload4((i), v)
  return GATHER_PAIRWISE(LOAD4);
#undef LOAD4
}

inline float sample1(__global const float* v, int nx, int ny, int nz, float3 p) {
  const Corners c = corners_at(nx, ny, nz, p);
  return gather1(v, &c);
}

inline float4 xform(__global const float* m, float4 p) {
  return (float4)(m[0] * p.x + m[1] * p.y + m[2] * p.z + m[3] * p.w, m[4] * p.x + m[5] * p.y + m[6] * p.z + m[7] * p.w,
                  m[8] * p.x + m[9] * p.y + m[10] * p.z + m[11] * p.w, m[12] * p.x + m[13] * p.y + m[14] * p.z + m[15] * p.w);
}

// The ray's parameter interval inside the box [lo, hi], from the ray's
// origin and the reciprocal of its direction (computed once per ray: a
// ray crosses many blocks). An axis the ray runs parallel to (inv_d
// infinite) bounds nothing when the origin lies within the box's extent
// along it, and excludes the ray otherwise.
inline int slab(float3 o, float3 inv_d, float3 lo, float3 hi, float* t0, float* t1) {
  float a = -INFINITY, b = INFINITY;
  const float oo[3] = {o.x, o.y, o.z}, id[3] = {inv_d.x, inv_d.y, inv_d.z}, ll[3] = {lo.x, lo.y, lo.z}, hh[3] = {hi.x, hi.y, hi.z};
  for (int k = 0; k < 3; ++k) {
    if (isinf(id[k])) {
      if (oo[k] < ll[k] || oo[k] > hh[k]) return 0;
      continue;
    }
    float u = (ll[k] - oo[k]) * id[k], v = (hh[k] - oo[k]) * id[k];
    if (u > v) { const float s = u; u = v; v = s; }
    a = fmax(a, u), b = fmin(b, v);
  }
  *t0 = a, *t1 = b;
  return a <= b;
}

// Pre-classification: the design per voxel, premultiplied RGBA.
__kernel void classify(__global const float* vI, __global const float* vGI, __global const float* vMu, __global const float* vGMu,
                       __global const float* curve, __global const float4* colours, __global const int* Q, __global float* out,
                       __global const float2* opacityProgram, __global const float2* colourProgram, __global const float* vEv) {
  const int i = get_global_id(0);
  if (i >= Q[0] * Q[1] * Q[2]) return;
  const float a_I = USES_I ? unit_clamp(vI[i]) : 0.0f, a_gI = USES_GI ? unit_clamp(vGI[i]) : 0.0f;
  const float a_mu = USES_MU ? unit_clamp(vMu[i]) : 0.0f, a_gmu = USES_GMU ? unit_clamp(vGMu[i]) : 0.0f;
  const float a_ev = USES_EV ? unit_clamp(vEv[i]) : 0.0f;
  const float alpha = curve_at(curve, Q[14], tf_opacity(a_I, a_gI, a_mu, a_gmu, a_ev));
  float3 c = (float3)(0.0f);
  if (alpha > 0.0f) c = tf_colour(a_I, a_gI, a_mu, a_gmu, a_ev, colours);
  out[4 * i] = c.x * alpha; out[4 * i + 1] = c.y * alpha; out[4 * i + 2] = c.z * alpha; out[4 * i + 3] = alpha;
}

#define RAY_ARGS                                                                                                              \
  __global const float *vI, __global const float *vGI, __global const float *vMu, __global const float *vGMu,               \
      __global const float *pre, __global const float *disp, __global const uchar *labels, __global const uchar *emptyRadius, \
      __global const float *curve, __global const float *correction, __global const float4 *colours, __global const float *P, \
      __global const int *Q, __global float *colour, __global float *motion, __global float *labelOpacity,                   \
      __global const float2 *opacityProgram, __global const float2 *colourProgram, __global const uchar *blockMoves,    \
      __global const float2 *tileRange, __global const float *vEv
#define RAY_PASS vI, vGI, vMu, vGMu, pre, disp, labels, emptyRadius, curve, correction, colours, P, Q, colour, motion, labelOpacity, opacityProgram, colourProgram, blockMoves, tileRange, vEv
#define kTileSide 8  // RaySetup.h

__attribute__((always_inline)) inline void cast_ray(int px, int py, RAY_ARGS) {
  const int W = Q[3], H = Q[4];
  const int pix = py * W + px;
  const int nx = Q[0], ny = Q[1], nz = Q[2];
  colour[4 * pix] = 0.0f; colour[4 * pix + 1] = 0.0f; colour[4 * pix + 2] = 0.0f; colour[4 * pix + 3] = 0.0f;
  motion[2 * pix] = 0.0f; motion[2 * pix + 1] = 0.0f;
  if (Q[12]) labelOpacity[pix] = 0.0f;
  // Where the ray can meet an occupied block (detail::tileRanges): a ray that
  // meets none ends here, before its setup.
  float2 range = (float2)(0.0f, 1.0f);
  if (Q[10]) {
    range = tileRange[(py / kTileSide) * Q[26] + px / kTileSide];
    if (!(range.x <= range.y)) return;
  }
  const float ndx = 2.0f * (px + 0.5f) / W - 1.0f, ndy = 2.0f * (py + 0.5f) / H - 1.0f;
  const float4 n4 = xform(P, (float4)(ndx, ndy, -1.0f, 1.0f)), f4 = xform(P, (float4)(ndx, ndy, 1.0f, 1.0f));
  const float3 nearW = n4.xyz / n4.w, farW = f4.xyz / f4.w;
  const float3 segW = farW - nearW;
  const float L = length(segW);
  if (!(L > 0.0f)) return;
  __global const float* M = P + 32;
  const float3 o = (float3)(M[0] * nearW.x + M[1] * nearW.y + M[2] * nearW.z + M[3], M[4] * nearW.x + M[5] * nearW.y + M[6] * nearW.z + M[7],
                            M[8] * nearW.x + M[9] * nearW.y + M[10] * nearW.z + M[11]);
  const float3 d = (float3)(M[0] * segW.x + M[1] * segW.y + M[2] * segW.z, M[4] * segW.x + M[5] * segW.y + M[6] * segW.z,
                            M[8] * segW.x + M[9] * segW.y + M[10] * segW.z);
  // 1 / d, infinite along an axis the ray does not advance on (|d| < 1e-30).
  const float3 inv_d = (float3)(fabs(d.x) < 1e-30f ? INFINITY : 1.0f / d.x, fabs(d.y) < 1e-30f ? INFINITY : 1.0f / d.y, fabs(d.z) < 1e-30f ? INFINITY : 1.0f / d.z);
  float t0, t1;
  if (!slab(o, inv_d, (float3)(P[44], P[45], P[46]), (float3)(P[47], P[48], P[49]), &t0, &t1)) return;
  t0 = fmax(t0, 0.0f), t1 = fmin(t1, 1.0f);
  if (t0 > t1) return;
  const float dt = P[50] / L, early = P[52];
  const float3 light = -segW / L;
  // The frame's switches and sizes, read once (the loop below would
  // otherwise reload them from global memory at every sample).
  const int B0 = Q[16], B1 = Q[17], B2 = Q[18], nbx = Q[5], nby = Q[6], nbz = Q[7];
  // A sample's block by shifting its voxel index: the block sizes are powers of two.
  const int shift0 = 31 - clz(B0), shift1 = 31 - clz(B1), shift2 = 31 - clz(B2);
  const int preClassified = Q[8], shading = Q[9], skipping = Q[10], hasMotion = Q[11], hasLabels = Q[12], heartLabel = Q[13], curvePoints = Q[14];
  float T = 1.0f, Wsum = 0.0f, Lab = 0.0f;
  float3 C = (float3)(0.0f), M3 = (float3)(0.0f), P3 = (float3)(0.0f);
  int steps = (int)floor((t1 - t0) / dt) + 1, first = 0;
  if (skipping) {
    // March only across the occupied box, on the same sample positions.
    float u0, u1;
    if (!Q[19] || !slab(o, inv_d, (float3)(P[65], P[66], P[67]), (float3)(P[68], P[69], P[70]), &u0, &u1)) steps = 0;
    else {
      first = max(0, (int)ceil((u0 - t0) / dt - 1e-3f));
      steps = min(steps, (int)floor((u1 - t0) / dt + 1e-3f) + 1);
      // The tile's interval, two samples wider (its ends come from the
      // camera in double; this ray from it in float).
      first = max(first, (int)ceil((range.x - t0) / dt) - 2);
      steps = min(steps, (int)floor((range.y - t0) / dt) + 3);
    }
  }
  int inBlockUntil = -1;  // samples before this index lie in a block known to be occupied
  int blockMovesHere = 1;  // that block holds some motion (detail::blockMotion); without skipping, assumed
  for (int k = first; k < steps; ++k) {
    const float t = t0 + k * dt;
    const float3 p = o + t * d;
    if (skipping && k >= inBlockUntil) {
      const int bx = min((int)clamp(p.x, 0.0f, (float)(nx - 1)) >> shift0, nbx - 1);
      const int by = min((int)clamp(p.y, 0.0f, (float)(ny - 1)) >> shift1, nby - 1);
      const int bz = min((int)clamp(p.z, 0.0f, (float)(nz - 1)) >> shift2, nbz - 1);
      const int block = (bz * nby + by) * nbx + bx, empty = emptyRadius[block];
      if (empty) {
        // Leap to where the ray leaves the empty cube around this block.
        const int e = empty - 1;
        float u0, u1;
        if (slab(o, inv_d, (float3)((bx - e) * B0, (by - e) * B1, (bz - e) * B2), (float3)((bx + e + 1) * B0, (by + e + 1) * B1, (bz + e + 1) * B2), &u0, &u1)) {
          const int next = (int)ceil((u1 - t0) / dt - 1e-3f);
          if (next > k + 1) k = next - 1;
        }
        continue;
      }
      if (hasMotion) blockMovesHere = blockMoves[block];
      float u0, u1;  // occupied: no lookups until the ray leaves this block
      if (slab(o, inv_d, (float3)(bx * B0, by * B1, bz * B2), (float3)((bx + 1) * B0, (by + 1) * B1, (bz + 1) * B2), &u0, &u1))
        inBlockUntil = (int)floor((u1 - t0) / dt);
      else
        inBlockUntil = k + 1;
    }
    float alpha;
    float3 rgb;
    const Corners cr = corners_at(nx, ny, nz, p);
    if (preClassified) {
      const float4 c4 = gather4(pre, &cr);
      alpha = c4.w;
      if (!(alpha > 0.0f)) continue;
      rgb = c4.xyz / alpha;
    } else {
      const float a_I = USES_I ? unit_clamp(gather1(vI, &cr)) : 0.0f;
      const float a_gI = USES_GI ? unit_clamp(gather1(vGI, &cr)) : 0.0f;
      const float a_mu = USES_MU ? unit_clamp(gather1(vMu, &cr)) : 0.0f;
      const float a_gmu = USES_GMU ? unit_clamp(gather1(vGMu, &cr)) : 0.0f;
      const float a_ev = USES_EV ? unit_clamp(gather1(vEv, &cr)) : 0.0f;
      alpha = curve_at(curve, curvePoints, tf_opacity(a_I, a_gI, a_mu, a_gmu, a_ev));
      if (!(alpha > 0.0f)) continue;
      rgb = tf_colour(a_I, a_gI, a_mu, a_gmu, a_ev, colours);
    }
    if (shading) {
      const float pp[3] = {p.x, p.y, p.z};
      const int nn[3] = {nx, ny, nz};
      float gi[3];
      for (int a = 0; a < 3; ++a) {
        float pa[3] = {pp[0], pp[1], pp[2]}, pb[3] = {pp[0], pp[1], pp[2]};
        pa[a] = fmin(pp[a] + 1.0f, (float)(nn[a] - 1));
        pb[a] = fmax(pp[a] - 1.0f, 0.0f);
        const float va = sample1(vI, nx, ny, nz, (float3)(pa[0], pa[1], pa[2])), vb = sample1(vI, nx, ny, nz, (float3)(pb[0], pb[1], pb[2]));
        const float span = (pa[a] - pb[a]) * P[53 + a];
        gi[a] = span > 0.0f ? (va - vb) / span : 0.0f;
      }
      __global const float* Dm = P + 56;
      const float3 gw = (float3)(Dm[0] * gi[0] + Dm[1] * gi[1] + Dm[2] * gi[2], Dm[3] * gi[0] + Dm[4] * gi[1] + Dm[5] * gi[2],
                                 Dm[6] * gi[0] + Dm[7] * gi[1] + Dm[8] * gi[2]);
      const float gl = length(gw);
      if (gl > 1e-6f) {
        const float diff = fabs(dot(gw, light) / gl);
        const float spec = pow(diff, 20.0f);
        rgb = fmin((float3)(1.0f), rgb * (0.3f + 0.7f * diff) + 0.2f * spec);
      }
    }
    const float as = corrected_opacity(correction, alpha);
    const float w = T * as;
    C += w * rgb;
    if (hasMotion && blockMovesHere) {  // elsewhere the displacement is 0: it adds nothing
      const float3 v = gather3(disp, &cr);
      M3 += w * (float3)(isfinite(v.x) ? v.x : 0.0f, isfinite(v.y) ? v.y : 0.0f, isfinite(v.z) ? v.z : 0.0f);
    }
    P3 += w * (nearW + t * segW);
    Wsum += w;
    if (hasLabels) {
      const int qx = clamp((int)rint(p.x), 0, nx - 1), qy = clamp((int)rint(p.y), 0, ny - 1), qz = clamp((int)rint(p.z), 0, nz - 1);
      if (labels[(qz * ny + qy) * nx + qx] == heartLabel) Lab += w;
    }
    T *= 1.0f - as;
    if (1.0f - T >= early) break;
  }
  colour[4 * pix] = C.x; colour[4 * pix + 1] = C.y; colour[4 * pix + 2] = C.z; colour[4 * pix + 3] = 1.0f - T;
  if (hasLabels) labelOpacity[pix] = Lab;
  if (Wsum > 1e-6f && hasMotion) {
    const float3 pm = P3 / Wsum, pn = pm + M3 / Wsum;
    const float4 ca = xform(P + 16, (float4)(pm, 1.0f)), cb = xform(P + 16, (float4)(pn, 1.0f));
    if (ca.w > 1e-12f && cb.w > 1e-12f) {
      const float mx = (cb.x / cb.w - ca.x / ca.w) * 0.5f * W, my = (cb.y / cb.w - ca.y / ca.w) * 0.5f * H;
      if (isfinite(mx) && isfinite(my)) { motion[2 * pix] = mx; motion[2 * pix + 1] = my; }
    }
  }
}

// Each work item casts one pixel of an 8 x 8 tile (neighbouring rays read
// the same voxels) in each tile of a block of Q[25] x Q[25] tiles; a
// work-group of 64 items covers the block. Blocks are handed out row by
// row, but the rows are spread over the image (block row r is the image's
// row r * Q[24] mod the number of rows, Q[24] coprime with it), so that
// any run of consecutive work-groups, which a CPU runtime deals to one
// thread at a time, costs about the same: the rays through the heart's
// middle rows are many times longer than those at the top and bottom.
__kernel void raycast(RAY_ARGS) {
  const int W = Q[3], H = Q[4], S = Q[25];
  if (W <= 0 || H <= 0 || S <= 0) return;
  const int g = get_global_id(0), group = g >> 6, blocksX = (W + 8 * S - 1) / (8 * S), blocksY = (H + 8 * S - 1) / (8 * S);
  if (group >= blocksX * blocksY) return;  // work items the runtime's group size rounded up to
  const int bx = group % blocksX, by = ((group / blocksX) * Q[24]) % blocksY;
  for (int j = 0; j < S * S; ++j) {
    const int px = (bx * S + j % S) * 8 + (g & 7), py = (by * S + j / S) * 8 + ((g >> 3) & 7);
    if (px < W && py < H) cast_ray(px, py, RAY_PASS);
  }
}
