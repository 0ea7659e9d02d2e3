#include "StudyLabel.h"

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <vector>

namespace motiontf::dicom {

std::string studyLabelFromUid(const std::string& uid) {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a offset basis
  for (unsigned char c : uid) {
    h ^= c;
    h *= 1099511628211ull;
  }
  static const char* alphabet = "ABCDEFGHJKLMNPQRSTUVWXYZ23456789";  // no I, O, 0, 1
  std::string s = "ST-";
  for (int i = 0; i < 8; ++i) {
    s += alphabet[h & 31u];
    h >>= 5;
    if (i == 3) s += '-';
  }
  return s;
}

namespace {
std::string upper(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::toupper(c)); });
  return s;
}
} // namespace

std::string withholdIdentity(const std::string& text, const std::string& patientName, const std::string& patientId,
                             const std::string& birthDate) {
  const std::string t = upper(text);
  std::vector<std::string> needles;
  // Person Name components are separated by '^' (PS3.5 6.2); each alone may identify.
  std::string comp;
  for (char c : patientName + "^") {
    if (c == '^' || c == '=') {
      if (comp.size() >= 3) needles.push_back(upper(comp));
      comp.clear();
    } else {
      comp += c;
    }
  }
  if (patientId.size() >= 3) needles.push_back(upper(patientId));
  if (birthDate.size() >= 6 && birthDate != "00000000") needles.push_back(birthDate);
  for (const auto& n : needles)
    if (t.find(n) != std::string::npos) return "(withheld)";
  return text;
}

} // namespace motiontf::dicom
