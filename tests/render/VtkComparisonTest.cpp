// Our colour buffer against VTK's own volume mappers, a renderer no one here
// wrote: plain intensity TF, the same camera (VTK's matrices), the same
// sample distance, on the phantom and on a real Sunnybrook series.
#include "CineLoader.h"
#include "FramePipeline.h"
#include "OpenCLContext.h"
#include "PhantomSimulator.h"
#include "RayCaster.h"
#include "RenderTestSupport.h"
#include "Scene.h"
#include "TestData.h"
#include "VtkPeer.h"

#include <gtest/gtest.h>

using namespace motiontf;
using namespace motiontf::render;

namespace {

tf::TfDesign intensityDesign() {
  tf::TfDesign d;
  d.name = "intensity";
  d.colour = tf::Expression::parse("lut(I)");
  d.opacity = tf::Expression::parse("I");
  d.colourMap = tf::colourMap("rainbow");
  d.curve = tf::OpacityCurve({{0, 0}, {0.2, 0}, {1, 0.5}});
  return d;
}

// Renders both ways from two poses; returns the smallest PSNR.
double compare(const VolumeGrid& gridIn, const std::vector<float>& I, test::VtkMapper mapper, const std::string& what) {
  VolumeGrid grid = gridIn;
  grid.direction = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // VTK renders the index-aligned grid
  const auto d = intensityDesign();
  RenderSettings s;
  s.stepFraction = 0.5;
  const double step = s.stepFraction * std::min({grid.spacingMm[0], grid.spacingMm[1], grid.spacingMm[2]});
  test::VtkVolumeRenderer vtk(grid, I, d, mapper, step, 256, 256);
  RenderInputs in;
  in.grid = grid;
  in.attributes[0] = I;
  double worst = 99;
  for (auto [az, el] : {std::pair{30.0, 25.0}, std::pair{200.0, -15.0}}) {
    const Camera cam = vtk.setOrbit(az, el);
    const std::vector<float> theirs = vtk.render();
    const FrameBuffers ours = ocl::Context::shared() ? raycastOpenCL(d, in, cam, s) : raycastReference(d, in, cam, s);
    double lit = 0;
    for (size_t i = 0; i < theirs.size(); i += 4) lit += theirs[i] + theirs[i + 1] + theirs[i + 2] > 0.05f;
    EXPECT_GT(lit, 0.05 * 256 * 256) << what << ": VTK drew almost nothing";
    const double p = psnrRgb(ours.colour, theirs);
    std::printf("%s, %s, pose %.0f/%.0f: PSNR %.1f dB against VTK (%.0f lit pixels)\n", what.c_str(),
                mapper == test::VtkMapper::FixedPoint ? "vtkFixedPointVolumeRayCastMapper" : "vtkGPUVolumeRayCastMapper", az, el, p, lit);
    if (const char* dump = std::getenv("MOTIONTF_TEST_DUMP")) {
      FrameBuffers v = ours;
      v.colour = theirs;
      test::writePpm(std::string(dump) + "/vtk-" + what + "-" + std::to_string(int(az)) + ".ppm", v);
      test::writePpm(std::string(dump) + "/ours-" + what + "-" + std::to_string(int(az)) + ".ppm", ours);
    }
    worst = std::min(worst, p);
  }
  return worst;
}

// I as the frame pipeline gives it to the ray caster.
std::vector<float> phaseIntensity(const Cine4D& cine, size_t phase) { return render::StudyInputs(cine).volumes(phase, tf::UsesI).attributes[0]; }

} // namespace

TEST(VtkComparison, PhantomMatchesFixedPointMapper) {
  const auto ph = phantom::simulatePhantom(phantom::loadScene("distractors"));
  const auto I = phaseIntensity(ph.image, 0);
  EXPECT_GE(compare(ph.image.geometry().grid(), I, test::VtkMapper::FixedPoint, "distractors phantom"), 30.0);
}

TEST(VtkComparison, RealSeriesMatchesFixedPointMapper) {
  const auto dir = test::sunnybrook("SCD0000101");
  MOTIONTF_REQUIRE_PATH(dir);
  const Cine4D cine = dicom::loadCineFromPath(dir);
  const auto I = phaseIntensity(cine, 0);
  EXPECT_GE(compare(cine.geometry().grid(), I, test::VtkMapper::FixedPoint, "SCD0000101"), 30.0);
}

TEST(VtkComparison, PhantomMatchesGpuMapperOnMesa) {
  const auto ph = phantom::simulatePhantom(phantom::loadScene("distractors"));
  const auto I = phaseIntensity(ph.image, 0);
  EXPECT_GE(compare(ph.image.geometry().grid(), I, test::VtkMapper::Gpu, "distractors phantom"), 30.0);
}
