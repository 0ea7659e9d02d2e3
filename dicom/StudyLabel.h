#pragma once
#include <string>

namespace motiontf::dicom {

// Pseudonymous, stable label for a study, derived only from its Study
// Instance UID (never from patient attributes): "ST-" + 8 base-32 characters
// of a 64-bit FNV-1a hash. Stable across runs and machines.
std::string studyLabelFromUid(const std::string& studyInstanceUid);

// Returns text unless it contains any of the identity strings, in which
// case "(withheld)": a component of the patient's name or a word of one, the
// ID (parts of three characters or more anywhere, of two as words of their
// own), or the birth date as DICOM writes it or as YYYY-MM-DD, DD.MM.YYYY,
// MM/DD/YYYY and the like.
std::string withholdIdentity(const std::string& text, const std::string& patientName, const std::string& patientId,
                             const std::string& birthDate);

} // namespace motiontf::dicom
