#pragma once
// Values as DICOM writes them, shared by the writers (internal to dicom/).
#include <string>

namespace motiontf::dicom {

// A decimal string (DS) of at most 16 characters (PS3.5 6.2).
std::string decimalString(double v);
// A new UID under DCMTK's site root.
std::string newUid();

} // namespace motiontf::dicom
