#pragma once
// The loaded cine study: a 4D float image (x = column, y = row, z = slice
// position along the slice normal, t = cardiac phase) in physical space, plus
// what the cycle needs. ITK is only forward-declared here so that widely
// included headers stay cheap to compile; include <itkImage.h> to use image().
#include <itkSmartPointer.h>

#include <array>
#include <cstddef>
#include <string>
#include <vector>

namespace itk {
template <typename TPixel, unsigned int VImageDimension> class Image;
}

namespace motiontf {

using Image4F = itk::Image<float, 4>;

// One 3D grid in physical space, the one grid type of every stage:
// world = origin + direction * (index .* spacing); direction's columns are
// the index axes (orthonormal), row-major; x fastest in memory.
struct Grid3 {
  std::array<std::size_t, 3> size{0, 0, 0};
  std::array<double, 3> spacingMm{1, 1, 1};
  std::array<double, 3> originMm{0, 0, 0};
  std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::size_t count() const { return size[0] * size[1] * size[2]; }
};

// The study: one Grid3 per phase, size[3] phases.
struct CineGeometry {
  std::array<std::size_t, 4> size{0, 0, 0, 0};   // columns, rows, slice positions, phases
  std::array<double, 3> spacingMm{1, 1, 1};       // column spacing, row spacing, slice spacing
  std::array<double, 3> originMm{0, 0, 0};        // centre of the first voxel, patient LPS (DICOM) coordinates
  std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1}; // row-major 3x3: columns of the matrix are the axes
  std::size_t voxelsPerPhase() const { return size[0] * size[1] * size[2]; }
  Grid3 grid() const { return {{size[0], size[1], size[2]}, spacingMm, originMm, direction}; }
};

class Cine4D {
public:
  Cine4D();
  ~Cine4D();
  Cine4D(const Cine4D&);
  Cine4D& operator=(const Cine4D&);
  Cine4D(Cine4D&&) noexcept;
  Cine4D& operator=(Cine4D&&) noexcept;

  // Allocates a zero image with the given geometry.
  explicit Cine4D(const CineGeometry& geometry);

  Image4F* image() const { return image_.GetPointer(); }
  const CineGeometry& geometry() const { return geometry_; }
  // Contiguous voxels, x fastest, then y, z, t.
  float* voxels();
  const float* voxels() const;
  float* phase(std::size_t t) { return voxels() + t * geometry_.voxelsPerPhase(); }
  const float* phase(std::size_t t) const { return voxels() + t * geometry_.voxelsPerPhase(); }
  float at(std::size_t x, std::size_t y, std::size_t z, std::size_t t) const;

  // Per phase: the mean over slice positions of the trigger time (ms after the R wave).
  std::vector<double> triggerTimesMs;
  // [slice position][phase]: real series trigger each slice on its own beat.
  std::vector<std::vector<double>> triggerTimesPerSliceMs;
  bool triggerTimesFromHeader = false;   // false: phases ordered by Instance Number
  double rrIntervalMs = 0;               // estimated cycle length, 0 when unknown

  std::string studyLabel;                // pseudonym, never patient identity
  std::string seriesInstanceUid;         // key for caches
  std::string seriesDescription;
  std::vector<std::string> warnings;

private:
  itk::SmartPointer<Image4F> image_;
  CineGeometry geometry_;
};

} // namespace motiontf
