#pragma once
// The Raycast stage (paper §5.1): front-to-back compositing with the under
// operator of a TF design over the attribute volumes, writing per pixel the
// colour buffer (premultiplied RGBA) and the motion buffer (the 3D motion
// sampled along the ray, composited with the same opacity weights and
// projected to screen space, in pixels per frame). Two implementations of the
// same steps:
//   RayCasterOpenCL.cpp + resources/kernels/raycast.cl (float; the design's
//                         expressions compiled into the kernel)
//   RayCasterReference.cpp                               (double, plain loops)
#include "Cine4D.h"
#include "TfDesign.h"

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace motiontf::render {

// The volume's grid in world (patient, mm) space (Cine4D.h).
using VolumeGrid = Grid3;

// What one frame reads. Attribute volumes are normalised to [0,1], x
// fastest; only those the design names (and I when shading) are needed.
struct RenderInputs {
  VolumeGrid grid;
  std::array<std::span<const float>, kAttributeCount> attributes;  // I, gI, mu, gmu, ev
  std::span<const float> displacementMm;             // 3 per voxel (this phase -> next); empty: motion buffer is 0
  std::span<const std::uint8_t> labels;              // optional: per-pixel opacity share of `heartLabel`
  std::uint8_t heartLabel = 1;
};

// OpenGL conventions: view maps world to eye, projection eye to clip (as
// vtkCamera's matrices); both row-major. Pixel (0,0) is the bottom-left.
struct Camera {
  std::array<double, 16> view{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  std::array<double, 16> projection{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  int width = 0, height = 0;
};

// A camera looking at the grid's centre from `azimuthDeg` / `elevationDeg`
// (degrees about the world's z and x axes), the whole volume in view.
Camera orbitCamera(const VolumeGrid& grid, int width, int height, double azimuthDeg, double elevationDeg, bool perspective = true);

// The same camera for an output of another size: the vertical field of
// view (or parallel scale) is kept, the horizontal follows the new aspect.
Camera resizedCamera(const Camera& cam, int width, int height);

// Screen pixels per mm of world length along the camera's right axis at
// `pointMm` (the scale a ruler drawn at that depth has; NaN when the point
// is behind the camera).
double pixelsPerMm(const Camera& cam, const std::array<double, 3>& pointMm);
// The grid's centre in world mm.
std::array<double, 3> gridCentre(const VolumeGrid& grid);

enum class Classification { Post, Pre };

struct RenderSettings {
  double stepFraction = 0.5;            // step = this x the smallest spacing
  Classification classification = Classification::Post;
  bool shading = false;                 // gradient-based Phong on I (headlight)
  double opacityUnitMm = 1.0;           // the curve's opacity is per this length (as VTK's scalar opacity unit distance)
  double earlyTermination = 0.99;       // stop once accumulated opacity reaches this (1: never)
  bool emptySpaceSkipping = true;       // skip blocks whose opacity interval is 0 (exact: same image)
  void validate() const;                // throws std::invalid_argument naming the field
};

struct FrameBuffers {
  int width = 0, height = 0;
  std::vector<float> colour;            // premultiplied RGBA per pixel, rows bottom-up
  std::vector<float> motion;            // 2 per pixel: screen-space motion in pixels per frame
  std::vector<float> opacity;           // total composited opacity per pixel (= colour alpha)
  std::vector<float> labelOpacity;      // per pixel: composited opacity from voxels labelled heartLabel (when labels given)
};

// Refuses (std::invalid_argument, one sentence) a design that reads an
// attribute the inputs do not hold, inputs whose sizes do not match the
// grid, and cameras with no pixels beyond 16384 per side.
void checkInputs(const tf::TfDesign& design, const RenderInputs& in, const Camera& cam, const RenderSettings& s);

FrameBuffers raycastReference(const tf::TfDesign& design, const RenderInputs& in, const Camera& cam, const RenderSettings& s);
FrameBuffers raycastOpenCL(const tf::TfDesign& design, const RenderInputs& in, const Camera& cam, const RenderSettings& s);

// The OpenCL C source generated for a design (for inspection and tests).
std::string raycastKernelSource(const tf::TfDesign& design);

// PSNR in dB between two RGBA buffers' RGB (values in [0,1]); 99 when equal,
// 0 where either holds a value that is not finite (no picture to compare).
double psnrRgb(const std::vector<float>& a, const std::vector<float>& b);

} // namespace motiontf::render
