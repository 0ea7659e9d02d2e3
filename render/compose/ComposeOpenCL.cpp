// Host side of resources/kernels/compose.cl: the same steps as
// ComposeReference.cpp, one kernel launch per step.
#include "Compose.h"

#include "ComposeDetail.h"
#include "OpenCLContext.h"

#include <stdexcept>

namespace motiontf::render {

using ocl::Buffer;
using ocl::Context;
using ocl::Kernel;

namespace detail {

bool openCLComposeAvailable() {
  Context* ctx = Context::shared();
  if (!ctx) return false;
  std::size_t n = 0;
  clGetDeviceInfo(ctx->device(), CL_DEVICE_EXTENSIONS, 0, nullptr, &n);
  std::string ext(n, '\0');
  clGetDeviceInfo(ctx->device(), CL_DEVICE_EXTENSIONS, n, ext.data(), nullptr);
  return ext.find("cl_khr_int64_base_atomics") != std::string::npos;
}

} // namespace detail

namespace {

Context& composeContext() {
  Context* ctx = Context::shared();
  if (!ctx || !detail::openCLComposeAvailable()) throw std::runtime_error("compose: no OpenCL device with 64-bit integer atomics");
  return *ctx;
}

} // namespace

ReverseBuffer reverseMotionOpenCL(const std::vector<float>& motion, int width, int height, double radiusPx, std::span<const float> opacity) {
  ReverseBuffer out = detail::emptyReverse(motion, width, height, radiusPx);
  const std::size_t N = std::size_t(width) * std::size_t(height);
  if (N == 0) return out;
  detail::checkOpacity(opacity, N);
  const float one = 0;
  Buffer alpha(composeContext(), opacity.empty() ? 4 : N * 4, CL_MEM_READ_ONLY, opacity.empty() ? &one : opacity.data());
  Context& ctx = composeContext();
  cl_program prog = ctx.program("kernels/compose.cl");
  Kernel kClear(prog, "clear_reverse"), kScatter(prog, "scatter_reverse"), kAvg(prog, "average_reverse"), kTiles(prog, "filled_tiles"),
      kFill(prog, "fill_holes");
  const std::size_t tiles = std::size_t((width + 15) / 16) * std::size_t((height + 15) / 16);  // TILE in compose.cl
  Buffer m(ctx, N * 8, CL_MEM_READ_ONLY, motion.data()), sum(ctx, N * 16), count(ctx, N * 4), avg(ctx, N * 8), filled(ctx, N), tileFlags(ctx, tiles),
      r(ctx, N * 8);
  const int n = int(N);
  kClear.arg(0, sum).arg(1, count).arg(2, n);
  kClear.run(ctx, N);
  kScatter.arg(0, m).arg(1, alpha).arg(2, int(!opacity.empty())).arg(3, sum).arg(4, count).arg(5, width).arg(6, height).arg(7, float(detail::kMaxVectorPx));
  kScatter.run(ctx, N);
  kAvg.arg(0, sum).arg(1, count).arg(2, avg).arg(3, filled).arg(4, n);
  kAvg.run(ctx, N);
  kTiles.arg(0, filled).arg(1, tileFlags).arg(2, width).arg(3, height);
  kTiles.run(ctx, tiles);
  kFill.arg(0, avg).arg(1, filled).arg(2, tileFlags).arg(3, r).arg(4, width).arg(5, height).arg(6, float(out.radiusPx));
  kFill.run(ctx, N);
  r.read(ctx, out.r.data(), N * 8);
  filled.read(ctx, out.filled.data(), N);
  return out;
}

std::vector<float> motionChainOpenCL(const std::vector<const FrameBuffers*>& frames, const std::vector<const ReverseBuffer*>& reverse,
                                     const std::vector<double>& weights, bool holdEmpty) {
  if (frames.empty()) return {};
  const int w = frames[0]->width, h = frames[0]->height;
  const std::size_t N = std::size_t(w) * std::size_t(h);
  const std::size_t k = std::min({frames.size(), reverse.size(), weights.size()});
  if (N == 0 || k <= 1) return frames[0]->colour;
  Context& ctx = composeContext();
  std::vector<float> colours(k * N * 4), rev(k * N * 2), wt(k);
  for (std::size_t i = 0; i < k; ++i) {
    if (frames[i]->colour.size() != N * 4 || reverse[i]->r.size() != N * 2) throw std::invalid_argument("motionChain: frames differ in size");
    std::copy(frames[i]->colour.begin(), frames[i]->colour.end(), colours.begin() + long(i * N * 4));
    std::copy(reverse[i]->r.begin(), reverse[i]->r.end(), rev.begin() + long(i * N * 2));
    wt[i] = float(weights[i]);
  }
  cl_program prog = ctx.program("kernels/compose.cl");
  Kernel kChain(prog, "motion_chain");
  Buffer C(ctx, colours.size() * 4, CL_MEM_READ_ONLY, colours.data()), R(ctx, rev.size() * 4, CL_MEM_READ_ONLY, rev.data()),
      W(ctx, wt.size() * 4, CL_MEM_READ_ONLY, wt.data()), out(ctx, N * 16);
  kChain.arg(0, C).arg(1, R).arg(2, W).arg(3, int(k)).arg(4, w).arg(5, h).arg(6, out).arg(7, int(holdEmpty));
  kChain.run(ctx, N);
  std::vector<float> result(N * 4);
  out.read(ctx, result.data(), N * 16);
  return result;
}

} // namespace motiontf::render
