// Series written with DCMTK in the ways scanners write them, loaded back:
// geometry and voxels must come back exactly.
#include "CineLoader.h"
#include "SyntheticSeries.h"
#include "TestData.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dctk.h>
#include <gtest/gtest.h>
#include <itkImage.h>

#include <cmath>
#include <fstream>

using namespace motiontf;
using namespace motiontf::dicom;
using namespace motiontf::test;
namespace fs = std::filesystem;

namespace {

// DS values carry at most 16 characters: geometry survives to ~1e-6 mm.
constexpr double kGeomTol = 1e-5;

void expectSameCine(const Cine4D& expected, const Cine4D& got, bool checkTrigger = true) {
  const auto &a = expected.geometry(), &b = got.geometry();
  ASSERT_EQ(a.size, b.size);
  for (int d = 0; d < 3; ++d) {
    EXPECT_NEAR(a.spacingMm[size_t(d)], b.spacingMm[size_t(d)], kGeomTol) << "spacing " << d;
    EXPECT_NEAR(a.originMm[size_t(d)], b.originMm[size_t(d)], kGeomTol) << "origin " << d;
  }
  for (int k = 0; k < 9; ++k) EXPECT_NEAR(a.direction[size_t(k)], b.direction[size_t(k)], kGeomTol) << "direction " << k;
  const size_t n = a.voxelsPerPhase() * a.size[3];
  size_t mismatches = 0;
  for (size_t i = 0; i < n; ++i) mismatches += expected.voxels()[i] != got.voxels()[i];
  EXPECT_EQ(mismatches, 0u);
  if (checkTrigger) {
    ASSERT_EQ(got.triggerTimesPerSliceMs.size(), a.size[2]);
    for (size_t z = 0; z < a.size[2]; ++z)
      for (size_t t = 0; t < a.size[3]; ++t)
        EXPECT_NEAR(got.triggerTimesPerSliceMs[z][t], expected.triggerTimesPerSliceMs[z][t], 1e-6);
  }
}

} // namespace

TEST(SyntheticSeries, ClassicSeriesInRandomFileOrderRoundTrips) {
  ScratchDir dir;
  Cine4D cine = makeSyntheticCine();
  auto res = writeCineSeries(cine, dir.path);
  ASSERT_EQ(res.files.size(), 5u * 6u);
  shuffleNames(res.files, 42);
  Cine4D back = loadCineFromPath(dir.path);
  expectSameCine(cine, back);
  EXPECT_TRUE(back.triggerTimesFromHeader);
  EXPECT_TRUE(back.warnings.empty());
  // The ITK image carries the same physical geometry.
  auto* img = back.image();
  EXPECT_NEAR(img->GetSpacing()[2], 8.0, kGeomTol);
  EXPECT_NEAR(img->GetDirection()(0, 0), 0.6, kGeomTol);
  EXPECT_EQ(img->GetLargestPossibleRegion().GetSize()[3], 6u);
}

TEST(SyntheticSeries, EnhancedMultiFrameRoundTrips) {
  ScratchDir dir;
  Cine4D cine = makeSyntheticCine();
  SeriesWriteOptions opt;
  opt.multiFrame = true;
  auto res = writeCineSeries(cine, dir.path, opt);
  ASSERT_EQ(res.files.size(), 1u);
  auto scan = scanPath(dir.path);
  ASSERT_EQ(scan.series.size(), 1u);
  EXPECT_EQ(scan.series[0].images.size(), 30u);
  EXPECT_EQ(scan.series[0].sopClassName, "EnhancedMRImageStorage");
  expectSameCine(cine, loadCine(scan.series[0]));
}

TEST(SyntheticSeries, MissingTriggerTimeOrdersByInstanceNumberAndSaysSo) {
  ScratchDir dir;
  Cine4D cine = makeSyntheticCine();
  SeriesWriteOptions opt;
  opt.writeTriggerTime = false;
  auto res = writeCineSeries(cine, dir.path, opt);
  shuffleNames(res.files, 7);
  Cine4D back = loadCineFromPath(dir.path);
  expectSameCine(cine, back, false);
  EXPECT_FALSE(back.triggerTimesFromHeader);
  ASSERT_EQ(back.warnings.size(), 1u);
  EXPECT_NE(back.warnings[0].find("Trigger Time (0018,1060) is absent"), std::string::npos);
}

