#include "SecondaryCapture.h"

#include "AtomicFile.h"
#include "DicomValues.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dctk.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

namespace fs = std::filesystem;

namespace motiontf::dicom {
namespace {

void put(DcmItem& d, const DcmTagKey& tag, const std::string& value) {
  const OFCondition c = d.putAndInsertString(tag, value.c_str());
  if (c.bad()) throw std::runtime_error(std::string("DICOM ") + DcmTag(tag).getTagName() + ": " + c.text());
}

// PS3.5: LO at most 64 characters, no backslash.
std::string lo(std::string s) {
  for (char& c : s)
    if (c == '\\' || static_cast<unsigned char>(c) < 32) c = ' ';
  return s.substr(0, 64);
}

} // namespace

void writeSecondaryCapture(const std::vector<std::vector<std::uint8_t>>& frames, int width, int height, const SecondaryCaptureInfo& info,
                           const fs::path& out) {
  if (frames.empty()) throw std::invalid_argument(out.string() + ": no frames to write");
  if (width < 1 || height < 1 || width > 65535 || height > 65535) throw std::invalid_argument(out.string() + ": the size must be 1 to 65535 pixels per side");
  if (info.frameTimesMs.size() != frames.size()) throw std::invalid_argument(out.string() + ": one frame time per frame is needed");
  const std::size_t bytes = 3 * std::size_t(width) * std::size_t(height);
  if (bytes * frames.size() > 0xFFFFFFF0ull) throw std::invalid_argument(out.string() + ": the loop is too large for one DICOM object (4 GiB); use fewer frames or a smaller size");
  for (const auto& f : frames)
    if (f.size() != bytes) throw std::invalid_argument(out.string() + ": every frame must be width x height x 3 bytes");
  DcmFileFormat ff;
  DcmDataset& d = *ff.getDataset();
  const std::string sop = newUid();
  put(d, DCM_SpecificCharacterSet, "ISO_IR 192");
  put(d, DCM_SOPClassUID, UID_MultiframeTrueColorSecondaryCaptureImageStorage);
  put(d, DCM_SOPInstanceUID, sop);
  // Patient: the pseudonym only.
  put(d, DCM_PatientName, lo(info.pseudonym) + "^");  // the family-name component
  put(d, DCM_PatientID, lo(info.pseudonym));
  put(d, DCM_PatientBirthDate, "");
  put(d, DCM_PatientSex, "");
  put(d, DCM_PatientIdentityRemoved, "YES");
  put(d, DCM_DeidentificationMethod, lo(info.deidentificationMethod));
  // Study and series: new, with no dates, people or institution.
  put(d, DCM_StudyInstanceUID, newUid());
  put(d, DCM_StudyDate, "");
  put(d, DCM_StudyTime, "");
  put(d, DCM_ReferringPhysicianName, "");
  put(d, DCM_StudyID, "");
  put(d, DCM_AccessionNumber, "");
  put(d, DCM_SeriesInstanceUID, newUid());
  put(d, DCM_SeriesNumber, "1");
  put(d, DCM_Modality, "OT");
  put(d, DCM_Laterality, "");
  put(d, DCM_SeriesDescription, lo(info.seriesDescription));
  put(d, DCM_Manufacturer, "motiontf");
  put(d, DCM_ConversionType, "WSD");
  put(d, DCM_InstanceNumber, "1");
  put(d, DCM_PatientOrientation, "");
  put(d, DCM_BurnedInAnnotation, info.burnedInAnnotation ? "YES" : "NO");
  put(d, DCM_ImageType, "DERIVED\\SECONDARY");
  // Pixels and frames.
  put(d, DCM_SamplesPerPixel, "3");
  put(d, DCM_PhotometricInterpretation, "RGB");
  put(d, DCM_PlanarConfiguration, "0");
  put(d, DCM_Rows, std::to_string(height));
  put(d, DCM_Columns, std::to_string(width));
  put(d, DCM_BitsAllocated, "8");
  put(d, DCM_BitsStored, "8");
  put(d, DCM_HighBit, "7");
  put(d, DCM_PixelRepresentation, "0");
  put(d, DCM_NumberOfFrames, std::to_string(frames.size()));
  // Frame timing: one Frame Time when the frames are evenly spaced, else the vector of increments.
  std::vector<double> step;
  for (std::size_t i = 1; i < info.frameTimesMs.size(); ++i) step.push_back(info.frameTimesMs[i] - info.frameTimesMs[i - 1]);
  if (step.empty()) step.push_back(0);
  bool even = true;
  for (double s : step) even = even && std::abs(s - step.front()) < 1e-3;
  if (even) {
    put(d, DCM_FrameTime, decimalString(step.front()));
    d.putAndInsertTagKey(DCM_FrameIncrementPointer, DCM_FrameTime);
  } else {
    std::string v = "0";  // the first frame's increment is 0 (PS3.3 C.7.6.5.1.2)
    for (double s : step) v += "\\" + decimalString(s);
    put(d, DCM_FrameTimeVector, v);
    d.putAndInsertTagKey(DCM_FrameIncrementPointer, DCM_FrameTimeVector);
  }
  std::vector<Uint8> pixels;
  pixels.reserve(bytes * frames.size() + 1);
  for (const auto& f : frames) pixels.insert(pixels.end(), f.begin(), f.end());
  if (pixels.size() % 2) pixels.push_back(0);  // OB values have even length
  const OFCondition c = d.putAndInsertUint8Array(DCM_PixelData, pixels.data(), unsigned(pixels.size()));
  if (c.bad()) throw std::runtime_error(out.string() + ": the pixels could not be stored: " + c.text());
  std::string why;
  try {
    writeFileAtomically(out, [&](const fs::path& tmp) {
      const OFCondition w = ff.saveFile(OFFilename(tmp.c_str()), EXS_LittleEndianExplicit);
      why = w.text();
      return w.good();
    });
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(std::string(e.what()) + ": " + why);
  }
}

} // namespace motiontf::dicom
