// Temporal coherence: frame-to-frame flicker of the composed frames on the
// noisy phantom over the whole cycle, chain of flow on vs off, for history
// lengths 1-6, with the ms per frame each costs.
//   compose_bench [--size N] [--crop HALF_VOXELS] [--out DIR]
// Flicker between consecutive composed frames C(t-1), C(t): the mean over
// RGB and over pixels covered in either frame of |C(t)(p) - C(t-1)(p + r(p))|,
// where r is the reverse of the phantom's *true* motion projected to the
// screen (so tissue that moves is compared with itself, not with its
// neighbour). Measured over the second pass through the cycle (the queue is
// full by then); phases wrap, so the sequence never breaks.
#include "Attributes.h"
#include "Compose.h"
#include "FrameVolumes.h"
#include "HeartModel.h"
#include "MotionEstimation.h"
#include "OpenCLContext.h"
#include "PhantomSimulator.h"
#include "RayCasterOpenCL.h"
#include "Scene.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

using namespace motiontf;
using namespace motiontf::render;
using Clock = std::chrono::steady_clock;

namespace {

double bilinear(const std::vector<float>& buf, int w, int h, double x, double y, int c) {
  x = std::clamp(x, 0.0, double(w - 1)), y = std::clamp(y, 0.0, double(h - 1));
  const int x0 = std::min(int(x), w - 1), y0 = std::min(int(y), h - 1), x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const double tx = x - x0, ty = y - y0;
  auto at = [&](int px, int py) { return double(buf[4 * size_t(py * w + px) + size_t(c)]); };
  return (1 - ty) * ((1 - tx) * at(x0, y0) + tx * at(x1, y0)) + ty * ((1 - tx) * at(x0, y1) + tx * at(x1, y1));
}

// Mean |cur(p) - prev(p + r(p))| over RGB where either frame is covered.
double flicker(const std::vector<float>& prev, const std::vector<float>& cur, const ReverseBuffer& r, int w, int h) {
  double sum = 0;
  std::size_t n = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t p = size_t(y * w + x);
      const double sx = x + r.r[2 * p], sy = y + r.r[2 * p + 1];
      if (cur[4 * p + 3] < 0.01f && bilinear(prev, w, h, sx, sy, 3) < 0.01) continue;
      for (int c = 0; c < 3; ++c) sum += std::abs(double(cur[4 * p + size_t(c)]) - bilinear(prev, w, h, sx, sy, c));
      n += 3;
    }
  return n ? sum / double(n) : 0;
}

double meanAbs(const std::vector<float>& a, const std::vector<float>& b) {
  double s = 0;
  std::size_t n = 0;
  for (size_t i = 0; i < a.size(); i += 4)
    if (a[i + 3] > 0.01f || b[i + 3] > 0.01f)
      for (int c = 0; c < 3; ++c) s += std::abs(double(a[i + size_t(c)]) - b[i + size_t(c)]), ++n;
  return n ? s / double(n) : 0;
}

// The in-plane box of `half` voxels around the myocardium's centroid (phase 0), all slices.
struct Crop {
  std::size_t x0 = 0, y0 = 0, nx = 0, ny = 0;
};

Crop heartCrop(const phantom::PhantomResult& ph, std::size_t half) {
  const auto& g = ph.image.geometry();
  double sx = 0, sy = 0, n = 0;
  for (std::size_t z = 0; z < g.size[2]; ++z)
    for (std::size_t y = 0; y < g.size[1]; ++y)
      for (std::size_t x = 0; x < g.size[0]; ++x)
        if (ph.labelsOf(0)[(z * g.size[1] + y) * g.size[0] + x] == phantom::Myocardium) sx += double(x), sy += double(y), n += 1;
  Crop c;
  c.nx = std::min(2 * half, g.size[0]), c.ny = std::min(2 * half, g.size[1]);
  c.x0 = std::size_t(std::clamp(sx / n - double(half), 0.0, double(g.size[0] - c.nx)));
  c.y0 = std::size_t(std::clamp(sy / n - double(half), 0.0, double(g.size[1] - c.ny)));
  return c;
}

