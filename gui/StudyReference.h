#pragma once
// The text of a study reference (StudyInput.h, rememberedStudy): a study
// remembered without the path that named it,
//   motiontf-study:series=<hash of the Series Instance UID>;below=<folder>
// Text only, so that sessions read and write it without the loader.
#include <string>

namespace motiontf::gui {

inline constexpr const char* kStudyReference = "motiontf-study:series=";
inline constexpr const char* kStudyReferenceBelow = ";below=";

inline bool isStudyReference(const std::string& s) { return s.rfind(kStudyReference, 0) == 0 && s.find(kStudyReferenceBelow) != std::string::npos; }
// The series hash and the folder of a reference ("" for anything else).
inline std::string studyReferenceSeries(const std::string& r) {
  if (!isStudyReference(r)) return {};
  const std::size_t from = std::string(kStudyReference).size();
  return r.substr(from, r.find(kStudyReferenceBelow) - from);
}
inline std::string studyReferenceFolder(const std::string& r) {
  return isStudyReference(r) ? r.substr(r.find(kStudyReferenceBelow) + std::string(kStudyReferenceBelow).size()) : std::string();
}
// The same reference below another folder (sessions store it relative to themselves).
inline std::string withStudyReferenceFolder(const std::string& r, const std::string& folder) {
  return isStudyReference(r) ? r.substr(0, r.find(kStudyReferenceBelow)) + kStudyReferenceBelow + folder : r;
}

} // namespace motiontf::gui
