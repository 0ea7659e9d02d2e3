// The odd real files of ../shared/data: each is read correctly (pixels equal
// to what GDCM, through ITK, decodes: a peer no one here wrote) or refused by
// name with its reason.
#include "CineLoader.h"
#include "DicomScanner.h"
#include "TestData.h"

#include <gtest/gtest.h>
#include <itkGDCMImageIO.h>
#include <itkImage.h>
#include <itkImageFileReader.h>

using namespace motiontf;
using namespace motiontf::dicom;
using namespace motiontf::test;
namespace fs = std::filesystem;

namespace {

std::vector<float> gdcmPixels(const fs::path& file) {
  using Img = itk::Image<float, 2>;
  auto reader = itk::ImageFileReader<Img>::New();
  reader->SetImageIO(itk::GDCMImageIO::New());
  reader->SetFileName(file.string());
  reader->Update();
  const Img* img = reader->GetOutput();
  const size_t n = img->GetLargestPossibleRegion().GetNumberOfPixels();
  return std::vector<float>(img->GetBufferPointer(), img->GetBufferPointer() + n);
}

std::vector<float> ours(const fs::path& file) {
  FileScan f = scanFile(file);
  EXPECT_FALSE(f.problem) << file << " " << (f.problem ? f.problem->reason : "");
  if (f.problem || f.images.empty()) return {};
  return readFrame(f.images.front());
}

std::string refusal(const fs::path& file) {
  FileScan f = scanFile(file);
  return f.problem ? f.problem->reason : "(accepted)";
}

} // namespace

class OddReadable : public ::testing::TestWithParam<std::string> {};

TEST_P(OddReadable, PixelsEqualGdcm) {
  const fs::path file = pydicomFiles() / GetParam();
  MOTIONTF_REQUIRE_PATH(file);
  auto a = ours(file);
  auto b = gdcmPixels(file);
  ASSERT_EQ(a.size(), b.size());
  size_t unequal = 0;
  for (size_t i = 0; i < a.size(); ++i) unequal += a[i] != b[i];
  EXPECT_EQ(unequal, 0u);
}

// Same 64 x 64 MR in five encodings, plus a 12-bit JPEG and a deflated file.
INSTANTIATE_TEST_SUITE_P(Pydicom, OddReadable,
                         ::testing::Values("MR_small.dcm", "MR_small_implicit.dcm", "MR_small_bigendian.dcm", "MR_small_RLE.dcm",
                                           "MR_small_jpeg_ls_lossless.dcm", "MR_small_padded.dcm", "JPGExtended.dcm", "image_dfl.dcm"),
                         [](const auto& info) {
                           std::string s = info.param;
                           for (auto& c : s)
                             if (!isalnum(static_cast<unsigned char>(c))) c = '_';
                           return s;
                         });

TEST(OddFiles, AllMRSmallEncodingsDecodeToTheSamePixels) {
  MOTIONTF_REQUIRE_PATH(pydicomFiles());
  auto ref = ours(pydicomFiles() / "MR_small.dcm");
  ASSERT_EQ(ref.size(), 64u * 64u);
  for (const char* f : {"MR_small_implicit.dcm", "MR_small_bigendian.dcm", "MR_small_RLE.dcm", "MR_small_jpeg_ls_lossless.dcm", "MR_small_padded.dcm"})
    EXPECT_EQ(ours(pydicomFiles() / f), ref) << f;
}

TEST(OddFiles, RescaleSlopeAndInterceptAreApplied) {
  const fs::path file = nibabelFiles() / "decimal_rescale.dcm";
  MOTIONTF_REQUIRE_PATH(file);
  FileScan f = scanFile(file);
  ASSERT_FALSE(f.problem);
  EXPECT_DOUBLE_EQ(f.images[0].rescaleSlope, 2.0);
  EXPECT_DOUBLE_EQ(f.images[0].rescaleIntercept, -4096.0);
  EXPECT_EQ(f.images[0].sopClassUid, "1.2.840.10008.5.1.4.1.1.4");  // from the file meta: the data set lacks it
  auto a = readFrame(f.images[0]);
  auto b = gdcmPixels(file);
  ASSERT_EQ(a.size(), 96u * 128u);
  EXPECT_EQ(a, b);
  EXPECT_LT(*std::min_element(a.begin(), a.end()), 0.0f);  // an unsigned reading would never go negative
  // The scan itself refuses it as a series: it has no Series Instance UID.
  auto scan = scanPath(file);
  ASSERT_EQ(scan.problems.size(), 1u);
  EXPECT_NE(scan.problems[0].reason.find("Series Instance UID"), std::string::npos);
}