FrameVolumes cropped(const FrameVolumes& f, const Crop& c) {
  FrameVolumes o;
  o.grid = f.grid;
  o.grid.size[0] = c.nx, o.grid.size[1] = c.ny;
  for (int r = 0; r < 3; ++r)
    o.grid.originMm[size_t(r)] += f.grid.direction[size_t(3 * r)] * double(c.x0) * f.grid.spacingMm[0] + f.grid.direction[size_t(3 * r + 1)] * double(c.y0) * f.grid.spacingMm[1];
  const auto& s = f.grid.size;
  auto copy = [&](const std::vector<float>& in, std::vector<float>& out, int comps) {
    if (in.empty()) return;
    out.resize(c.nx * c.ny * s[2] * size_t(comps));
    for (std::size_t z = 0; z < s[2]; ++z)
      for (std::size_t y = 0; y < c.ny; ++y)
        for (std::size_t x = 0; x < c.nx; ++x)
          for (int k = 0; k < comps; ++k)
            out[((z * c.ny + y) * c.nx + x) * size_t(comps) + size_t(k)] = in[((z * s[1] + y + c.y0) * s[0] + x + c.x0) * size_t(comps) + size_t(k)];
  };
  for (int a = 0; a < 4; ++a) copy(f.attributes[size_t(a)], o.attributes[size_t(a)], 1);
  copy(f.displacementMm, o.displacementMm, 3);
  return o;
}

} // namespace

