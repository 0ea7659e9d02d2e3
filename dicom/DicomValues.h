#pragma once
// Values as DICOM writes them, shared by the writers (internal to dicom/).
#include <string>

class DcmItem;
class DcmTagKey;

namespace motiontf::dicom {

// A string attribute (all its values, backslash-separated) without its
// trailing padding; empty when absent.
std::string textOf(DcmItem& item, const DcmTagKey& tag);

// A decimal string (DS) of at most 16 characters (PS3.5 6.2).
std::string decimalString(double v);
// A new UID under DCMTK's site root.
std::string newUid();

} // namespace motiontf::dicom
