#include "StudyLabel.h"

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <cstdio>
#include <vector>

namespace motiontf::dicom {

std::uint64_t fnv1a(const std::string& s) {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a offset basis
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

std::string uidHash(const std::string& uid) {
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(fnv1a(uid)));
  return b;
}

std::string studyLabelFromUid(const std::string& uid) {
  std::uint64_t h = fnv1a(uid);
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
bool alnum(char c) { return std::isalnum(static_cast<unsigned char>(c)) != 0; }
// `n` in `t` with no letter or digit right before or after it.
bool asWord(const std::string& t, const std::string& n) {
  for (std::size_t p = t.find(n); p != std::string::npos; p = t.find(n, p + 1))
    if ((p == 0 || !alnum(t[p - 1])) && (p + n.size() == t.size() || !alnum(t[p + n.size()]))) return true;
  return false;
}
} // namespace

std::string withholdIdentity(const std::string& text, const std::string& patientName, const std::string& patientId,
                             const std::string& birthDate) {
  const std::string t = upper(text);
  std::vector<std::string> anywhere, words;  // found inside other text, or only as a word of their own
  auto trimmed = [](std::string n) {
    while (!n.empty() && n.back() == ' ') n.pop_back();
    while (!n.empty() && n.front() == ' ') n.erase(n.begin());
    return upper(n);
  };
  // Four characters or more count anywhere; two or three ("LI", "LEE",
  // "DEL") only as a word of their own, or every description holding those
  // letters would go.
  auto add = [&](const std::string& raw) {
    const std::string n = trimmed(raw);
    if (n.size() >= 4) anywhere.push_back(n);
    else if (n.size() >= 2) words.push_back(n);
  };
  // Person Name components are separated by '^', representations by '='
  // (PS3.5 6.2): family, given, middle, prefix, suffix. The first three, and
  // each word in them, may identify; a prefix or suffix ("MR", "JR") does
  // not.
  std::string comp;
  int index = 0;
  for (char c : patientName + "^") {
    if (c == '^' || c == '=') {
      if (index < 3) {
        add(comp);
        std::string word;
        for (char d : comp + " ") {
          if (alnum(d)) {
            word += d;
            continue;
          }
          add(word);
          word.clear();
        }
      }
      index = c == '=' ? 0 : index + 1;
      comp.clear();
    } else {
      comp += c;
    }
  }
  add(patientId);
  // DA is YYYYMMDD; descriptions write dates as people do.
  const bool date = birthDate.size() == 8 && birthDate != "00000000" && std::all_of(birthDate.begin(), birthDate.end(), [](unsigned char c) { return std::isdigit(c); });
  if (birthDate.size() >= 6 && birthDate != "00000000") anywhere.push_back(birthDate);
  if (date) {
    const std::string y = birthDate.substr(0, 4), m = birthDate.substr(4, 2), d = birthDate.substr(6, 2);
    for (const char* sep : {"-", ".", "/"}) {
      anywhere.push_back(y + sep + m + sep + d);
      anywhere.push_back(d + sep + m + sep + y);
      anywhere.push_back(m + sep + d + sep + y);
    }
    anywhere.push_back(d + m + y);
  }
  for (const auto& n : anywhere)
    if (t.find(n) != std::string::npos) return "(withheld)";
  for (const auto& n : words)
    if (asWord(t, n)) return "(withheld)";
  return text;
}

std::string withholdIdentityWithin(const std::string& sentence, const std::string& patientName, const std::string& patientId,
                                   const std::string& birthDate) {
  std::string out, word;
  auto flush = [&] {
    if (!word.empty()) out += withholdIdentity(word, patientName, patientId, birthDate) == word ? word : "(withheld)";
    word.clear();
  };
  for (char c : sentence) {
    if (c == ' ' || c == '/' || c == '\\' || c == '\n' || c == '\t') {
      flush();
      out += c;
    } else {
      word += c;
    }
  }
  flush();
  // What spans words (a birth date written 1923/04/05) withholds the whole sentence.
  return withholdIdentity(out, patientName, patientId, birthDate) == out ? out : "(withheld)";
}

} // namespace motiontf::dicom