int main(int argc, char** argv) {
  int size = 384;
  std::size_t cropHalf = 48;  // voxels: a 134 mm square around the heart (0: the whole field of view)
  std::filesystem::path out = "docs/compose";
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--size") && i + 1 < argc) size = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--out") && i + 1 < argc) out = argv[++i];
    else if (!std::strcmp(argv[i], "--crop") && i + 1 < argc) cropHalf = std::size_t(std::atoi(argv[++i]));
  }
  std::filesystem::create_directories(out);
  if (!ocl::Context::shared()) {
    std::printf("no OpenCL device: %s\n", ocl::Context::unavailableReason().c_str());
    return 1;
  }
  std::printf("OpenCL: %s\n", ocl::Context::shared()->info().name.c_str());
  const auto ph = phantom::simulatePhantom(phantom::loadScene("noisy"));
  const auto motion = flow::estimateMotion(ph.image, flow::FlowParams{});
  const auto& g = ph.image.geometry();
  const std::size_t T = g.size[3];
  Attributes attrs(ph.image, [&]() -> const MotionField4D& { return motion.field; });
  const auto scales = studyScales(attrs, T, 15u);
  const Crop crop = cropHalf ? heartCrop(ph, cropHalf) : Crop{0, 0, g.size[0], g.size[1]};
  std::ofstream csv(out / "flicker.csv");
  csv << "design,chain,history,flicker,deviation_from_raw,compose_ms_per_frame\n";
  std::printf("\n## Flicker on the noisy phantom (%zu phases, %dx%d, pose 30/25, %zux%zu voxels around the heart)\n\n", T, size, size, crop.nx, crop.ny);
  std::printf("| design | chain | history n | flicker (mean abs, 0-1 scale) | vs chain off | deviation from the raw frame | compose ms/frame |\n|---|---|---|---|---|---|---|\n");
  for (const std::string presetName : {"fig3a-intensity", "fig8c-motion-times-intensity"}) {
    const tf::TfDesign design = tf::preset(presetName);
    // Render every phase once: colour + our motion buffer, and the truth's motion buffer.
    std::vector<FrameBuffers> frames(T), truth(T);
    OpenCLRayCaster rc, rcTruth;
    Camera cam;
    double renderMs = 0;
    for (std::size_t t = 0; t < T; ++t) {
      const FrameVolumes whole = frameVolumes(attrs, g, t, design.attributes(), scales, &motion.field);
      FrameVolumes fv = cropped(whole, crop);
      cam = orbitCamera(fv.grid, size, size, 30, 25);
      rc.setInputs(design, fv.inputs(), {});
      const auto t0 = Clock::now();
      frames[t] = rc.render(cam);
      renderMs += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      FrameVolumes withTruth = whole;
      withTruth.displacementMm.assign(ph.displacement.phase(t), ph.displacement.phase(t) + g.voxelsPerPhase() * 3);
      fv = cropped(withTruth, crop);
      rcTruth.setInputs(design, fv.inputs(), {});
      truth[t] = rcTruth.render(cam);
    }
    {
      // How far the covered pixels truly move on screen per frame.
      std::vector<double> m;
      for (std::size_t t = 0; t < T; ++t)
        for (std::size_t p = 0; p < truth[t].opacity.size(); ++p)
          if (truth[t].opacity[p] > 0.05f) m.push_back(std::hypot(truth[t].motion[2 * p], truth[t].motion[2 * p + 1]));
      std::sort(m.begin(), m.end());
      if (!m.empty())
        std::printf("| `%s` | (true screen motion of covered pixels: median %.2f px, 90th percentile %.2f px per frame) | | | | | |\n",
                    design.opacity.text().c_str(), m[m.size() / 2], m[size_t(0.9 * double(m.size() - 1))]);
    }
    std::vector<ReverseBuffer> trueReverse(T);  // from frame t's true motion: lives in frame t+1's pixels
    for (std::size_t t = 0; t < T; ++t) trueReverse[t] = reverseMotionOpenCL(truth[t].motion, size, size, 0);
    double offFlicker = 0;
    for (int n = 0; n <= 6; ++n) {  // 0: chain off
      ComposeSettings s;
      s.chain = n > 0;
      s.history = std::max(n, 1);
      Composer comp(s);
      std::vector<float> prev;
      double fl = 0, dev = 0, ms = 0;
      int count = 0;
      for (std::size_t k = 0; k < 2 * T; ++k) {
        const std::size_t t = k % T;
        const auto t0 = Clock::now();
        const std::vector<float> c = comp.push(frames[t], {"noisy", design.key(), "pose30/25", t, T});
        const double dt = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        if (k >= T) {
          fl += flicker(prev, c, trueReverse[(t + T - 1) % T], size, size);
          dev += meanAbs(c, frames[t].colour);
          ms += dt;
          ++count;
        }
        prev = c;
      }
      fl /= count, dev /= count, ms /= count;
      if (n == 0) offFlicker = fl;
      std::printf("| `%s` | %s | %s | %.5f | %.2f × | %.5f | %.1f |\n", design.opacity.text().c_str(), n ? "on" : "off", n ? std::to_string(n).c_str() : "–", fl,
                  fl / offFlicker, dev, ms);
      std::fflush(stdout);
      csv << design.opacity.text() << "," << (n ? 1 : 0) << "," << n << "," << fl << "," << dev << "," << ms << "\n";
    }
    {
      // For contrast: the same queue blended without following the motion (all vectors 0).
      Composer comp(ComposeSettings{});
      std::vector<float> prev;
      double fl = 0, dev = 0;
      int count = 0;
      for (std::size_t k = 0; k < 2 * T; ++k) {
        const std::size_t t = k % T;
        FrameBuffers f = frames[t];
        std::fill(f.motion.begin(), f.motion.end(), 0.0f);
        const std::vector<float> c = comp.push(f, {"noisy", design.key(), "pose30/25", t, T});
        if (k >= T) fl += flicker(prev, c, trueReverse[(t + T - 1) % T], size, size), dev += meanAbs(c, frames[t].colour), ++count;
        prev = c;
      }
      fl /= count, dev /= count;
      std::printf("| `%s` | blend without motion | 4 | %.5f | %.2f × | %.5f | |\n", design.opacity.text().c_str(), fl, fl / offFlicker, dev);
      csv << design.opacity.text() << ",blend-no-motion,4," << fl << "," << dev << ",\n";
    }
    std::printf("| `%s` | (ray casting, colour + motion buffers) | | | | | %.1f |\n", design.opacity.text().c_str(), renderMs / double(T));
  }
  std::printf("\nCSV written to %s\n", (out / "flicker.csv").c_str());
  return 0;
}