TEST(SyntheticSeries, UnevenSpacingIsRefusedWithOneSentence) {
  ScratchDir dir;
  Cine4D cine = makeSyntheticCine();
  auto res = writeCineSeries(cine, dir.path);
  // Move slices 3 and 4 one spacing further along the normal: a missing slice.
  const auto& g = cine.geometry();
  for (size_t z = 3; z < 5; ++z)
    for (size_t t = 0; t < 6; ++t)
      editDicomFile(res.files[z * 6 + t], [&](DcmDataset& d) {
        std::string ipp;
        for (int k = 0; k < 3; ++k) {
          double v = g.originMm[size_t(k)] + g.direction[size_t(k) * 3 + 2] * 8.0 * double(z + 1);
          ipp += (k ? "\\" : "") + std::to_string(v);
        }
        d.putAndInsertString(DCM_ImagePositionPatient, ipp.c_str());
      });
  try {
    (void)loadCineFromPath(dir.path);
    FAIL() << "uneven spacing was accepted";
  } catch (const ImportError& e) {
    std::string m = e.what();
    EXPECT_NE(m.find("unevenly spaced"), std::string::npos) << m;
    EXPECT_NE(m.find("16.00 mm between"), std::string::npos) << m;
    EXPECT_NE(m.find(res.files[2 * 6].filename().string()), std::string::npos) << m;
    EXPECT_EQ(std::count(m.begin(), m.end(), '\n'), 0);
  }
}

TEST(SyntheticSeries, SlicePositionMissingAPhaseIsRefusedNamingIt) {
  ScratchDir dir;
  Cine4D cine = makeSyntheticCine();
  auto res = writeCineSeries(cine, dir.path);
  fs::remove(res.files[2 * 6 + 3]);
  auto scan = scanPath(dir.path);
  ASSERT_EQ(scan.series.size(), 1u);
  const auto& L = scan.series[0].layout;
  EXPECT_FALSE(L.usable);
  EXPECT_EQ(L.slicePositions, 5);
  EXPECT_EQ(L.phases, 6);
  EXPECT_NE(L.problem.find("slice position 3 of 5"), std::string::npos) << L.problem;
  EXPECT_NE(L.problem.find(res.files[2 * 6].filename().string()), std::string::npos) << L.problem;
  EXPECT_THROW((void)loadCine(scan.series[0]), ImportError);
}

TEST(SyntheticSeries, SingleSliceCine) {
  ScratchDir dir;
  SyntheticSpec spec;
  spec.size = {16, 12, 1, 9};
  Cine4D cine = makeSyntheticCine(spec);
  writeCineSeries(cine, dir.path);
  Cine4D back = loadCineFromPath(dir.path);
  expectSameCine(cine, back);
  EXPECT_EQ(back.geometry().size[2], 1u);
}

TEST(SyntheticSeries, OneSeriesSpreadOverSeveralFolders) {
  ScratchDir dir;
  Cine4D cine = makeSyntheticCine();
  auto res = writeCineSeries(cine, dir.path / "a");
  fs::create_directories(dir.path / "b" / "deeper");
  for (size_t i = 0; i < res.files.size(); i += 2)
    fs::rename(res.files[i], dir.path / "b" / "deeper" / res.files[i].filename());
  auto scan = scanPath(dir.path);
  ASSERT_EQ(scan.series.size(), 1u);
  EXPECT_EQ(scan.series[0].folders.size(), 2u);
  expectSameCine(cine, loadCine(scan.series[0]));
}

