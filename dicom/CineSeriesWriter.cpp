#include "CineSeriesWriter.h"

#include "AtomicFile.h"
#include "DicomValues.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dctk.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

namespace fs = std::filesystem;

namespace motiontf::dicom {
namespace {

std::string ds(double v) { return decimalString(v); }

std::string dsList(std::initializer_list<double> v) {
  std::string s;
  for (double x : v) s += (s.empty() ? "" : "\\") + ds(x);
  return s;
}

void check(OFCondition c, const std::string& what) {
  if (c.bad()) throw std::runtime_error("writing DICOM failed at " + what + ": " + c.text());
}

void put(DcmItem* item, const DcmTagKey& tag, const std::string& value) { check(item->putAndInsertString(tag, value.c_str()), DcmTag(tag).getTagName()); }

DcmItem* groupItem(DcmItem* parent, const DcmTagKey& seq) {
  DcmItem* it = nullptr;
  check(parent->findOrCreateSequenceItem(seq, it, 0), DcmTag(seq).getTagName());
  return it;
}

void saveAtomically(DcmFileFormat& ff, const fs::path& path, E_TransferSyntax xfer) {
  std::string why;
  try {
    writeFileAtomically(path, [&](const fs::path& tmp) {
      const OFCondition c = ff.saveFile(OFFilename(tmp.c_str()), xfer);
      why = c.text();
      return c.good();
    });
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(std::string(e.what()) + ": " + why);
  }
}

} // namespace

SeriesWriteResult writeCineSeries(const Cine4D& cine, const fs::path& folder, const SeriesWriteOptions& opt) {
  const CineGeometry& g = cine.geometry();
  const size_t nx = g.size[0], ny = g.size[1], nz = g.size[2], nt = g.size[3];
  if (nx == 0 || ny == 0 || nz == 0 || nt == 0) throw std::runtime_error("cannot write an empty cine");
  fs::create_directories(folder);

  SeriesWriteResult res;
  res.studyInstanceUid = opt.studyInstanceUid.empty() ? newUid() : opt.studyInstanceUid;
  res.seriesInstanceUid = opt.seriesInstanceUid.empty() ? newUid() : opt.seriesInstanceUid;
  const std::string frameOfReference = newUid();

  // Integers that fit int16 are stored as they are (exact round trip);
  // anything else is quantised onto 16 bits with Rescale Slope/Intercept.
  const size_t total = g.voxelsPerPhase() * nt;
  const float* v = cine.voxels();
  float lo = v[0], hi = v[0];
  bool integral = true;
  for (size_t i = 0; i < total; ++i) {
    if (!std::isfinite(v[i])) throw std::runtime_error("cannot write a cine with NaN or Inf voxels");
    lo = std::min(lo, v[i]);
    hi = std::max(hi, v[i]);
    integral = integral && v[i] == std::round(v[i]);
  }
  const bool direct = integral && lo >= -32768.f && hi <= 32767.f;
  double slope = 1, intercept = 0;
  if (!direct) {
    slope = std::stod(ds(std::max(1e-12, double(hi - lo) / 65535.0)));
    intercept = std::stod(ds(double(lo)));
  }
  res.rescaleSlope = slope;
  res.rescaleIntercept = intercept;
  auto stored = [&](float x) -> Uint16 {
    if (direct) return Uint16(Sint16(x));
    double s = std::round((double(x) - intercept) / slope);
    return Uint16(std::clamp(s, 0.0, 65535.0));
  };

  auto rowDir = [&](int d) { return g.direction[size_t(d) * 3 + 0]; };
  auto colDir = [&](int d) { return g.direction[size_t(d) * 3 + 1]; };
  auto nrmDir = [&](int d) { return g.direction[size_t(d) * 3 + 2]; };
  auto position = [&](size_t z) {
    return dsList({g.originMm[0] + nrmDir(0) * g.spacingMm[2] * double(z), g.originMm[1] + nrmDir(1) * g.spacingMm[2] * double(z),
                   g.originMm[2] + nrmDir(2) * g.spacingMm[2] * double(z)});
  };
  const std::string orientation = dsList({rowDir(0), rowDir(1), rowDir(2), colDir(0), colDir(1), colDir(2)});
  auto triggerMs = [&](size_t z, size_t t) {
    if (z < cine.triggerTimesPerSliceMs.size() && t < cine.triggerTimesPerSliceMs[z].size()) return cine.triggerTimesPerSliceMs[z][t];
    if (t < cine.triggerTimesMs.size()) return cine.triggerTimesMs[t];
    const double rr = cine.rrIntervalMs > 0 ? cine.rrIntervalMs : 1000.0;
    return rr * double(t) / double(nt);
  };

  auto common = [&](DcmDataset* d, const char* sopClass, const std::string& sopInstance) {
    put(d, DCM_SpecificCharacterSet, "ISO_IR 100");
    put(d, DCM_SOPClassUID, sopClass);
    put(d, DCM_SOPInstanceUID, sopInstance);
    put(d, DCM_StudyInstanceUID, res.studyInstanceUid);
    put(d, DCM_SeriesInstanceUID, res.seriesInstanceUid);
    put(d, DCM_FrameOfReferenceUID, frameOfReference);
    put(d, DCM_Modality, "MR");
    put(d, DCM_SeriesDescription, opt.seriesDescription);
    put(d, DCM_SeriesNumber, std::to_string(opt.seriesNumber));
    put(d, DCM_Manufacturer, "motiontf");
    // Synthetic, anonymous patient (never a real identity).
    put(d, DCM_PatientName, "Phantom^Synthetic");
    put(d, DCM_PatientID, "SYNTHETIC");
    put(d, DCM_PatientBirthDate, "");
    put(d, DCM_PatientSex, "O");
    put(d, DCM_PatientIdentityRemoved, "YES");
    put(d, DCM_StudyDate, "");
    put(d, DCM_StudyTime, "");
    put(d, DCM_ReferringPhysicianName, "");
    put(d, DCM_StudyID, "");
    put(d, DCM_AccessionNumber, "");
    put(d, DCM_PositionReferenceIndicator, "");
    put(d, DCM_CardiacNumberOfImages, std::to_string(nt));
    put(d, DCM_SamplesPerPixel, "1");
    put(d, DCM_PhotometricInterpretation, "MONOCHROME2");
    put(d, DCM_Rows, std::to_string(ny));
    put(d, DCM_Columns, std::to_string(nx));
    put(d, DCM_BitsAllocated, "16");
    put(d, DCM_BitsStored, "16");
    put(d, DCM_HighBit, "15");
    put(d, DCM_PixelRepresentation, direct ? "1" : "0");
  };
  const std::string pixelSpacing = dsList({g.spacingMm[1], g.spacingMm[0]});
  const std::string ext = opt.fileExtension ? ".dcm" : "";
  char name[64];

  if (!opt.multiFrame) {
    std::vector<Uint16> frame(nx * ny);
    for (size_t z = 0; z < nz; ++z)
      for (size_t t = 0; t < nt; ++t) {
        DcmFileFormat ff;
        DcmDataset* d = ff.getDataset();
        common(d, UID_MRImageStorage, newUid());
        put(d, DCM_ImageType, "DERIVED\\PRIMARY\\OTHER");
        put(d, DCM_InstanceNumber, std::to_string(z * nt + t + 1));
        put(d, DCM_PixelSpacing, pixelSpacing);
        put(d, DCM_SliceThickness, ds(g.spacingMm[2]));
        put(d, DCM_SpacingBetweenSlices, ds(g.spacingMm[2]));
        put(d, DCM_ImageOrientationPatient, orientation);
        put(d, DCM_ImagePositionPatient, position(z));
        if (opt.writeTriggerTime) put(d, DCM_TriggerTime, ds(triggerMs(z, t)));
        put(d, DCM_RescaleIntercept, ds(intercept));
        put(d, DCM_RescaleSlope, ds(slope));
        put(d, DCM_RescaleType, "US");
        const float* src = cine.phase(t) + z * nx * ny;
        for (size_t i = 0; i < nx * ny; ++i) frame[i] = stored(src[i]);
        check(d->putAndInsertUint16Array(DCM_PixelData, frame.data(), Uint32(frame.size())), "PixelData");
        std::snprintf(name, sizeof name, "%s%05zu", opt.filePrefix.c_str(), z * nt + t + 1);
        fs::path p = folder / (name + ext);
        saveAtomically(ff, p, EXS_LittleEndianExplicit);
        res.files.push_back(p);
      }
    return res;
  }

  // Enhanced MR (PS3.3 A.36.2): one file, frames stacked position-major.
  DcmFileFormat ff;
  DcmDataset* d = ff.getDataset();
  common(d, UID_EnhancedMRImageStorage, newUid());
  put(d, DCM_ImageType, "DERIVED\\PRIMARY\\OTHER\\NONE");
  put(d, DCM_InstanceNumber, "1");
  put(d, DCM_NumberOfFrames, std::to_string(nz * nt));
  DcmItem* shared = groupItem(d, DCM_SharedFunctionalGroupsSequence);
  DcmItem* pm = groupItem(shared, DCM_PixelMeasuresSequence);
  put(pm, DCM_PixelSpacing, pixelSpacing);
  put(pm, DCM_SliceThickness, ds(g.spacingMm[2]));
  put(pm, DCM_SpacingBetweenSlices, ds(g.spacingMm[2]));
  put(groupItem(shared, DCM_PlaneOrientationSequence), DCM_ImageOrientationPatient, orientation);
  DcmItem* pvt = groupItem(shared, DCM_PixelValueTransformationSequence);
  put(pvt, DCM_RescaleIntercept, ds(intercept));
  put(pvt, DCM_RescaleSlope, ds(slope));
  put(pvt, DCM_RescaleType, "US");
  std::vector<Uint16> pixels(nx * ny * nz * nt);
  size_t f = 0;
  for (size_t z = 0; z < nz; ++z)
    for (size_t t = 0; t < nt; ++t, ++f) {
      DcmItem* item = nullptr;
      check(d->findOrCreateSequenceItem(DCM_PerFrameFunctionalGroupsSequence, item, -2), "PerFrameFunctionalGroupsSequence");
      put(groupItem(item, DCM_PlanePositionSequence), DCM_ImagePositionPatient, position(z));
      DcmItem* fc = groupItem(item, DCM_FrameContentSequence);
      put(fc, DCM_TemporalPositionIndex, std::to_string(t + 1));
      put(fc, DCM_InStackPositionNumber, std::to_string(z + 1));
      if (opt.writeTriggerTime) put(groupItem(item, DCM_CardiacSynchronizationSequence), DCM_NominalCardiacTriggerDelayTime, ds(triggerMs(z, t)));
      const float* src = cine.phase(t) + z * nx * ny;
      for (size_t i = 0; i < nx * ny; ++i) pixels[f * nx * ny + i] = stored(src[i]);
    }
  check(d->putAndInsertUint16Array(DCM_PixelData, pixels.data(), Uint32(pixels.size())), "PixelData");
  std::snprintf(name, sizeof name, "%s%05d", opt.filePrefix.c_str(), 1);
  fs::path p = folder / (name + ext);
  saveAtomically(ff, p, EXS_LittleEndianExplicit);
  res.files.push_back(p);
  return res;
}

} // namespace motiontf::dicom
