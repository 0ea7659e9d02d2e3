#include "MotionFieldIO.h"

#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkVector.h>

namespace motiontf {

void writeDisplacementMha(const MotionField4D& f, std::size_t t, const std::filesystem::path& path) {
  using VecImage = itk::Image<itk::Vector<float, 3>, 3>;
  auto img = VecImage::New();
  VecImage::SizeType size;
  VecImage::SpacingType sp;
  VecImage::PointType origin;
  VecImage::DirectionType dir;
  const auto& g = f.geometry;
  for (unsigned d = 0; d < 3; ++d) {
    size[d] = g.size[d];
    sp[d] = g.spacingMm[d];
    origin[d] = g.originMm[d];
    for (unsigned e = 0; e < 3; ++e) dir(d, e) = g.direction[d * 3 + e];
  }
  img->SetRegions(VecImage::RegionType(size));
  img->SetSpacing(sp);
  img->SetOrigin(origin);
  img->SetDirection(dir);
  img->Allocate();
  const float* src = f.phase(t);
  for (std::size_t i = 0; i < g.voxelsPerPhase(); ++i)
    for (unsigned k = 0; k < 3; ++k) img->GetBufferPointer()[i][k] = src[3 * i + k];
  auto w = itk::ImageFileWriter<VecImage>::New();
  w->SetInput(img);
  w->SetFileName(path.string());
  w->SetUseCompression(true);
  w->Update();
}

void writeScreenMotionMha(const float* xy, std::size_t width, std::size_t height, const std::filesystem::path& path) {
  using Image = itk::Image<itk::Vector<float, 2>, 2>;
  auto img = Image::New();
  Image::SizeType size;
  size[0] = width, size[1] = height;
  img->SetRegions(Image::RegionType(size));
  img->Allocate();
  for (std::size_t i = 0; i < width * height; ++i)
    for (unsigned k = 0; k < 2; ++k) img->GetBufferPointer()[i][k] = xy[2 * i + k];
  auto w = itk::ImageFileWriter<Image>::New();
  w->SetInput(img);
  w->SetFileName(path.string());
  w->Update();
}

} // namespace motiontf
