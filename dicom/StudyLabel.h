#pragma once
#include <cstdint>
#include <string>

namespace motiontf::dicom {

// The 64-bit FNV-1a hash of some text: stable across runs, builds and
// machines, for labels and fingerprints (not for integrity).
std::uint64_t fnv1a(const std::string& text);

// Pseudonymous, stable label for a study, derived only from its Study
// Instance UID (never from patient attributes): "ST-" + 8 base-32 characters
// of a 64-bit FNV-1a hash. Stable across runs and machines.
std::string studyLabelFromUid(const std::string& studyInstanceUid);
// The same hash of a UID as 16 hex digits, to name a series or study where
// the UID itself should not be written.
std::string uidHash(const std::string& uid);

// Returns text unless it contains any of the identity strings, in which
// case "(withheld)": the family, given or middle name, or a word of one;
// the ID; the birth date as DICOM writes it or as YYYY-MM-DD, DD.MM.YYYY,
// MM/DD/YYYY and the like. Those of four characters or more count anywhere
// in the text, shorter ones as words of their own.
std::string withholdIdentity(const std::string& text, const std::string& patientName, const std::string& patientId,
                             const std::string& birthDate);

// The same test word by word, for a sentence that names files: each word
// (text between spaces or path separators) that repeats an identity string
// becomes "(withheld)", the rest of the sentence stays. A path such as
// "study/SCD0000101/81.dcm" keeps "study" and "81.dcm".
std::string withholdIdentityWithin(const std::string& sentence, const std::string& patientName, const std::string& patientId,
                                   const std::string& birthDate);

} // namespace motiontf::dicom
