#pragma once
// The text of a study reference (StudyInput.h, rememberedStudy): a study
// remembered without the path that named it,
//   motiontf-study:series=<hash of the Series Instance UID>;below=<folder>
// or, for a stack of single-slice series, by any file of its study, the
// stack's key (DicomScanner.h: made from its members' UIDs), and how many
// folders the study lies above the folder of that file (its series may each
// have a folder of their own):
//   motiontf-study:study=<hash of the Study Instance UID>;stack=<key>;up=<n>;below=<folder>
// Text only, so that sessions read and write it without the loader.
#include <algorithm>
#include <string>

namespace motiontf::gui {

inline constexpr const char* kStudyReference = "motiontf-study:series=";
inline constexpr const char* kStackReference = "motiontf-study:study=";
inline constexpr const char* kStudyReferenceStack = ";stack=";
inline constexpr const char* kStudyReferenceUp = ";up=";
inline constexpr const char* kStudyReferenceBelow = ";below=";

inline bool isStackReference(const std::string& s) { return s.rfind(kStackReference, 0) == 0 && s.find(kStudyReferenceBelow) != std::string::npos; }
inline bool isStudyReference(const std::string& s) {
  return (s.rfind(kStudyReference, 0) == 0 && s.find(kStudyReferenceBelow) != std::string::npos) || isStackReference(s);
}
// The text of a field (";up=", ";stack=") before ";below=", "" when there is none.
inline std::string studyReferenceField(const std::string& r, const char* field) {
  if (!isStudyReference(r)) return {};
  const std::size_t below = r.find(kStudyReferenceBelow), at = r.find(field);
  if (at >= below) return {};
  const std::size_t from = at + std::string(field).size();
  return r.substr(from, std::min(r.find(';', from), below) - from);
}
// The hash of a reference, of its series or (a stack's) of its study; "" for anything else.
inline std::string studyReferenceHash(const std::string& r) {
  if (!isStudyReference(r)) return {};
  const std::size_t from = std::string(isStackReference(r) ? kStackReference : kStudyReference).size();
  return r.substr(from, r.find(';', from) - from);
}
// A stack's key, "" for a series.
inline std::string studyReferenceStack(const std::string& r) { return studyReferenceField(r, kStudyReferenceStack); }
// How many folders above the found file's folder the study lies: 0 when not
// said, -1 when what is said is not a count from 0 to 64.
inline int studyReferenceUp(const std::string& r) {
  if (r.find(kStudyReferenceUp) >= r.find(kStudyReferenceBelow)) return 0;
  const std::string text = studyReferenceField(r, kStudyReferenceUp);
  if (text.empty() || text.size() > 2 || text.find_first_not_of("0123456789") != std::string::npos) return -1;
  const int n = std::stoi(text);
  return n <= 64 ? n : -1;
}
inline std::string studyReferenceFolder(const std::string& r) {
  return isStudyReference(r) ? r.substr(r.find(kStudyReferenceBelow) + std::string(kStudyReferenceBelow).size()) : std::string();
}
// The same reference below another folder (sessions store it relative to themselves).
inline std::string withStudyReferenceFolder(const std::string& r, const std::string& folder) {
  return isStudyReference(r) ? r.substr(0, r.find(kStudyReferenceBelow)) + kStudyReferenceBelow + folder : r;
}

} // namespace motiontf::gui
