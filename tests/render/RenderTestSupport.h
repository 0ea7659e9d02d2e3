#pragma once
// Volumes for the render tests: a phantom phase with every attribute, its
// true motion and labels; a Gaussian blob with a known translation.
#include "Attributes.h"
#include "FramePipeline.h"
#include "HeartModel.h"
#include "PhantomSimulator.h"
#include "Scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

namespace motiontf::test {

using render::FrameVolumes;

inline FrameVolumes phantomFrameVolumes(const std::string& sceneJson, std::size_t phase) {
  auto ph = std::make_shared<const phantom::PhantomResult>(phantom::simulatePhantom(phantom::parseScene(sceneJson, "test-scene.json")));
  render::StudyInputs study(ph->image, ph);
  study.setMotion(std::shared_ptr<const MotionField4D>(ph, &ph->displacement));
  study.setLabels([ph](std::size_t t) { return ph->labelsOf(t); }, phantom::Myocardium);
  return study.volumes(phase, kAllAttributes);
}

// A Gaussian blob (sigma 5 mm) displaced by `offsetMm` from the grid centre,
// every voxel moving by `motionMm`; only I is given.
inline FrameVolumes blobVolumes(const std::array<double, 3>& offsetMm, const std::array<double, 3>& motionMm) {
  FrameVolumes f;
  f.grid.size = {48, 48, 20};
  f.grid.spacingMm = {1.5, 1.5, 3.0};
  f.grid.originMm = {-10, 20, -5};
  const auto& s = f.grid.size;
  const auto& h = f.grid.spacingMm;
  f.attributes[0].resize(f.grid.count());
  f.displacementMm.resize(3 * f.grid.count());
  for (std::size_t z = 0; z < s[2]; ++z)
    for (std::size_t y = 0; y < s[1]; ++y)
      for (std::size_t x = 0; x < s[0]; ++x) {
        const double p[3] = {double(x) * h[0], double(y) * h[1], double(z) * h[2]};
        double r2 = 0;
        for (int d = 0; d < 3; ++d) {
          const double c = 0.5 * double(s[size_t(d)] - 1) * h[size_t(d)] + offsetMm[size_t(d)];
          r2 += (p[d] - c) * (p[d] - c);
        }
        const std::size_t i = (z * s[1] + y) * s[0] + x;
        f.attributes[0][i] = float(std::exp(-r2 / (2 * 25.0)));
        for (int d = 0; d < 3; ++d) f.displacementMm[3 * i + size_t(d)] = float(motionMm[size_t(d)]);
      }
  return f;
}

// Slice z of a frame as a one-slice volume.
inline FrameVolumes sliceOf(const FrameVolumes& f, std::size_t z) {
  FrameVolumes o;
  o.grid = f.grid;
  o.grid.size[2] = 1;
  for (int r = 0; r < 3; ++r) o.grid.originMm[size_t(r)] += f.grid.direction[size_t(3 * r + 2)] * double(z) * f.grid.spacingMm[2];
  const std::size_t n = f.grid.size[0] * f.grid.size[1];
  for (std::size_t a = 0; a < kAttributeCount; ++a)
    if (!f.attributes[size_t(a)].empty()) o.attributes[size_t(a)].assign(f.attributes[size_t(a)].begin() + long(z * n), f.attributes[size_t(a)].begin() + long((z + 1) * n));
  if (!f.displacementMm.empty()) o.displacementMm.assign(f.displacementMm.begin() + long(3 * z * n), f.displacementMm.begin() + long(3 * (z + 1) * n));
  return o;
}

// Writes a colour buffer (premultiplied RGBA over black) as binary PPM, top row first.
inline void writePpm(const std::string& path, const render::FrameBuffers& b) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return;
  std::fprintf(f, "P6\n%d %d\n255\n", b.width, b.height);
  for (int y = b.height - 1; y >= 0; --y)
    for (int x = 0; x < b.width; ++x)
      for (int c = 0; c < 3; ++c) std::fputc(int(std::lround(255 * std::clamp(b.colour[4 * size_t(y * b.width + x) + size_t(c)], 0.0f, 1.0f))), f);
  std::fclose(f);
}

} // namespace motiontf::test