TEST(OddFiles, UnusableFilesAreRefusedWithTheReason) {
  MOTIONTF_REQUIRE_PATH(pydicomFiles());
  EXPECT_NE(refusal(pydicomFiles() / "MR_small_jp2klossless.dcm").find("JPEG 2000"), std::string::npos);
  EXPECT_NE(refusal(pydicomFiles() / "MR_truncated.dcm").find("truncated"), std::string::npos) << refusal(pydicomFiles() / "MR_truncated.dcm");
  EXPECT_NE(refusal(pydicomFiles() / "no_meta.dcm").find("stray byte"), std::string::npos);
  // Junk group 0001 elements and no transfer syntax: DCMTK's parse finds no
  // image geometry in it, and the refusal says what is missing.
  EXPECT_NE(refusal(pydicomFiles() / "meta_missing_tsyntax.dcm").find("Rows"), std::string::npos)
      << refusal(pydicomFiles() / "meta_missing_tsyntax.dcm");
  EXPECT_NE(refusal(pydicomFiles() / "README.txt").find("not a DICOM file"), std::string::npos);
  MOTIONTF_REQUIRE_PATH(nibabelFiles());
  EXPECT_NE(refusal(nibabelFiles() / "slicethickness_empty_string.dcm").find("JPEG 2000"), std::string::npos);
  EXPECT_NE(refusal(nibabelFiles() / "philips_mprage.dcm.gz").find("gzip"), std::string::npos);
}

TEST(OddFiles, EveryDicomdirVariantIsSkippedNeverCrashes) {
  const fs::path dir = pydicomFiles() / "dicomdirtests";
  MOTIONTF_REQUIRE_PATH(dir);
  for (const char* f : {"DICOMDIR", "DICOMDIR-bigEnd", "DICOMDIR-implicit", "DICOMDIR-nooffset", "DICOMDIR-reordered",
                        "DICOMDIR-nopatient", "DICOMDIR-empty.dcm"}) {
    FileScan s = scanFile(dir / f);
    EXPECT_TRUE(s.isDicomDir) << f << ": " << (s.problem ? s.problem->reason : "");
  }
  auto scan = scanPath(dir);
  EXPECT_EQ(scan.skipped.size(), 7u);
  size_t images = 0;
  for (const auto& s : scan.series) images += s.images.size();
  EXPECT_EQ(images, 31u);  // the files the DICOMDIRs list, found by the scan itself
  EXPECT_EQ(scan.bestCine(), nullptr);
  EXPECT_NE(explainNoCine(scan).find("none is a usable cine stack"), std::string::npos);
}

TEST(OddFiles, EnhancedMultiFramePhilipsIsParsedAndRefusedAsNotCine) {
  const fs::path gz = nibabelFiles() / "philips_mprage.dcm.gz";
  MOTIONTF_REQUIRE_PATH(gz);
  ScratchDir dir;
  auto [rc, _] = runCommand("gzip -dc " + shellQuote(gz.string()) + " > " + shellQuote((dir.path / "mprage.dcm").string()));
  ASSERT_EQ(rc, 0);
  auto scan = scanPath(dir.path);
  ASSERT_EQ(scan.series.size(), 1u);
  const auto& s = scan.series[0];
  EXPECT_EQ(s.sopClassName, "EnhancedMRImageStorage");
  EXPECT_EQ(s.images.size(), 176u);  // one record per frame, from the functional groups
  EXPECT_EQ(s.layout.slicePositions, 176);
  EXPECT_EQ(s.layout.phases, 1);
  EXPECT_FALSE(s.layout.usable);
  EXPECT_NE(s.layout.problem.find("static volume"), std::string::npos) << s.layout.problem;
}

TEST(OddFiles, WholeSharedDataTreeScansWithoutCrash) {
  MOTIONTF_REQUIRE_PATH(sharedData());
  auto scan = scanPath(sharedData());
  EXPECT_GT(scan.filesExamined, 500u);
  ASSERT_NE(scan.bestCine(), nullptr);
  for (const auto& p : scan.problems) EXPECT_FALSE(p.reason.empty()) << p.path;
}