TEST(SyntheticSeries, SeveralSeriesInOneFolderPicksTheCine) {
  ScratchDir dir;
  Cine4D cine = makeSyntheticCine();
  SeriesWriteOptions cineOpt;
  cineOpt.seriesNumber = 7;
  cineOpt.seriesDescription = "cine SAX";
  writeCineSeries(cine, dir.path, cineOpt);

  SyntheticSpec loc;
  loc.size = {16, 16, 1, 1};  // a localizer: one image
  SeriesWriteOptions locOpt;
  locOpt.seriesNumber = 1;
  locOpt.filePrefix = "LOC";
  writeCineSeries(makeSyntheticCine(loc), dir.path, locOpt);

  SyntheticSpec vol;
  vol.size = {16, 16, 6, 1};  // a static stack
  SeriesWriteOptions volOpt;
  volOpt.seriesNumber = 3;
  volOpt.filePrefix = "VOL";
  writeCineSeries(makeSyntheticCine(vol), dir.path, volOpt);

  auto scan = scanPath(dir.path);
  ASSERT_EQ(scan.series.size(), 3u);
  EXPECT_EQ(*scan.series[0].seriesNumber, 1);
  EXPECT_EQ(*scan.series[2].seriesNumber, 7);
  ASSERT_NE(scan.bestCine(), nullptr);
  EXPECT_EQ(*scan.bestCine()->seriesNumber, 7);
  EXPECT_FALSE(scan.series[0].layout.usable);
  EXPECT_FALSE(scan.series[1].layout.usable);
  EXPECT_NE(scan.series[1].layout.problem.find("static volume"), std::string::npos);
  expectSameCine(cine, loadCineFromPath(dir.path));
  // Choosing by number loads that one (or says why not).
  EXPECT_THROW((void)loadCineFromPath(dir.path, "3"), ImportError);
}

TEST(SyntheticSeries, NonIntegerVoxelsAreQuantisedWithRescale) {
  ScratchDir dir;
  Cine4D cine = makeSyntheticCine();
  float* v = cine.voxels();
  const size_t n = cine.geometry().voxelsPerPhase() * cine.geometry().size[3];
  for (size_t i = 0; i < n; ++i) v[i] = v[i] * 0.013f + 0.5f;
  auto res = writeCineSeries(cine, dir.path);
  EXPECT_NE(res.rescaleSlope, 1.0);
  Cine4D back = loadCineFromPath(dir.path);
  double worst = 0;
  for (size_t i = 0; i < n; ++i) worst = std::max(worst, std::abs(double(back.voxels()[i]) - double(v[i])));
  EXPECT_LE(worst, 0.5 * res.rescaleSlope + 1e-4);
}

TEST(SyntheticSeries, CancelledLoadThrowsCancelled) {
  ScratchDir dir;
  writeCineSeries(makeSyntheticCine(), dir.path);
  auto scan = scanPath(dir.path);
  Progress p;
  p.cancel();
  EXPECT_THROW((void)loadCine(scan.series[0], p), Cancelled);
}

TEST(SyntheticSeries, ProgressReachesOne) {
  ScratchDir dir;
  writeCineSeries(makeSyntheticCine(), dir.path);
  double last = -1;
  bool monotone = true;
  Progress p([&](double f, const std::string&) {
    monotone = monotone && f >= last;
    last = f;
  });
  auto scan = scanPath(dir.path, p);
  last = -1;
  (void)loadCine(scan.series[0], p);
  EXPECT_TRUE(monotone);
  EXPECT_DOUBLE_EQ(last, 1.0);
}

TEST(SyntheticSeries, FilesWithoutPreambleAndInOtherTransferSyntaxes) {
  ScratchDir dir;
  Cine4D cine = makeSyntheticCine();
  auto res = writeCineSeries(cine, dir.path);
  // A third as bare data sets (no preamble, no meta), implicit VR; a third big endian.
  for (size_t i = 0; i < res.files.size(); ++i) {
    DcmFileFormat ff;
    ASSERT_TRUE(ff.loadFile(OFFilename(res.files[i].c_str())).good());
    if (i % 3 == 0) {
      ASSERT_TRUE(ff.saveFile(OFFilename(res.files[i].c_str()), EXS_LittleEndianImplicit, EET_ExplicitLength, EGL_recalcGL, EPD_noChange,
                              0, 0, EWM_dataset)
                      .good());
    } else if (i % 3 == 1) {
      ASSERT_TRUE(ff.saveFile(OFFilename(res.files[i].c_str()), EXS_BigEndianExplicit).good());
    }
  }
  std::ifstream in(res.files[0], std::ios::binary);
  char head[4];
  in.read(head, 4);
  ASSERT_EQ(head[0], 0x08);  // starts with (0008,xxxx): no preamble
  auto scan = scanPath(dir.path);
  EXPECT_TRUE(scan.problems.empty()) << scan.problems[0].path << " " << scan.problems[0].reason;
  expectSameCine(cine, loadCineFromPath(dir.path));
}
