// Host side of resources/kernels/lucas_kanade_3d.cl: the same steps as
// LucasKanade3DReference.cpp, one kernel launch per step.
#include "LucasKanade3D.h"

#include "OpenCLContext.h"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <stdexcept>

namespace motiontf::flow {
namespace {

using ocl::Buffer;
using ocl::Context;
using ocl::Kernel;

struct LevelBuffers {
  PyramidLevel L;
  std::size_t n;
  Buffer I, J;
};

int i32(std::size_t v) { return int(v); }

// A pair's second volume is the next pair's first (phase t + 1 in t -> t + 1
// and in t + 1 -> t + 2), so its pyramid is kept for one pair and taken
// when the next pair's first volume is the same, voxel for voxel, on the
// same grid and levels: each phase's pyramid is built once, not twice.
struct KeptPyramid {
  std::mutex mutex;
  const Context* ctx = nullptr;
  std::vector<float> voxels;  // the volume it was built from (non-finite voxels replaced)
  std::array<std::size_t, 3> size{};
  std::array<double, 3> spacing{};
  int levels = 0;
  std::vector<Buffer> pyramid;  // level 0 (the volume) up
};

KeptPyramid& keptPyramid() {
  static KeptPyramid k;
  return k;
}

std::vector<Buffer> takeKeptPyramid(const Context& ctx, const std::vector<float>& voxels, const Volume& v, int levels) {
  KeptPyramid& k = keptPyramid();
  const std::lock_guard lock(k.mutex);
  if (k.ctx != &ctx || k.size != v.size || k.spacing != v.spacingMm || k.levels != levels || k.voxels.size() != voxels.size() ||
      std::memcmp(k.voxels.data(), voxels.data(), voxels.size() * sizeof(float)) != 0)
    return {};
  k.ctx = nullptr, k.voxels.clear();
  return std::move(k.pyramid);
}

void keepPyramid(const Context& ctx, std::vector<float> voxels, const Volume& v, int levels, std::vector<Buffer> pyramid) {
  KeptPyramid& k = keptPyramid();
  const std::lock_guard lock(k.mutex);
  k.ctx = &ctx, k.voxels = std::move(voxels), k.size = v.size, k.spacing = v.spacingMm, k.levels = levels, k.pyramid = std::move(pyramid);
}

void runMedian(Context& ctx, const Buffer& v, const Buffer& none, const Buffer& conf, Buffer& out, const std::array<std::size_t, 3>& size) {
  static_assert(kMedianTaps == 5, "median_x and median_y are written for 5 taps");
  cl_program prog = ctx.program("kernels/lucas_kanade_3d.cl");
  const std::size_t n = size[0] * size[1] * size[2];
  Buffer tmp(ctx, n * 12);
  Kernel kx(prog, "median_x"), ky(prog, "median_y");
  kx.arg(0, v).arg(1, none).arg(2, tmp).arg(3, i32(size[0])).arg(4, i32(n));
  kx.run(ctx, n);
  ky.arg(0, tmp).arg(1, v).arg(2, conf).arg(3, out).arg(4, i32(size[0])).arg(5, i32(size[1])).arg(6, i32(n));
  ky.run(ctx, n);
}

} // namespace

void medianFilterOpenCL(std::vector<float>& v, const std::vector<float>& confidence, const std::array<std::size_t, 3>& size) {
  Context* ctx = Context::shared();
  if (!ctx) throw std::runtime_error("OpenCL is not available: " + Context::unavailableReason());
  const std::size_t n = size[0] * size[1] * size[2];
  if (n == 0 || v.size() != 3 * n || confidence.size() != n) throw std::invalid_argument("medianFilterOpenCL: sizes do not match the grid");
  const std::vector<int> none(n, 0);
  Buffer bv(*ctx, n * 12, CL_MEM_READ_ONLY, v.data()), bn(*ctx, n * 4, CL_MEM_READ_ONLY, none.data()), bc(*ctx, n * 4, CL_MEM_READ_ONLY, confidence.data()),
      out(*ctx, n * 12);
  runMedian(*ctx, bv, bn, bc, out, size);
  out.read(*ctx, v.data(), n * 12);
}

PairFlow lucasKanade3DOpenCL(const Volume& I0, const Volume& J0, const FlowParams& given) {
  given.validate();
  const FlowParams P = given.resolvedFor(I0.spacingMm);
  if (I0.size != J0.size || I0.data.size() != I0.count() || J0.data.size() != J0.count())
    throw std::invalid_argument("lucasKanade3D: the two volumes must have the same grid");
  Context* ctx = Context::shared();
  if (!ctx) throw std::runtime_error("OpenCL is not available: " + Context::unavailableReason());
  PairFlow out;
  const std::size_t N = I0.count();
  out.displacementMm.assign(3 * N, 0.0f);
  out.confidence.assign(N, 0.0f);
  if (N == 0) return out;
  if (N > (std::size_t(1) << 30)) throw std::invalid_argument("lucasKanade3D: volume too large for 32-bit kernel indexing");

  std::vector<float> a = I0.data, b = J0.data;
  const std::size_t bad = sanitise(a) + sanitise(b);
  if (bad) out.warnings.push_back(std::to_string(bad) + " non-finite input voxels (NaN or Inf) were replaced by 0 before computing flow.");

  cl_program prog = ctx->program("kernels/lucas_kanade_3d.cl");
  Kernel kSmooth(prog, "smooth_axis"), kSub(prog, "subsample"), kUp(prog, "upsample_flow"), kGrad(prog, "gradient_products"),
      kBoxX3(prog, "box_x3"), kBoxY3(prog, "box_y3"), kBoxZ3(prog, "box_z3"), kBoxX6(prog, "box_x6"), kBoxY6(prog, "box_y6"), kBoxZ6(prog, "box_z6"), kSolve(prog, "solve_tensor"), kMis(prog, "mismatch"), kUpdate(prog, "update_flow"),
      kProject(prog, "project_observable"), kReg(prog, "regularise_rb"), kSym(prog, "symmetric_products"),
      kStaticRes(prog, "static_residuals"), kStaticSel(prog, "static_select"), kGradPacked(prog, "gradient_packed");

  const auto levels = pyramidLevels(I0.size, I0.spacingMm, P.levels);
  std::vector<Buffer> keptI = takeKeptPyramid(*ctx, a, I0, P.levels);  // the same grid and levels: the same level count
  const bool builtI = !keptI.empty();
  std::vector<LevelBuffers> pyr;
  pyr.push_back({levels[0], N, builtI ? std::move(keptI[0]) : Buffer(*ctx, N * 4, CL_MEM_READ_WRITE, a.data()),
                 Buffer(*ctx, N * 4, CL_MEM_READ_WRITE, b.data())});
  for (std::size_t l = 1; l < levels.size(); ++l) {
    const PyramidLevel& C = levels[l];
    const PyramidLevel& F = levels[l - 1];
    const std::size_t nf = pyr[l - 1].n, nc = C.size[0] * C.size[1] * C.size[2];
    LevelBuffers lb{C, nc, builtI ? std::move(keptI[l]) : Buffer(*ctx, nc * 4), Buffer(*ctx, nc * 4)};
    for (int which = builtI ? 1 : 0; which < 2; ++which) {
      const Buffer& src = which ? pyr[l - 1].J : pyr[l - 1].I;
      Buffer t0(*ctx, nf * 4), t1(*ctx, nf * 4);
      const Buffer* cur = &src;
      Buffer* bufs[2] = {&t0, &t1};
      int k = 0;
      for (int d = 0; d < 3; ++d) {
        if (!C.halved[size_t(d)]) continue;
        kSmooth.arg(0, cur->get()).arg(1, *bufs[k]).arg(2, i32(F.size[0])).arg(3, i32(F.size[1])).arg(4, i32(F.size[2])).arg(5, 1).arg(6, d);
        kSmooth.run(*ctx, nf);
        cur = bufs[k];
        k ^= 1;
      }
      kSub.arg(0, cur->get()).arg(1, which ? lb.J : lb.I).arg(2, i32(F.size[0])).arg(3, i32(F.size[1]));
      kSub.arg(4, i32(C.size[0])).arg(5, i32(C.size[1])).arg(6, i32(C.size[2]));
      kSub.arg(7, int(C.halved[0])).arg(8, int(C.halved[1])).arg(9, int(C.halved[2]));
      kSub.run(*ctx, nc);
      ocl::check(clFinish(ctx->queue()), "clFinish");
    }
    pyr.push_back(std::move(lb));
  }
  std::vector<float>().swap(a);  // on the device now; `b` is kept for the next pair's comparison

  const float eps2 = float(P.epsilonMm * P.epsilonMm);
  Buffer v(*ctx, pyr.back().n * 12);
  {
    std::vector<float> zeros(pyr.back().n * 3, 0.0f);
    v.write(*ctx, zeros.data(), zeros.size() * 4);
  }
  Buffer conf0, none0;
  auto boxFilterW = [&](Buffer& data, Buffer& tmp, const PyramidLevel& L, std::size_t n, int comps, const std::array<int, 3>& window) {
    // Up to three passes (x, y, z); the result ends in `data`. `tmp` is a
    // scratch at least as large (one for the tensor and the mismatch).
    Buffer* src = &data;
    Buffer* dst = &tmp;
    for (int d = 0; d < 3; ++d) {
      const int r = window[size_t(d)] / 2;
      if (r == 0) continue;
      Kernel& k = comps == 3 ? (d == 0 ? kBoxX3 : d == 1 ? kBoxY3 : kBoxZ3) : (d == 0 ? kBoxX6 : d == 1 ? kBoxY6 : kBoxZ6);
      k.arg(0, *src).arg(1, *dst).arg(2, i32(L.size[0])).arg(3, i32(L.size[1])).arg(4, i32(L.size[2])).arg(5, r);
      k.run(*ctx, n / L.size[size_t(d)]);  // one work item per grid line along d
      std::swap(src, dst);
    }
    if (src == &data) return;
    if (data.bytes() == tmp.bytes()) std::swap(data, tmp);
    else ocl::check(clEnqueueCopyBuffer(ctx->queue(), tmp.get(), data.get(), 0, 0, n * std::size_t(comps) * 4, 0, nullptr, nullptr), "clEnqueueCopyBuffer");
  };

  for (long l = long(pyr.size()) - 1; l >= 0; --l) {
    LevelBuffers& lb = pyr[size_t(l)];
    const PyramidLevel& L = lb.L;
    const std::size_t n = lb.n;
    const std::array<int, 3> window = P.windowAt(size_t(l), L.spacingMm);
    const double nWindow = double(window[0]) * window[1] * window[2];
    const float tau = float(P.minEigenvalue * nWindow);  // thresholds are per window voxel
    auto boxFilter = [&](Buffer& data, Buffer& tmp, const PyramidLevel& Lv, std::size_t nv, int comps) { boxFilterW(data, tmp, Lv, nv, comps, window); };
    if (l < long(pyr.size()) - 1) {
      const PyramidLevel& C = pyr[size_t(l) + 1].L;
      Buffer fine(*ctx, n * 12);
      kUp.arg(0, v).arg(1, fine).arg(2, i32(C.size[0])).arg(3, i32(C.size[1])).arg(4, i32(C.size[2]));
      kUp.arg(5, i32(L.size[0])).arg(6, i32(L.size[1])).arg(7, i32(L.size[2]));
      kUp.arg(8, int(C.halved[0])).arg(9, int(C.halved[1])).arg(10, int(C.halved[2]));
      kUp.run(*ctx, n);
      v = std::move(fine);
    }
    Buffer g(*ctx, n * 12), G(*ctx, n * 24), tmp(*ctx, n * 24);
    kGrad.arg(0, lb.I).arg(1, g).arg(2, G).arg(3, i32(L.size[0])).arg(4, i32(L.size[1])).arg(5, i32(L.size[2]));
    const bool inPlane = solvesInPlane(P, size_t(l), pyr.size(), L.spacingMm);
    const float gradHz = float(gradientSpacingZ(P, size_t(l), pyr.size(), L.spacingMm));
    kGrad.arg(6, float(L.spacingMm[0])).arg(7, float(L.spacingMm[1])).arg(8, gradHz);
    kGrad.run(*ctx, n);
    Buffer Ginv(*ctx, n * 24), conf(*ctx, n * 4), none(*ctx, n * 4), converged(*ctx, n);
    {
      std::vector<unsigned char> zeros(n, 0);
      converged.write(*ctx, zeros.data(), n);
    }
    // full: also the confidence and the unsolved flags, wanted from the finest level's last tensor only.
    auto solve = [&](bool full) {
      kSolve.arg(0, G).arg(1, Ginv).arg(2, conf).arg(3, none).arg(4, i32(n)).arg(5, tau).arg(6, float(P.minEigenRatio)).arg(7, int(P.apertureNormalFlow));
      kSolve.arg(8, int(full)).arg(9, converged);
      kSolve.run(*ctx, (n + 3) / 4);  // four voxels per work item
    };
    if (!P.symmetricGradient) {
      // The tensor of grad I alone, fixed for the level (the symmetric form rebuilds it each iteration).
      boxFilter(G, tmp, L, n, 6);
      solve(l == 0);
    }

    Buffer moving(*ctx, 4), mis(*ctx, n * 12);
    const auto bounds = flowBounds(levels, size_t(l), P);
    const float lim[3] = {float(bounds.reachMm[0]), float(bounds.reachMm[1]), float(bounds.reachMm[2])};
    const float step[3] = {float(bounds.stepMm[0]), float(bounds.stepMm[1]), float(bounds.stepMm[2])};
    Buffer Jg;
    if (P.symmetricGradient) {
      Jg = Buffer(*ctx, n * 16);
      kGradPacked.arg(0, lb.J).arg(1, Jg).arg(2, i32(L.size[0])).arg(3, i32(L.size[1])).arg(4, i32(L.size[2]));
      kGradPacked.arg(5, float(L.spacingMm[0])).arg(6, float(L.spacingMm[1])).arg(7, gradHz);
      kGradPacked.run(*ctx, n);
    }
    const int iterations = iterationsAt(P, size_t(l), pyr.size(), L.spacingMm);
    for (int it = 0; it < iterations; ++it) {
      if (P.symmetricGradient) {
        kSym.arg(0, lb.I).arg(1, Jg).arg(2, g).arg(3, v).arg(4, G).arg(5, mis).arg(6, i32(L.size[0])).arg(7, i32(L.size[1])).arg(8, i32(L.size[2]));
        kSym.arg(9, float(L.spacingMm[0])).arg(10, float(L.spacingMm[1])).arg(11, float(L.spacingMm[2]));
        kSym.run(*ctx, n);
        boxFilter(G, tmp, L, n, 6);
        solve(false);
      } else {
      kMis.arg(0, lb.I).arg(1, lb.J).arg(2, g).arg(3, v).arg(4, mis).arg(5, i32(L.size[0])).arg(6, i32(L.size[1])).arg(7, i32(L.size[2]));
      kMis.arg(8, float(L.spacingMm[0])).arg(9, float(L.spacingMm[1])).arg(10, float(L.spacingMm[2]));
      kMis.run(*ctx, n);
      }
      boxFilter(mis, tmp, L, n, 3);
      const int zero = 0;
      moving.write(*ctx, &zero, 4);
      kUpdate.arg(0, G).arg(1, Ginv).arg(2, mis).arg(3, v).arg(4, converged).arg(5, moving).arg(6, i32(n)).arg(7, eps2);
      kUpdate.arg(8, lim[0]).arg(9, lim[1]).arg(10, lim[2]).arg(11, step[0]).arg(12, step[1]).arg(13, step[2]);
      kUpdate.run(*ctx, n);
      int stillMoving = 0;
      moving.read(*ctx, &stillMoving, 4);
      if (stillMoving == 0) break;
    }
    const bool smoothing = P.smoothness > 0 && P.smoothSweeps > 0;
    const double alphaLevel = levelSmoothness(P, size_t(l), levels.size(), window, l == 0 && P.finestPriorMm > 0 ? flowNoiseSigma(I0, P) : 0);
    if (alphaLevel > 0) {
      Buffer& vd = mis;  // the data term's flow; the mismatch is not needed again until the static test remakes it
      ocl::check(clEnqueueCopyBuffer(ctx->queue(), v.get(), vd.get(), 0, 0, n * 12, 0, nullptr, nullptr), "clEnqueueCopyBuffer");
      const float alpha = float(alphaLevel);
      for (int sweep = 0; sweep < P.smoothSweeps; ++sweep)
        for (int parity = 0; parity < 2; ++parity) {
          kReg.arg(0, G).arg(1, vd).arg(2, v).arg(3, i32(L.size[0])).arg(4, i32(L.size[1])).arg(5, i32(L.size[2])).arg(6, parity);
          kReg.arg(7, alpha).arg(8, float(kSorOmega)).arg(9, lim[0]).arg(10, lim[1]).arg(11, lim[2]);
          kReg.run(*ctx, (L.size[0] + 1) / 2 * L.size[1] * L.size[2]);
        }
    }
    if (l == 0 && P.staticTest >= 0) {
      const double sigma = flowNoiseSigma(I0, P);
      kStaticRes.arg(0, lb.I).arg(1, lb.J).arg(2, mis).arg(3, i32(n));
      kStaticRes.run(*ctx, n);
      boxFilter(mis, tmp, L, n, 3);
      kStaticSel.arg(0, mis).arg(1, v).arg(2, i32(n)).arg(3, float(staticTestThreshold(P, sigma, window)));
      kStaticSel.run(*ctx, n);
    }
    if (l == 0) {
      if (P.symmetricGradient) solve(true);  // the same inverse again, with the confidence of the last tensor
      if (!smoothing) {
        kProject.arg(0, G).arg(1, Ginv).arg(2, v).arg(3, i32(n)).arg(4, int(inPlane));
        kProject.run(*ctx, n);
      }
      conf0 = std::move(conf);
      none0 = std::move(none);
    }
  }
  if (P.medianFilter) {
    Buffer med(*ctx, N * 12);
    runMedian(*ctx, v, none0, conf0, med, I0.size);
    v = std::move(med);
  }
  // Read straight into the result; unsolved and non-finite voxels are then set to 0.
  v.read(*ctx, out.displacementMm.data(), N * 12);
  {
    std::vector<Buffer> pyramidJ;  // the kernels only read the pyramids
    for (LevelBuffers& lb : pyr) pyramidJ.push_back(std::move(lb.J));
    keepPyramid(*ctx, std::move(b), J0, P.levels, std::move(pyramidJ));
  }
  conf0.read(*ctx, out.confidence.data(), N * 4);
  std::vector<int> nh(N);
  none0.read(*ctx, nh.data(), N * 4);
  for (std::size_t i = 0; i < N; ++i) {
    float* u = &out.displacementMm[3 * i];
    if (nh[i]) {
      ++out.unsolved;
      u[0] = u[1] = u[2] = out.confidence[i] = 0.0f;
      continue;
    }
    for (int c = 0; c < 3; ++c) u[c] = std::isfinite(u[c]) ? u[c] : 0.0f;
  }
  return out;
}

} // namespace motiontf::flow
