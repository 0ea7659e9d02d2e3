#include "VtkPeer.h"

#include <vtkCamera.h>
#include <vtkColorTransferFunction.h>
#include <vtkFixedPointVolumeRayCastMapper.h>
#include <vtkFloatArray.h>
#include <vtkGPUVolumeRayCastMapper.h>
#include <vtkImageData.h>
#include <vtkMatrix4x4.h>
#include <vtkNew.h>
#include <vtkPiecewiseFunction.h>
#include <vtkPointData.h>
#include <vtkRenderWindow.h>
#include <vtkRenderer.h>
#include <vtkSmartPointer.h>
#include <vtkUnsignedCharArray.h>
#include <vtkVolume.h>
#include <vtkVolumeProperty.h>

#include <chrono>
#include <cmath>

namespace motiontf::test {

struct VtkVolumeRenderer::Impl {
  render::VolumeGrid grid;
  std::vector<float> data;
  int width, height;
  vtkNew<vtkImageData> image;
  vtkSmartPointer<vtkVolumeMapper> mapper;
  vtkNew<vtkVolume> volume;
  vtkNew<vtkVolumeProperty> property;
  vtkNew<vtkColorTransferFunction> colour;
  vtkNew<vtkPiecewiseFunction> opacity;
  vtkNew<vtkRenderer> renderer;
  vtkNew<vtkRenderWindow> window;
};

VtkVolumeRenderer::VtkVolumeRenderer(const render::VolumeGrid& grid, const std::vector<float>& intensity, const tf::TfDesign& design, VtkMapper which,
                                     double sampleDistanceMm, int width, int height)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.grid = grid;
  m.grid.direction = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  m.data = intensity;
  m.width = width, m.height = height;
  m.image->SetDimensions(int(grid.size[0]), int(grid.size[1]), int(grid.size[2]));
  m.image->SetSpacing(grid.spacingMm.data());
  m.image->SetOrigin(grid.originMm.data());
  vtkNew<vtkFloatArray> arr;
  arr->SetNumberOfComponents(1);
  arr->SetArray(m.data.data(), vtkIdType(m.data.size()), 1);  // zero copy; m.data outlives the image
  m.image->GetPointData()->SetScalars(arr);
  for (const auto& p : design.colourMap.points()) m.colour->AddRGBPoint(p[0], p[1], p[2], p[3]);
  for (const auto& p : design.curve.points()) m.opacity->AddPoint(p.first, p.second);
  m.property->SetColor(m.colour);
  m.property->SetScalarOpacity(m.opacity);
  m.property->SetInterpolationTypeToLinear();
  m.property->ShadeOff();
  m.property->SetScalarOpacityUnitDistance(1.0);
  if (which == VtkMapper::FixedPoint) {
    vtkNew<vtkFixedPointVolumeRayCastMapper> fp;
    fp->SetSampleDistance(sampleDistanceMm);
    fp->SetInteractiveSampleDistance(sampleDistanceMm);
    fp->SetImageSampleDistance(1.0);
    fp->SetAutoAdjustSampleDistances(0);
    fp->SetNumberOfThreads(2);
    m.mapper = fp;
  } else {
    vtkNew<vtkGPUVolumeRayCastMapper> gpu;
    gpu->SetSampleDistance(float(sampleDistanceMm));
    gpu->SetAutoAdjustSampleDistances(0);
    gpu->SetUseJittering(0);
    m.mapper = gpu;
  }
  m.mapper->SetInputData(m.image);
  m.mapper->SetBlendModeToComposite();
  m.volume->SetMapper(m.mapper);
  m.volume->SetProperty(m.property);
  m.renderer->AddVolume(m.volume);
  m.renderer->SetBackground(0, 0, 0);
  m.window->SetOffScreenRendering(1);
  m.window->SetSize(width, height);
  m.window->AddRenderer(m.renderer);
  m.window->SetMultiSamples(0);
}

VtkVolumeRenderer::~VtkVolumeRenderer() = default;

render::Camera VtkVolumeRenderer::setOrbit(double azimuthDeg, double elevationDeg) {
  Impl& m = *impl_;
  // Place VTK's camera where orbitCamera puts ours, then read VTK's matrices back.
  const render::Camera ours = render::orbitCamera(m.grid, m.width, m.height, azimuthDeg, elevationDeg, true);
  const auto& V = ours.view;
  // Eye = -R^T t; forward = -(third row); up = second row.
  double eye[3];
  for (int i = 0; i < 3; ++i) eye[i] = -(V[size_t(i)] * V[3] + V[size_t(4 + i)] * V[7] + V[size_t(8 + i)] * V[11]);
  double centre[3];
  for (int d = 0; d < 3; ++d)
    centre[d] = m.grid.originMm[size_t(d)] + 0.5 * double(m.grid.size[size_t(d)] > 1 ? m.grid.size[size_t(d)] - 1 : 1) * m.grid.spacingMm[size_t(d)] *
                                                 (m.grid.size[size_t(d)] > 1 ? 1 : 0);
  vtkCamera* cam = m.renderer->GetActiveCamera();
  cam->SetPosition(eye);
  cam->SetFocalPoint(centre);
  cam->SetViewUp(V[4], V[5], V[6]);
  cam->SetViewAngle(30);
  // Clipping range as ours: near/far from the projection's z row.
  const double A = ours.projection[10], B = ours.projection[11];
  cam->SetClippingRange(B / (A - 1), B / (A + 1));
  render::Camera out;
  out.width = m.width, out.height = m.height;
  vtkMatrix4x4* view = cam->GetViewTransformMatrix();
  vtkMatrix4x4* proj = cam->GetProjectionTransformMatrix(double(m.width) / m.height, -1, 1);
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) out.view[size_t(4 * i + j)] = view->GetElement(i, j), out.projection[size_t(4 * i + j)] = proj->GetElement(i, j);
  return out;
}

void VtkVolumeRenderer::setSampleDistance(double mm) {
  if (auto* fp = vtkFixedPointVolumeRayCastMapper::SafeDownCast(impl_->mapper)) {
    fp->SetSampleDistance(float(mm));
    fp->SetInteractiveSampleDistance(float(mm));
  } else if (auto* gpu = vtkGPUVolumeRayCastMapper::SafeDownCast(impl_->mapper)) {
    gpu->SetSampleDistance(float(mm));
  }
}

std::vector<float> VtkVolumeRenderer::render() {
  Impl& m = *impl_;
  const auto t0 = std::chrono::steady_clock::now();
  m.window->Render();
  lastMs_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  vtkNew<vtkUnsignedCharArray> px;
  m.window->GetRGBACharPixelData(0, 0, m.width - 1, m.height - 1, 0, px);  // back buffer, bottom row first
  std::vector<float> out(size_t(m.width) * size_t(m.height) * 4);
  for (std::size_t i = 0; i < out.size() / 4; ++i) {
    for (int c = 0; c < 3; ++c) out[4 * i + size_t(c)] = float(px->GetValue(vtkIdType(4 * i + size_t(c)))) / 255.0f;
    out[4 * i + 3] = 1.0f;
  }
  return out;
}

} // namespace motiontf::test
