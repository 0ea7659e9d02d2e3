#pragma once
// The text of a study reference (StudyInput.h, rememberedStudy): a study
// remembered without the path that named it,
//   motiontf-study:series=<hash of the Series Instance UID>;below=<folder>
// or, for a stack of single-slice series in folders of their own, the hash
// of its first member and how many folders the study lies above that
// member's:
//   motiontf-study:series=<hash>;up=<n>;below=<folder>
// Text only, so that sessions read and write it without the loader.
#include <string>

namespace motiontf::gui {

inline constexpr const char* kStudyReference = "motiontf-study:series=";
inline constexpr const char* kStudyReferenceBelow = ";below=";
inline constexpr const char* kStudyReferenceUp = ";up=";

inline bool isStudyReference(const std::string& s) { return s.rfind(kStudyReference, 0) == 0 && s.find(kStudyReferenceBelow) != std::string::npos; }
// The series hash and the folder of a reference ("" for anything else).
inline std::string studyReferenceSeries(const std::string& r) {
  if (!isStudyReference(r)) return {};
  const std::size_t from = std::string(kStudyReference).size();
  const std::size_t below = r.find(kStudyReferenceBelow), up = r.find(kStudyReferenceUp);
  return r.substr(from, (up < below ? up : below) - from);
}
// How many folders above the series' folder the study lies (0 when not said).
inline int studyReferenceUp(const std::string& r) {
  if (!isStudyReference(r)) return 0;
  const std::size_t below = r.find(kStudyReferenceBelow), up = r.find(kStudyReferenceUp);
  if (up >= below) return 0;
  int n = 0;
  for (std::size_t k = up + std::string(kStudyReferenceUp).size(); k < below && n < 64; ++k) {
    if (r[k] < '0' || r[k] > '9') return 0;
    n = n * 10 + (r[k] - '0');
  }
  return n;
}
inline std::string studyReferenceFolder(const std::string& r) {
  return isStudyReference(r) ? r.substr(r.find(kStudyReferenceBelow) + std::string(kStudyReferenceBelow).size()) : std::string();
}
// The same reference below another folder (sessions store it relative to themselves).
inline std::string withStudyReferenceFolder(const std::string& r, const std::string& folder) {
  return isStudyReference(r) ? r.substr(0, r.find(kStudyReferenceBelow)) + kStudyReferenceBelow + folder : r;
}

} // namespace motiontf::gui
