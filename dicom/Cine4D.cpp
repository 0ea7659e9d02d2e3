#include "Cine4D.h"

#include <itkImage.h>

#include <algorithm>

namespace motiontf {

namespace {
itk::SmartPointer<Image4F> allocate(const CineGeometry& g) {
  auto img = Image4F::New();
  Image4F::SizeType size;
  Image4F::SpacingType spacing;
  Image4F::PointType origin;
  Image4F::DirectionType dir;
  dir.SetIdentity();
  for (unsigned d = 0; d < 4; ++d) size[d] = g.size[d];
  for (unsigned d = 0; d < 3; ++d) {
    spacing[d] = g.spacingMm[d];
    origin[d] = g.originMm[d];
    for (unsigned e = 0; e < 3; ++e) dir(d, e) = g.direction[d * 3 + e];
  }
  spacing[3] = 1.0;  // one phase; trigger times are kept beside the image
  origin[3] = 0.0;
  img->SetRegions(Image4F::RegionType(size));
  img->SetSpacing(spacing);
  img->SetOrigin(origin);
  img->SetDirection(dir);
  img->Allocate(true);
  return img;
}
} // namespace

Cine4D::Cine4D() : image_(allocate(CineGeometry{})) {}
Cine4D::Cine4D(const CineGeometry& g) : image_(allocate(g)), geometry_(g) {}
Cine4D::~Cine4D() = default;
Cine4D::Cine4D(Cine4D&&) noexcept = default;
Cine4D& Cine4D::operator=(Cine4D&&) noexcept = default;

Cine4D::Cine4D(const Cine4D& o)
    : triggerTimesMs(o.triggerTimesMs), triggerTimesPerSliceMs(o.triggerTimesPerSliceMs),
      triggerTimesFromHeader(o.triggerTimesFromHeader), rrIntervalMs(o.rrIntervalMs), studyLabel(o.studyLabel),
      seriesInstanceUid(o.seriesInstanceUid), seriesDescription(o.seriesDescription), warnings(o.warnings),
      image_(allocate(o.geometry_)), geometry_(o.geometry_) {
  std::copy_n(o.voxels(), geometry_.voxelsPerPhase() * geometry_.size[3], voxels());
}

Cine4D& Cine4D::operator=(const Cine4D& o) {
  if (this != &o) *this = Cine4D(o);
  return *this;
}

float* Cine4D::voxels() { return image_->GetBufferPointer(); }
const float* Cine4D::voxels() const { return image_->GetBufferPointer(); }

float Cine4D::at(std::size_t x, std::size_t y, std::size_t z, std::size_t t) const {
  const auto& s = geometry_.size;
  return voxels()[((t * s[2] + z) * s[1] + y) * s[0] + x];
}

} // namespace motiontf
