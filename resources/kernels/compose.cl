// The Compose stage (paper §5.2, Algorithm 1): reverse motion buffer with
// Epanechnikov hole filling, and the motion chain through the queue.
// Twin of render/compose/ComposeReference.cpp. The scatter accumulates in
// 64-bit fixed point (1/256 px) with integer atomics, so the sums do not
// depend on the order work items run in: two runs give identical bytes.
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable
#ifdef cl_khr_fp64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
#else
typedef float real;
#endif

#define FIXED 256

inline long floor_div(long a, long b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

__kernel void clear_reverse(__global long* sum, __global int* count, int n) {
  const int i = get_global_id(0);
  if (i >= n) return;
  sum[2 * i] = 0; sum[2 * i + 1] = 0; count[i] = 0;
}

// v * 256 is exact in float (a power of two); both implementations round it
// half away from zero (round here, std::llround in the reference).
// Each vector counts by its pixel's opacity in 1/256 steps when `weighted`
// (count then sums the weights), else once.
__kernel void scatter_reverse(__global const float* motion, __global const float* opacity, int weighted, __global long* sum, __global int* count, int w,
                              int h, float maxVector) {
  const int i = get_global_id(0);
  if (i >= w * h) return;
  const int x = i % w, y = i / w;
  const float vx = motion[2 * i], vy = motion[2 * i + 1];
  if (!isfinite(vx) || !isfinite(vy) || fabs(vx) >= maxVector || fabs(vy) >= maxVector) return;
  int wt = 1;
  if (weighted) {
    const float a = opacity[i];
    wt = isfinite(a) ? (int)round(clamp(a, 0.0f, 1.0f) * FIXED) : 0;
    if (wt == 0) return;
  }
  const long fx = (long)round(vx * FIXED), fy = (long)round(vy * FIXED);
  const long lx = x + floor_div(fx + FIXED / 2, FIXED), ly = y + floor_div(fy + FIXED / 2, FIXED);
  if (lx < 0 || ly < 0 || lx >= w || ly >= h) return;
  const int l = (int)(ly * w + lx);
  atom_add(&sum[2 * l], -fx * wt);
  atom_add(&sum[2 * l + 1], -fy * wt);
  atomic_add(&count[l], wt);
}

__kernel void average_reverse(__global const long* sum, __global const int* count, __global float* avg, __global uchar* filled, int n) {
  const int i = get_global_id(0);
  if (i >= n) return;
  const int c = count[i];
  filled[i] = c > 0;
  avg[2 * i] = c > 0 ? (float)((real)sum[2 * i] / ((real)FIXED * c)) : 0.0f;
  avg[2 * i + 1] = c > 0 ? (float)((real)sum[2 * i + 1] / ((real)FIXED * c)) : 0.0f;
}

// Per TILE x TILE pixels: 1 when any of them is filled (fill_holes skips
// the others).
#define TILE 16
__kernel void filled_tiles(__global const uchar* filled, __global uchar* tiles, int w, int h) {
  const int t = get_global_id(0), tw = (w + TILE - 1) / TILE, th = (h + TILE - 1) / TILE;
  if (t >= tw * th) return;
  const int x0 = (t % tw) * TILE, y0 = (t / tw) * TILE;
  uchar any = 0;
  for (int y = y0; y < min(y0 + TILE, h); ++y)
    for (int x = x0; x < min(x0 + TILE, w); ++x) any |= filled[y * w + x];
  tiles[t] = any;
}

// Holes: the Epanechnikov-weighted mean of filled neighbours within radius h,
// in raster order over the window; runs of the window in tiles with nothing
// filled add nothing and are passed over (the sum and its order unchanged).
__kernel void fill_holes(__global const float* avg, __global const uchar* filled, __global const uchar* tiles, __global float* r, int w, int h,
                         float radius) {
  const int i = get_global_id(0);
  if (i >= w * h) return;
  if (filled[i]) { r[2 * i] = avg[2 * i]; r[2 * i + 1] = avg[2 * i + 1]; return; }
  const int x = i % w, y = i / w, R = (int)floor(radius), tw = (w + TILE - 1) / TILE;
  real ks = 0, sx = 0, sy = 0;
  const real hh = (real)radius * radius;
  const int qx0 = max(x - R, 0), qx1 = min(x + R, w - 1);
  for (int qy = max(y - R, 0); qy <= min(y + R, h - 1); ++qy) {
    const int dy = qy - y;
    __global const uchar* trow = tiles + (qy / TILE) * tw;
    for (int qx = qx0; qx <= qx1;) {
      const int tileEnd = min((qx / TILE + 1) * TILE - 1, qx1);
      if (!trow[qx / TILE]) { qx = tileEnd + 1; continue; }
      for (; qx <= tileEnd; ++qx) {
        const int q = qy * w + qx;
        if (!filled[q]) continue;
        const int dx = qx - x;
        const real u2 = (real)(dx * dx + dy * dy) / hh;
        if (u2 >= 1) continue;
        const real k = (real)0.75 * (1 - u2);
        ks += k; sx += k * avg[2 * q]; sy += k * avg[2 * q + 1];
      }
    }
  }
  r[2 * i] = ks > 0 ? (float)(sx / ks) : 0.0f;
  r[2 * i + 1] = ks > 0 ? (float)(sy / ks) : 0.0f;
}

inline void bilinear(__global const float* buf, int comps, int w, int h, float x, float y, float* out) {
  x = clamp(x, 0.0f, (float)(w - 1)); y = clamp(y, 0.0f, (float)(h - 1));
  const int x0 = min((int)floor(x), w - 1), y0 = min((int)floor(y), h - 1);
  const int x1 = min(x0 + 1, w - 1), y1 = min(y0 + 1, h - 1);
  const float tx = x - x0, ty = y - y0;
  for (int c = 0; c < comps; ++c) {
    const float a = buf[(y0 * w + x0) * comps + c], b = buf[(y0 * w + x1) * comps + c];
    const float d = buf[(y1 * w + x0) * comps + c], e = buf[(y1 * w + x1) * comps + c];
    out[c] = (1.0f - ty) * ((1.0f - tx) * a + tx * b) + ty * ((1.0f - tx) * d + tx * e);
  }
}

// Algorithm 1: colours (k frames x N x 4, newest first), reverse (k x N x 2;
// reverse[i] in frame i-1's pixels), weights (k, sum 1). holdEmpty: a step
// from a pixel where frame i-1 shows nothing (alpha 0 at the nearest pixel)
// does not move (Compose.h).
__kernel void motion_chain(__global const float* colours, __global const float* reverse, __global const float* weights, int k, int w, int h,
                           __global float* out, int holdEmpty) {
  const int p = get_global_id(0);
  const int N = w * h;
  if (p >= N) return;
  const float c0[4] = {colours[4 * p], colours[4 * p + 1], colours[4 * p + 2], colours[4 * p + 3]};
  float px = p % w, py = p / w, wsum = weights[0];
  float acc[4] = {0.0f, 0.0f, 0.0f, 0.0f};
  int steps = 1;
  for (int i = 1; i < k; ++i) {
    float r[2] = {0.0f, 0.0f};
    const int qx = clamp((int)rint(px), 0, w - 1), qy = clamp((int)rint(py), 0, h - 1);
    if (!holdEmpty || colours[(size_t)(i - 1) * N * 4 + 4 * (qy * w + qx) + 3] > 0.0f) bilinear(reverse + (size_t)i * N * 2, 2, w, h, px, py, r);
    px += r[0]; py += r[1];
    if (!(px >= -0.5f && py >= -0.5f && px <= w - 0.5f && py <= h - 0.5f)) break;
    float c[4];
    bilinear(colours + (size_t)i * N * 4, 4, w, h, px, py, c);
    for (int j = 0; j < 4; ++j) acc[j] += weights[i] * (c[j] - c0[j]);
    wsum += weights[i];
    ++steps;
  }
  for (int j = 0; j < 4; ++j) out[4 * p + j] = steps > 1 ? c0[j] + acc[j] / wsum : c0[j];
}
