#include "CycleClosure.h"

#include "OpenCLContext.h"
#include "Trilinear.h"
#include "VectorLanes.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

namespace motiontf::flow {
namespace {

// One step of a block of trajectories through one phase's field: each
// position (voxels along the image axes, one array per axis) moves by the
// field trilinearly sampled there (mm along LPS), taken to voxels by
// `toVoxels`. The sample is clamped to the grid and reads all eight corners,
// those of zero weight adding exact zeros, so that every trajectory runs the
// same instructions: the loop runs across trajectories in the processor's
// vector lanes (gathering the corners) where it has them, with the same
// operations in the same order as one at a time, hence the same bits on
// every processor (VectorLanes.h). One body, built once per instruction set below.
__attribute__((always_inline)) inline void stepBody(const float* __restrict f, int nx, int ny, int nz, const float* __restrict toVoxels, float* __restrict X,
                                                    float* __restrict Y, float* __restrict Z, int count) {
  const int lastX = nx - 1, lastY = ny - 1, lastZ = nz - 1;
  const float lastXf = float(lastX), lastYf = float(lastY), lastZf = float(lastZ);
  const int strideY = 3 * nx, strideZ = 3 * nx * ny;
  const float m00 = toVoxels[0], m01 = toVoxels[1], m02 = toVoxels[2], m10 = toVoxels[3], m11 = toVoxels[4], m12 = toVoxels[5], m20 = toVoxels[6],
              m21 = toVoxels[7], m22 = toVoxels[8];
  // Selects, not branches, throughout; truncation is floor, as c >= 0.
  for (int j = 0; j < count; ++j) {
    const float x = X[j], y = Y[j], z = Z[j];
    const float cx = clampToGrid(x, lastXf), cy = clampToGrid(y, lastYf), cz = clampToGrid(z, lastZf);
    const int ix0 = int(cx), iy0 = int(cy), iz0 = int(cz);
    const int ix = ix0 < lastX ? ix0 : lastX, iy = iy0 < lastY ? iy0 : lastY, iz = iz0 < lastZ ? iz0 : lastZ;
    const int sx = ix < lastX ? 3 : 0, sy = iy < lastY ? strideY : 0, sz = iz < lastZ ? strideZ : 0;
    const float tx = cx - float(ix), ty = cy - float(iy), tz = cz - float(iz);
    const int base = 3 * ix + strideY * iy + strideZ * iz;
    float v0 = 0.0f, v1 = 0.0f, v2 = 0.0f;
    // Rows (y, z) in the order (0, 0), (1, 0), (0, 1), (1, 1); in each, x then x + 1.
    const float wz0 = 1 - tz, wy0 = 1 - ty;
    const int rows[4] = {base, base + sy, base + sz, base + sz + sy};
    const float wys[4] = {wy0, ty, wy0, ty}, wzs[4] = {wz0, wz0, tz, tz};
#pragma GCC unroll 4
    for (int r = 0; r < 4; ++r) {
      const int row = rows[r];
      const float w0 = (1 - tx) * wys[r] * wzs[r], w1 = tx * wys[r] * wzs[r];
      v0 += w0 * f[row], v1 += w0 * f[row + 1], v2 += w0 * f[row + 2];
      v0 += w1 * f[row + sx], v1 += w1 * f[row + sx + 1], v2 += w1 * f[row + sx + 2];
    }
    X[j] = x + (m00 * v0 + m01 * v1 + m02 * v2);
    Y[j] = y + (m10 * v0 + m11 * v1 + m12 * v2);
    Z[j] = z + (m20 * v0 + m21 * v1 + m22 * v2);
  }
}

#define MOTIONTF_STEP_ARGS const float *f, int nx, int ny, int nz, const float *toVoxels, float *X, float *Y, float *Z, int count
void stepBaseline(MOTIONTF_STEP_ARGS) { stepBody(f, nx, ny, nz, toVoxels, X, Y, Z, count); }
#if defined(MOTIONTF_VECTOR_LANES)
__attribute__((target("avx2"))) void stepAvx2(MOTIONTF_STEP_ARGS) { stepBody(f, nx, ny, nz, toVoxels, X, Y, Z, count); }
__attribute__((target("avx512f"))) void stepAvx512(MOTIONTF_STEP_ARGS) { stepBody(f, nx, ny, nz, toVoxels, X, Y, Z, count); }
#endif
#undef MOTIONTF_STEP_ARGS

using StepFunction = void (*)(const float*, int, int, int, const float*, float*, float*, float*, int);

const LaneBuilds<StepFunction>& stepBuilds() {
#if defined(MOTIONTF_VECTOR_LANES)
  static const LaneBuilds<StepFunction> b{stepAvx512, stepAvx2, stepBaseline};
#else
  static const LaneBuilds<StepFunction> b{nullptr, nullptr, stepBaseline};
#endif
  return b;
}

// Chosen on the first call.
StepFunction stepBlock() {
  static const StepFunction best = stepBuilds().widest();
  return best;
}

} // namespace

namespace {

// The chains on the OpenCL device, phase by phase (progress and cancel
// between phases); the fields are read in place where the device allows.
void chainsOpenCL(ocl::Context& ctx, const MotionField4D& field, const std::vector<std::uint32_t>& movers, std::vector<float>& correction,
                  Progress& progress) {
  const auto& g = field.geometry;
  const std::size_t nt = g.size[3], m = movers.size();
  if (m == 0) return;
  cl_program prog = ctx.program("kernels/cycle_closure.cl");
  ocl::Kernel k(prog, "chain_corrections");
  ocl::Buffer fields(ctx, field.data.size() * 4, CL_MEM_READ_ONLY | CL_MEM_USE_HOST_PTR, field.data.data());
  ocl::Buffer ids(ctx, m * 4, CL_MEM_READ_ONLY, movers.data());
  ocl::Buffer out(ctx, m * 12, CL_MEM_WRITE_ONLY);
  const auto& D = g.direction;
  for (std::size_t t = 0; t < nt; ++t) {
    progress.checkCancelled();
    progress.report(double(t) / double(nt), "closing the cycle");
    k.arg(0, fields).arg(1, ids).arg(2, int(m)).arg(3, int(t)).arg(4, int(nt)).arg(5, int(g.size[0])).arg(6, int(g.size[1])).arg(7, int(g.size[2]));
    for (int e = 0; e < 9; ++e) k.arg(cl_uint(8 + e), float(D[std::size_t(e)]));
    k.arg(17, float(g.spacingMm[0])).arg(18, float(g.spacingMm[1])).arg(19, float(g.spacingMm[2])).arg(20, out);
    k.run(ctx, m);
    out.read(ctx, correction.data() + 3 * m * t, m * 12);
  }
}

} // namespace

void closeCycle(MotionField4D& field, Progress& progress, Backend backend) {
  const auto& g = field.geometry;
  const std::size_t nt = g.size[3], n = g.voxelsPerPhase();
  if (nt < 2 || n == 0) return;
  // Both implementations index a phase's field with 32-bit integers.
  if (3 * n > std::size_t(std::numeric_limits<int>::max())) throw std::length_error("closeCycle: a phase's field is larger than 2^31 floats");
  const std::array<std::size_t, 3> size{g.size[0], g.size[1], g.size[2]};
  const auto& D = g.direction;  // columns are the image axes in LPS
  // A voxel whose flow is zero in every phase starts a trajectory that stays
  // on it (a sample at a voxel reads that voxel only): its drift is exactly
  // 0. Most of a study is such empty space; only the others are chained.
  std::vector<unsigned char> moves(n, 0);
  for (std::size_t t = 0; t < nt; ++t) {
    const float* f = field.phase(t);
    for (std::size_t i = 0; i < n; ++i) moves[i] |= f[3 * i] != 0 || f[3 * i + 1] != 0 || f[3 * i + 2] != 0;
  }
  std::vector<std::uint32_t> movers;
  for (std::size_t i = 0; i < n; ++i)
    if (moves[i]) movers.push_back(std::uint32_t(i));
  const std::size_t m = movers.size();
  auto apply = [&](const std::vector<float>& correction) {
    for (std::size_t t = 0; t < nt; ++t) {
      float* u = field.phase(t);
      const float* c = correction.data() + 3 * m * t;
      for (std::size_t j = 0; j < m; ++j)
        for (std::size_t k = 0; k < 3; ++k) u[3 * std::size_t(movers[j]) + k] -= c[3 * j + k];
    }
  };
  // Blocks of neighbouring voxels, each carried one step at a time through
  // all of them: independent samples the processor can overlap, where one
  // trajectory's steps wait on each other (the same sums per voxel).
  constexpr std::size_t kBlock = 256;
  const std::size_t blocks = (m + kBlock - 1) / kBlock;
  auto start = [&](std::size_t i, float* p) {
    p[0] = float(i % size[0]), p[1] = float((i / size[0]) % size[1]), p[2] = float(i / (size[0] * size[1]));
  };
  // D^T and the spacing in one: a displacement in mm along LPS to voxels along the image axes.
  float toVoxels[9];
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) toVoxels[3 * a + b] = float(D[std::size_t(3 * b + a)] / g.spacingMm[std::size_t(a)]);
  // Each phase's correction is kept aside until every chain has read the
  // uncorrected fields (only the moving voxels' ones: a third of a study's
  // field, where a copy of all of it would double the peak memory).
  std::vector<float> correction(3 * m * nt);
  ocl::Context* ctx = backend == Backend::Reference ? nullptr : ocl::Context::shared();
  if (backend == Backend::OpenCL && !ctx) throw std::runtime_error("OpenCL is not available: " + ocl::Context::unavailableReason());
  // Auto: the kernel on a GPU. On a CPU device the plain chains on every core
  // are the faster (2 x on PoCL: docs/BENCHMARKS.md), so they run instead.
  if (backend == Backend::Auto && ctx && ctx->info().type == "CPU") ctx = nullptr;
  if (ctx) {
    chainsOpenCL(*ctx, field, movers, correction, progress);
    apply(correction);
    return;
  }
  const unsigned threads = std::max(1u, std::min(8u, std::thread::hardware_concurrency()));
  std::atomic<bool> stop{false};
  std::atomic<std::size_t> nextBlock{0};
  std::size_t done = 0;  // under `mutex`
  std::mutex mutex;
  std::condition_variable finished;
  const StepFunction step = stepBlock();
  auto work = [&] {
    std::vector<float> X(kBlock), Y(kBlock), Z(kBlock);
    for (std::size_t blk; !stop && (blk = nextBlock++) < blocks;) {
      const std::size_t b = blk * kBlock, e = std::min(m, b + kBlock);
      // Every starting phase of this block before the next block: its
      // trajectories read the same neighbourhood of every phase's field,
      // which then stays in the cache (phase by phase over the whole study,
      // each block's neighbourhood would come from memory nt times).
      for (std::size_t t = 0; t < nt; ++t) {
        float* c = correction.data() + 3 * m * t;
        for (std::size_t j = b; j < e; ++j) {
          float p[3];
          start(movers[j], p);
          X[j - b] = p[0], Y[j - b] = p[1], Z[j - b] = p[2];
        }
        for (std::size_t k = 0; k < nt; ++k)  // mm along LPS; the image axes are D's columns, so D^T takes v to them
          step(field.phase((t + k) % nt), int(size[0]), int(size[1]), int(size[2]), toVoxels, X.data(), Y.data(), Z.data(), int(e - b));
        for (std::size_t j = b; j < e; ++j) {
          const std::size_t i = movers[j];
          float p0[3];
          start(i, p0);
          const float p[3] = {X[j - b], Y[j - b], Z[j - b]};
          // Drift in mm along the image axes, then to patient axes.
          const double d[3] = {(p[0] - p0[0]) * g.spacingMm[0], (p[1] - p0[1]) * g.spacingMm[1], (p[2] - p0[2]) * g.spacingMm[2]};
          for (int k = 0; k < 3; ++k)
            c[3 * j + size_t(k)] = float((D[size_t(k) * 3] * d[0] + D[size_t(k) * 3 + 1] * d[1] + D[size_t(k) * 3 + 2] * d[2]) / double(nt));
        }
      }
      const std::lock_guard lock(mutex);
      if (++done == blocks) finished.notify_one();
    }
  };
  {
    std::vector<std::jthread> pool;  // joined when it goes out of scope, also on an exception
    for (unsigned k = 0; k < threads; ++k) pool.emplace_back(work);
    // This thread reports and watches for a cancel, every 50 ms.
    std::unique_lock lock(mutex);
    while (!finished.wait_for(lock, std::chrono::milliseconds(50), [&] { return done == blocks; })) {
      if (progress.cancelled()) {
        stop = true;
        break;
      }
      const double part = double(done) / double(blocks);
      lock.unlock();
      progress.report(part, "closing the cycle");
      lock.lock();
    }
  }
  progress.checkCancelled();
  apply(correction);
}

namespace detail {

std::vector<std::string> closureStepVariants() {
  std::vector<std::string> names;
  for (Lanes l : availableLanes()) names.push_back(lanesName(l));
  return names;
}

void closureStep(const std::string& variant, const float* field, const std::array<std::size_t, 3>& size, const float* toVoxels, std::vector<float>& X,
                 std::vector<float>& Y, std::vector<float>& Z) {
  if (Y.size() != X.size() || Z.size() != X.size()) throw std::invalid_argument("closureStep: X, Y and Z differ in length");
  for (Lanes l : availableLanes())
    if (variant == lanesName(l)) return stepBuilds().of(l)(field, int(size[0]), int(size[1]), int(size[2]), toVoxels, X.data(), Y.data(), Z.data(), int(X.size()));
  throw std::invalid_argument("closureStep: this processor has no variant '" + variant + "'");
}

} // namespace detail

} // namespace motiontf::flow
