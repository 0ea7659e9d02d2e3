// Temporal coherence: frame-to-frame flicker of the composed frames on a
// phantom (noisy by default) over the whole cycle, chain of flow on vs off,
// for history lengths 1-6, with the ms per frame each costs; frames made by
// the frame pipeline and composed by its cycle (FrameCycle), as the viewer
// and the command line make them.
//   compose_bench [--scene NAME] [--size N] [--crop HALF_VOXELS] [--out DIR]
// Flicker between consecutive composed frames C(t-1), C(t): the mean over
// RGB and over pixels covered in either frame of |C(t)(p) - C(t-1)(p + r(p))|,
// where r is the reverse of the phantom's *true* motion projected to the
// screen (so tissue that moves is compared with itself, not with its
// neighbour). Every phase is composed from its full history (the cycle is
// periodic).
#include "FramePipeline.h"
#include "HeartModel.h"
#include "MotionEstimation.h"
#include "OpenCLContext.h"
#include "PhantomSimulator.h"
#include "Scene.h"

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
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

// The study cut to the crop: the pipeline then fits its camera to the heart.
Cine4D croppedCine(const Cine4D& c, const Crop& k) {
  CineGeometry g = c.geometry();
  const auto s = g.size;
  g.size[0] = k.nx, g.size[1] = k.ny;
  for (int r = 0; r < 3; ++r)
    g.originMm[size_t(r)] += g.direction[size_t(3 * r)] * double(k.x0) * g.spacingMm[0] + g.direction[size_t(3 * r + 1)] * double(k.y0) * g.spacingMm[1];
  Cine4D o(g);
  for (std::size_t t = 0; t < s[3]; ++t)
    for (std::size_t z = 0; z < s[2]; ++z)
      for (std::size_t y = 0; y < k.ny; ++y)
        std::copy_n(c.phase(t) + (z * s[1] + y + k.y0) * s[0] + k.x0, k.nx, o.phase(t) + (z * k.ny + y) * k.nx);
  o.triggerTimesMs = c.triggerTimesMs, o.triggerTimesPerSliceMs = c.triggerTimesPerSliceMs, o.triggerTimesFromHeader = c.triggerTimesFromHeader;
  o.rrIntervalMs = c.rrIntervalMs, o.studyLabel = c.studyLabel, o.seriesInstanceUid = c.seriesInstanceUid + ".crop";
  return o;
}

MotionField4D croppedField(const MotionField4D& f, const CineGeometry& g, const Crop& k) {
  MotionField4D o(g);
  const auto s = f.geometry.size;
  if (!f.evidence.empty()) o.evidence.assign(g.voxelsPerPhase() * s[3], 0.0f);
  for (std::size_t t = 0; t < s[3]; ++t)
    for (std::size_t z = 0; z < s[2]; ++z)
      for (std::size_t y = 0; y < k.ny; ++y) {
        const std::size_t from = (z * s[1] + y + k.y0) * s[0] + k.x0, to = (z * k.ny + y) * k.nx;
        std::copy_n(f.phase(t) + 3 * from, 3 * k.nx, o.phase(t) + 3 * to);
        if (!f.evidence.empty()) std::copy_n(f.evidenceOf(t) + from, k.nx, o.evidence.data() + t * g.voxelsPerPhase() + to);
      }
  return o;
}

// Flicker and deviation from the raw frame of a whole composed cycle.
struct Coherence {
  double flicker = 0, deviation = 0;
};
Coherence coherence(const std::vector<std::vector<float>>& composed, const std::vector<FrameBuffers>& raw, const std::vector<ReverseBuffer>& trueReverse, int size) {
  const std::size_t T = composed.size();
  Coherence c;
  for (std::size_t t = 0; t < T; ++t) {
    c.flicker += flicker(composed[(t + T - 1) % T], composed[t], trueReverse[(t + T - 1) % T], size, size);
    c.deviation += meanAbs(composed[t], raw[t].colour);
  }
  c.flicker /= double(T), c.deviation /= double(T);
  return c;
}

// The cycle composed from `frames` as given (FrameCycle: the pipeline's compose stage).
std::vector<std::vector<float>> composeCycle(const std::vector<FrameBuffers>& frames, const ComposeSettings& s, double kdeRadius) {
  FrameCycle cycle;
  ComposeSettings cs = s;
  cs.kdeRadiusPx = kdeRadius;
  cycle.reset("bench", frames.size(), cs, Backend::Auto);
  for (std::size_t t = 0; t < frames.size(); ++t) cycle.put(t, frames[t]);
  std::vector<std::vector<float>> out;
  for (std::size_t t = 0; t < frames.size(); ++t) out.push_back(cycle.composeRgba(t));
  return out;
}

} // namespace

