#include "PhantomWriter.h"

#include "AtomicFile.h"

#include "CineSeriesWriter.h"
#include "MotionFieldIO.h"

#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <nlohmann/json.hpp>

#include <fstream>
#include <random>

namespace fs = std::filesystem;

namespace motiontf::phantom {
namespace {

template <typename ImageT, unsigned D>
void setGeometry(ImageT* img, const CineGeometry& g, size_t phases) {
  typename ImageT::SizeType size;
  typename ImageT::SpacingType spacing;
  typename ImageT::PointType origin;
  typename ImageT::DirectionType dir;
  dir.SetIdentity();
  for (unsigned d = 0; d < D; ++d) {
    size[d] = d < 3 ? g.size[d] : phases;
    spacing[d] = d < 3 ? g.spacingMm[d] : 1.0;
    origin[d] = d < 3 ? g.originMm[d] : 0.0;
  }
  for (unsigned r = 0; r < 3; ++r)
    for (unsigned c = 0; c < 3; ++c) dir(r, c) = g.direction[r * 3 + c];
  img->SetRegions(typename ImageT::RegionType(size));
  img->SetSpacing(spacing);
  img->SetOrigin(origin);
  img->SetDirection(dir);
  img->Allocate();
}

template <typename ImageT>
void write(ImageT* img, const fs::path& p) {
  auto w = itk::ImageFileWriter<ImageT>::New();
  w->SetInput(img);
  w->SetFileName(p.string());
  w->SetUseCompression(true);
  w->Update();
}

} // namespace

void writePhantom(const PhantomResult& ph, const fs::path& outDir, Progress& progress) {
  std::error_code ec;
  if (fs::exists(outDir, ec) && !fs::is_empty(outDir, ec))
    throw std::runtime_error(outDir.string() + " already exists and is not empty; choose a new folder.");
  writeFolderAtomically(outDir, [&](const fs::path& tmp) {
    fs::create_directories(tmp / "truth");
    const CineGeometry& g = ph.image.geometry();
    const size_t nt = g.size[3];

    dicom::SeriesWriteOptions opt;
    opt.seriesDescription = "motiontf phantom " + ph.scene.name;
    opt.seriesInstanceUid = ph.image.seriesInstanceUid;
    progress.report(0.1, "writing DICOM series");
    dicom::writeCineSeries(ph.image, tmp / "dicom", opt);
    progress.checkCancelled();

    for (size_t t = 0; t < nt; ++t) {
      char name[64];
      std::snprintf(name, sizeof name, "displacement_t%02zu.mha", t);
      writeDisplacementMha(ph.displacement, t, tmp / "truth" / name);
      progress.report(0.2 + 0.7 * double(t + 1) / double(nt), "writing truth");
      progress.checkCancelled();
    }
    using LabelImage = itk::Image<unsigned char, 4>;
    auto labels = LabelImage::New();
    setGeometry<LabelImage, 4>(labels.GetPointer(), g, nt);
    std::copy(ph.labels.begin(), ph.labels.end(), labels->GetBufferPointer());
    write(labels.GetPointer(), tmp / "truth" / "labels.mha");

    nlohmann::json j;
    j["scene"] = nlohmann::json::parse(ph.scene.canonicalJson);
    j["passesRun"] = ph.passesRun;
    j["contraction"] = ph.contraction;
    j["cavityVolumeMm3"] = ph.cavityVolumeMm3;
    j["triggerTimesMs"] = ph.image.triggerTimesMs;
    j["displacement"] = "displacement_tNN.mha: mm in patient (LPS) axes, from phase NN to phase NN+1, the last phase to phase 0";
    std::ofstream(tmp / "truth" / "phantom.json") << j.dump(2) << "\n";

  });
  progress.report(1.0, "written");
}

} // namespace motiontf::phantom
