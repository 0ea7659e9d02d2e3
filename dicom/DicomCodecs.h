#pragma once
namespace motiontf::dicom {
// Registers DCMTK's RLE, JPEG and JPEG-LS decoders once per process.
// (DCMTK 3.6.7 has no JPEG 2000 decoder; such files are refused by name.)
void ensureDicomCodecsRegistered();
} // namespace motiontf::dicom
