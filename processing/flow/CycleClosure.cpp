#include "CycleClosure.h"

#include "OpenCLContext.h"
#include "Trilinear.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

namespace motiontf::flow {
namespace {

// Four floats, the three of a voxel's displacement and one more, loaded as
// one vector (the fourth lane is never used). The last voxel of the field
// has no float after it: it is read one by one.
typedef float Float4 __attribute__((vector_size(16)));

inline Float4 load3(const float* v, const float* end) {
  Float4 r;
  if (v + 4 <= end) std::memcpy(&r, v, sizeof r);
  else r = Float4{v[0], v[1], v[2], 0.0f};
  return r;
}

// sampleTrilinear<3> in float, without its branches: all eight corners are
// read, the zero-weight ones adding exact zeros, the three components of a
// corner in one vector.
inline Float4 sample3(const float* f, const float* end, const std::array<std::size_t, 3>& n, const float* p) {
  long i0[3], step[3];
  float t[3];
  const long stride[3] = {3, 3 * long(n[0]), 3 * long(n[0] * n[1])};
  for (int d = 0; d < 3; ++d) {
    const long last = long(n[std::size_t(d)]) - 1;
    const float c = std::isfinite(p[d]) ? std::clamp(p[d], 0.0f, float(last)) : 0.0f;
    i0[d] = std::min(long(c), last);  // c >= 0: truncation is floor
    step[d] = i0[d] < last ? stride[d] : 0;
    t[d] = c - float(i0[d]);
  }
  const float* base = f + i0[0] * stride[0] + i0[1] * stride[1] + i0[2] * stride[2];
  Float4 out = {0.0f, 0.0f, 0.0f, 0.0f};
  for (int kz = 0; kz < 2; ++kz) {
    const float wz = kz ? t[2] : 1 - t[2];
    for (int ky = 0; ky < 2; ++ky) {
      const float wy = ky ? t[1] : 1 - t[1];
      const float* row = base + (kz ? step[2] : 0) + (ky ? step[1] : 0);
      const float w0 = (1 - t[0]) * wy * wz, w1 = t[0] * wy * wz;
      out += w0 * load3(row, end);
      out += w1 * load3(row + step[0], end);
    }
  }
  return out;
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
  const float* fieldEnd = field.data.data() + field.data.size();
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
  auto work = [&] {
    std::vector<float> P(3 * kBlock);
    for (std::size_t blk; !stop && (blk = nextBlock++) < blocks;) {
      const std::size_t b = blk * kBlock, e = std::min(m, b + kBlock);
      // Every starting phase of this block before the next block: its
      // trajectories read the same neighbourhood of every phase's field,
      // which then stays in the cache (phase by phase over the whole study,
      // each block's neighbourhood would come from memory nt times).
      for (std::size_t t = 0; t < nt; ++t) {
        float* c = correction.data() + 3 * m * t;
        for (std::size_t j = b; j < e; ++j) start(movers[j], &P[3 * (j - b)]);
        for (std::size_t k = 0; k < nt; ++k) {
          const float* f = field.phase((t + k) % nt);
          for (std::size_t j = b; j < e; ++j) {
            float* p = &P[3 * (j - b)];
            const Float4 v = sample3(f, fieldEnd, size, p);  // mm along LPS; the image axes are D's columns, so D^T takes v to them
            for (int a = 0; a < 3; ++a) p[a] += toVoxels[3 * a] * v[0] + toVoxels[3 * a + 1] * v[1] + toVoxels[3 * a + 2] * v[2];
          }
        }
        for (std::size_t j = b; j < e; ++j) {
          const std::size_t i = movers[j];
          float p0[3];
          start(i, p0);
          const float* p = &P[3 * (j - b)];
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

} // namespace motiontf::flow
