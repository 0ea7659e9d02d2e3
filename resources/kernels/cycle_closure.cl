// Cycle closure, the chains (paper §5.3's fields made periodic).
// Twin of processing/flow/CycleClosure.cpp: each work item carries one moving
// voxel of phase t once round the cycle through the uncorrected fields and
// writes the correction of its phase, -drift / phases in patient axes. In
// float, as the reference is.

// Trilinear sample of 3 values per voxel at continuous voxel index p, clamped
// to the grid (a non-finite coordinate reads as 0, as in the reference).
inline float3 sample3(__global const float* f, float3 p, int nx, int ny, int nz) {
  const float px = isfinite(p.x) ? clamp(p.x, 0.0f, (float)(nx - 1)) : 0.0f;
  const float py = isfinite(p.y) ? clamp(p.y, 0.0f, (float)(ny - 1)) : 0.0f;
  const float pz = isfinite(p.z) ? clamp(p.z, 0.0f, (float)(nz - 1)) : 0.0f;
  const int x0 = min((int)px, nx - 1), y0 = min((int)py, ny - 1), z0 = min((int)pz, nz - 1);
  const int sx = x0 < nx - 1 ? 3 : 0, sy = y0 < ny - 1 ? 3 * nx : 0, sz = z0 < nz - 1 ? 3 * nx * ny : 0;
  const float tx = px - (float)x0, ty = py - (float)y0, tz = pz - (float)z0;
  __global const float* c = f + 3 * ((z0 * ny + y0) * nx + x0);
  float3 out = (float3)(0.0f);
  for (int kz = 0; kz < 2; ++kz) {
    const float wz = kz ? tz : 1.0f - tz;
    for (int ky = 0; ky < 2; ++ky) {
      const float wy = ky ? ty : 1.0f - ty;
      __global const float* row = c + (kz ? sz : 0) + (ky ? sy : 0);
      for (int kx = 0; kx < 2; ++kx) {
        const float w = (kx ? tx : 1.0f - tx) * wy * wz;
        __global const float* v = row + (kx ? sx : 0);
        out += w * (float3)(v[0], v[1], v[2]);
      }
    }
  }
  return out;
}

// One work item per moving voxel, the chains from phase t. fields: all
// phases, 3 values per voxel (mm, patient axes). D: row-major, its columns
// the image axes. correction: 3 per moving voxel, for phase t.
__kernel void chain_corrections(__global const float* fields, __global const uint* movers, int m, int t, int nt, int nx, int ny, int nz,
                                float d0, float d1, float d2, float d3, float d4, float d5, float d6, float d7, float d8,
                                float hx, float hy, float hz, __global float* correction) {
  const int j = get_global_id(0);
  if (j >= m) return;
  const int n = nx * ny * nz;
  const int i = (int)movers[j];
  const float3 p0 = (float3)((float)(i % nx), (float)((i / nx) % ny), (float)(i / (nx * ny)));
  float3 p = p0;
  for (int k = 0; k < nt; ++k) {
    const float3 v = sample3(fields + (size_t)3 * (size_t)n * (size_t)((t + k) % nt), p, nx, ny, nz);
    // LPS mm -> image axes (D^T), then voxels.
    p += (float3)((d0 * v.x + d3 * v.y + d6 * v.z) / hx, (d1 * v.x + d4 * v.y + d7 * v.z) / hy, (d2 * v.x + d5 * v.y + d8 * v.z) / hz);
  }
  const float3 d = (p - p0) * (float3)(hx, hy, hz);  // drift, mm along the image axes
  __global float* c = correction + 3 * j;
  c[0] = (d0 * d.x + d1 * d.y + d2 * d.z) / (float)nt;
  c[1] = (d3 * d.x + d4 * d.y + d5 * d.z) / (float)nt;
  c[2] = (d6 * d.x + d7 * d.y + d8 * d.z) / (float)nt;
}
