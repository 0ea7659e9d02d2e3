// Our 4D voxels against dcm2niix's NIfTI of the same series (read with ITK's
// NIfTI reader): every voxel, mapped through physical space, so axis order,
// flips and the LPS/RAS convention of either side cannot hide an error.
#include "CineLoader.h"
#include "TestData.h"

#include <gtest/gtest.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkNiftiImageIO.h>
#include <vnl/vnl_inverse.h>

#include <cmath>

using namespace motiontf;
using namespace motiontf::test;
namespace fs = std::filesystem;

namespace {

using NiftiImage = itk::Image<float, 4>;

void crossCheck(const std::string& id, size_t positions) {
  const fs::path dir = sunnybrook(id);
  if (!fs::exists(dir)) GTEST_SKIP() << "real data not found at " << dir;
  ASSERT_TRUE(fs::exists(MOTIONTF_DCM2NIIX)) << "dcm2niix (Debian package dcm2niix) is needed";
  ScratchDir out;
  auto [rc, log] = runCommand(std::string(MOTIONTF_DCM2NIIX) + " -z n -b n -f peer -o " + shellQuote(out.path.string()) + " " +
                              shellQuote(dir.string()) + " 2>&1");
  ASSERT_EQ(rc, 0) << log;
  ASSERT_TRUE(fs::exists(out.path / "peer.nii")) << log;

  auto reader = itk::ImageFileReader<NiftiImage>::New();
  reader->SetImageIO(itk::NiftiImageIO::New());
  reader->SetFileName((out.path / "peer.nii").string());
  reader->Update();
  NiftiImage* peer = reader->GetOutput();
  const auto psize = peer->GetLargestPossibleRegion().GetSize();
  ASSERT_EQ(psize[0] * psize[1] * psize[2], 256u * 256u * positions);
  ASSERT_EQ(psize[3], 20u);

  Cine4D cine = dicom::loadCineFromPath(dir);
  const auto& g = cine.geometry();

  // Peer: physical = origin + D * diag(spacing) * index (ITK, LPS, 3D part).
  vnl_matrix<double> A(3, 3);
  for (unsigned r = 0; r < 3; ++r)
    for (unsigned c = 0; c < 3; ++c) A(r, c) = peer->GetDirection()(r, c) * peer->GetSpacing()[c];
  const vnl_matrix<double> Ainv = vnl_inverse(A);
  const auto po = peer->GetOrigin();

  size_t compared = 0, unequal = 0, offGrid = 0;
  for (size_t z = 0; z < g.size[2]; ++z)
    for (size_t y = 0; y < g.size[1]; ++y)
      for (size_t x = 0; x < g.size[0]; ++x) {
        double p[3];
        for (int d = 0; d < 3; ++d)
          p[d] = g.originMm[size_t(d)] + g.direction[size_t(d) * 3 + 0] * g.spacingMm[0] * double(x) +
                 g.direction[size_t(d) * 3 + 1] * g.spacingMm[1] * double(y) + g.direction[size_t(d) * 3 + 2] * g.spacingMm[2] * double(z);
        NiftiImage::IndexType idx;
        for (unsigned r = 0; r < 3; ++r) {
          double c = 0;
          for (unsigned k = 0; k < 3; ++k) c += Ainv(r, k) * (p[k] - po[k]);
          // Both sides place voxel centres on the same grid: the index is integral.
          if (std::abs(c - std::round(c)) > 0.01) ++offGrid;
          idx[r] = long(std::lround(c));
        }
        for (size_t t = 0; t < g.size[3]; ++t) {
          idx[3] = long(t);
          ++compared;
          if (peer->GetPixel(idx) != cine.at(x, y, z, t)) ++unequal;
        }
      }
  EXPECT_EQ(compared, 256u * 256u * positions * 20u);
  EXPECT_EQ(offGrid, 0u);
  EXPECT_EQ(unequal, 0u) << "of " << compared << " voxels";
}

} // namespace

TEST(Dcm2niixCrossCheck, SCD0000101) { crossCheck("SCD0000101", 12); }
TEST(Dcm2niixCrossCheck, SCD0000301) { crossCheck("SCD0000301", 10); }