int main(int argc, char** argv) {
  int size = 384;
  std::size_t cropHalf = 48;  // voxels: a 134 mm square around the heart (0: the whole field of view)
  std::string scene = "noisy";
  std::filesystem::path out = "docs/compose";
  CLI::App cli{"Flicker with and without the chain of flow, against the phantom's true screen motion"};
  cli.add_option("--size", size, "image size in pixels")->check(CLI::Range(32, 4096))->capture_default_str();
  cli.add_option("--out", out, "where the CSVs and images go")->capture_default_str();
  cli.add_option("--crop", cropHalf, "half-width of the square around the heart, voxels (0: the whole field of view)")->capture_default_str();
  cli.add_option("--scene", scene, "the phantom scene")->capture_default_str();
  CLI11_PARSE(cli, argc, argv);
  std::filesystem::create_directories(out);
  if (!ocl::Context::shared()) {
    std::printf("no OpenCL device: %s\n", ocl::Context::unavailableReason().c_str());
    return 1;
  }
  std::printf("OpenCL: %s\n", ocl::Context::shared()->info().name.c_str());
  const auto ph = phantom::simulatePhantom(phantom::loadScene(scene));
  const auto motion = flow::estimateMotion(ph.image, flow::FlowParams{});
  const Crop crop = cropHalf ? heartCrop(ph, cropHalf) : Crop{0, 0, ph.image.geometry().size[0], ph.image.geometry().size[1]};
  auto cine = std::make_shared<const Cine4D>(croppedCine(ph.image, crop));
  const auto& g = cine->geometry();
  const std::size_t T = g.size[3];
  // Ours: the pipeline on our motion. Truth: the same study on the phantom's motion, for where pixels truly go.
  auto ours = std::make_shared<StudyInputs>(*cine, cine), truthStudy = std::make_shared<StudyInputs>(*cine, cine);
  ours->setMotion(std::make_shared<const MotionField4D>(croppedField(motion.field, g, crop)));
  truthStudy->setMotion(std::make_shared<const MotionField4D>(croppedField(ph.displacement, g, crop)));
  const std::string csvName = scene == "noisy" ? "flicker.csv" : "flicker-" + scene + ".csv";
  std::ofstream csv(out / csvName);
  csv << "design,chain,history,flicker,deviation_from_raw,compose_ms_per_frame\n";
  std::printf("\n## Flicker on the %s phantom (%zu phases, %dx%d, pose 30/25, %zux%zu voxels around the heart)\n\n", scene.c_str(), T, size, size, crop.nx, crop.ny);
  std::printf("| design | chain | history n | flicker (mean abs, 0-1 scale) | vs chain off | deviation from the raw frame | compose ms/frame |\n|---|---|---|---|---|---|---|\n");
  for (const std::string presetName : {"fig3a-intensity", "fig8c-motion-times-intensity"}) {
    const tf::TfDesign design = tf::preset(presetName);
    const Camera cam = orbitCamera(ours->grid(), size, size, 30, 25);
    const View view{design, cam, {}};
    // Every phase cast once: colour + our motion buffer, and the truth's motion buffer.
    FramePipeline pipeline(ours), truthPipeline(truthStudy);
    std::vector<FrameBuffers> frames(T), truth(T);
    double renderMs = 0;
    for (std::size_t t = 0; t < T; ++t) {
      const auto t0 = Clock::now();
      frames[t] = pipeline.raycast(view, t);
      renderMs += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      truth[t] = truthPipeline.raycast(view, t);
    }
    const double kde = pipeline.kdeRadius(cam);
    {
      // How far the covered pixels truly move on screen per frame.
      std::vector<double> m;
      for (std::size_t t = 0; t < T; ++t)
        for (std::size_t p = 0; p < truth[t].opacity.size(); ++p)
          if (truth[t].opacity[p] > 0.05f) m.push_back(std::hypot(truth[t].motion[2 * p], truth[t].motion[2 * p + 1]));
      std::sort(m.begin(), m.end());
      if (!m.empty())
        std::printf("| `%s` | (true screen motion of covered pixels: median %.2f px, 90th percentile %.2f px per frame; KDE window %.1f px) | | | | | |\n",
                    design.opacity.text().c_str(), m[m.size() / 2], m[size_t(0.9 * double(m.size() - 1))], kde);
      // Our motion buffer against the truth's where both are covered.
      std::vector<double> err;
      double ours = 0, truthLen = 0;
      for (std::size_t t = 0; t < T; ++t)
        for (std::size_t p = 0; p < truth[t].opacity.size(); ++p)
          if (truth[t].opacity[p] > 0.05f && frames[t].opacity[p] > 0.05f) {
            const double ex = frames[t].motion[2 * p] - truth[t].motion[2 * p], ey = frames[t].motion[2 * p + 1] - truth[t].motion[2 * p + 1];
            err.push_back(std::hypot(ex, ey));
            ours += std::hypot(frames[t].motion[2 * p], frames[t].motion[2 * p + 1]);
            truthLen += std::hypot(truth[t].motion[2 * p], truth[t].motion[2 * p + 1]);
          }
      std::sort(err.begin(), err.end());
      if (!err.empty())
        std::printf("| `%s` | (our motion buffer against the truth's where both are covered: error median %.2f px, 90th percentile %.2f px; mean length %.2f against %.2f px) | | | | | |\n",
                    design.opacity.text().c_str(), err[err.size() / 2], err[size_t(0.9 * double(err.size() - 1))], ours / double(err.size()), truthLen / double(err.size()));
    }
    std::vector<ReverseBuffer> trueReverse(T);  // from frame t's true motion: lives in frame t+1's pixels
    for (std::size_t t = 0; t < T; ++t) trueReverse[t] = reverseMotion(truth[t], kde, Backend::Auto);
    double offFlicker = 0;
    for (int n = 0; n <= 6; ++n) {  // 0: chain off
      ComposeSettings s;
      s.chain = n > 0;
      s.history = std::max(n, 1);
      FramePipeline p(ours, Backend::Auto, s);
      for (std::size_t t = 0; t < T; ++t) p.composedRgba(view, t);  // casts the cycle
      std::vector<std::vector<float>> composed;
      const auto t0 = Clock::now();
      for (std::size_t t = 0; t < T; ++t) composed.push_back(p.composedRgba(view, t));
      const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count() / double(T);
      const Coherence c = coherence(composed, frames, trueReverse, size);
      if (n == 0) offFlicker = c.flicker;
      std::printf("| `%s` | %s | %s | %.5f | %.2f × | %.5f | %.1f |\n", design.opacity.text().c_str(), n ? "on" : "off", n ? std::to_string(n).c_str() : "–",
                  c.flicker, c.flicker / offFlicker, c.deviation, ms);
      std::fflush(stdout);
      csv << design.opacity.text() << "," << (n ? 1 : 0) << "," << n << "," << c.flicker << "," << c.deviation << "," << ms << "\n";
    }
    auto contrast = [&](const char* what, const char* csvName, auto change, ComposeSettings settings = {}) {
      std::vector<FrameBuffers> f = frames;
      for (std::size_t t = 0; t < T; ++t) change(f[t], t);
      const Coherence c = coherence(composeCycle(f, settings, kde), frames, trueReverse, size);
      std::printf("| `%s` | %s | 4 | %.5f | %.2f × | %.5f | |\n", design.opacity.text().c_str(), what, c.flicker, c.flicker / offFlicker, c.deviation);
      csv << design.opacity.text() << "," << csvName << ",4," << c.flicker << "," << c.deviation << ",\n";
    };
    // For contrast: the same queue blended without following the motion (all
    // vectors 0), and followed with every vector counted once in the reverse
    // scatter (the background's zero vectors diluting the silhouette).
    contrast("blend without motion", "blend-no-motion", [](FrameBuffers& b, std::size_t) { std::fill(b.motion.begin(), b.motion.end(), 0.0f); });
    contrast("on, reverse scatter not weighted by opacity", "unweighted-scatter", [](FrameBuffers& b, std::size_t) { b.opacity.clear(); });
    // And with every step following its vector, also from pixels that show nothing (the hole filling's vectors there).
    ComposeSettings followEmpty;
    followEmpty.holdEmpty = false;
    contrast("on, following vectors from empty pixels too", "follow-empty", [](FrameBuffers&, std::size_t) {}, followEmpty);
    // The ceiling of the compose stage: the same frames followed along the phantom's true motion buffer.
    contrast("on, the phantom's true motion buffer", "true-motion", [&](FrameBuffers& b, std::size_t t) { b.motion = truth[t].motion; });
    std::printf("| `%s` | (ray casting, colour + motion buffers) | | | | | %.1f |\n", design.opacity.text().c_str(), renderMs / double(T));
  }
  std::printf("\nCSV written to %s\n", (out / csvName).c_str());
  return 0;
}
