#pragma once
// VTK's volume mappers as a peer for our ray caster (tests and benchmarks):
// renders an intensity volume with a colour map and opacity curve through
// vtkFixedPointVolumeRayCastMapper or vtkGPUVolumeRayCastMapper offscreen,
// and hands back the camera VTK used, so ours can render the same view.
// Needs an X server (run under xvfb-run).
#include "RayCaster.h"

#include <memory>
#include <string>
#include <vector>

namespace motiontf::test {

enum class VtkMapper { FixedPoint, Gpu };

class VtkVolumeRenderer {
public:
  // `intensity` is x fastest on `grid` (direction ignored: rendered index-aligned at grid.origin).
  VtkVolumeRenderer(const render::VolumeGrid& grid, const std::vector<float>& intensity, const tf::TfDesign& design, VtkMapper mapper,
                    double sampleDistanceMm, int width, int height);
  ~VtkVolumeRenderer();
  // Places VTK's camera as the orbit camera would and returns VTK's own
  // matrices as our Camera (identical view for both renderers).
  render::Camera setOrbit(double azimuthDeg, double elevationDeg);
  // Renders and returns premultiplied RGBA over black (rows bottom-up, alpha 1 where drawn).
  std::vector<float> render();
  void setSampleDistance(double mm);
  double lastRenderMs() const { return lastMs_; }

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  double lastMs_ = 0;
};

} // namespace motiontf::test
