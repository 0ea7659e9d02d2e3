#include "CycleClosure.h"

#include "OpenCLContext.h"
#include "Trilinear.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

namespace motiontf::flow {
namespace {

// sampleTrilinear<3> without its branches: all eight corners are read, the
// zero-weight ones adding exact zeros, so for finite fields the sums are the
// same, in the same order.
inline void sample3(const float* f, const std::array<std::size_t, 3>& n, const double* p, double* out) {
  long i0[3], step[3];
  double t[3];
  const long stride[3] = {3, 3 * long(n[0]), 3 * long(n[0] * n[1])};
  for (int d = 0; d < 3; ++d) {
    const long last = long(n[std::size_t(d)]) - 1;
    const double c = std::isfinite(p[d]) ? std::clamp(p[d], 0.0, double(last)) : 0.0;
    i0[d] = std::min(long(c), last);  // c >= 0: truncation is floor
    step[d] = i0[d] < last ? stride[d] : 0;
    t[d] = c - double(i0[d]);
  }
  const float* base = f + i0[0] * stride[0] + i0[1] * stride[1] + i0[2] * stride[2];
  out[0] = out[1] = out[2] = 0;
  for (int kz = 0; kz < 2; ++kz) {
    const double wz = kz ? t[2] : 1 - t[2];
    for (int ky = 0; ky < 2; ++ky) {
      const double wy = ky ? t[1] : 1 - t[1];
      const float* row = base + (kz ? step[2] : 0) + (ky ? step[1] : 0);
      for (int kx = 0; kx < 2; ++kx) {
        const double w = (kx ? t[0] : 1 - t[0]) * wy * wz;
        const float* v = row + (kx ? step[0] : 0);
        out[0] += w * double(v[0]), out[1] += w * double(v[1]), out[2] += w * double(v[2]);
      }
    }
  }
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
  auto start = [&](std::size_t i, double* p) {
    p[0] = double(i % size[0]), p[1] = double((i / size[0]) % size[1]), p[2] = double(i / (size[0] * size[1]));
  };
  const double invSpacing[3] = {1 / g.spacingMm[0], 1 / g.spacingMm[1], 1 / g.spacingMm[2]};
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
    std::vector<double> P(3 * kBlock);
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
            double* p = &P[3 * (j - b)];
            double v[3];
            sample3(f, size, p, v);  // mm along LPS; the image axes are D's columns, so D^T takes v to them
            for (int a = 0; a < 3; ++a) p[a] += (D[a] * v[0] + D[3 + a] * v[1] + D[6 + a] * v[2]) * invSpacing[a];
          }
        }
        for (std::size_t j = b; j < e; ++j) {
          const std::size_t i = movers[j];
          double p0[3];
          start(i, p0);
          const double* p = &P[3 * (j - b)];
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
