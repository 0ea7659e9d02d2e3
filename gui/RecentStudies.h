#pragma once
// Recently opened studies, kept in QSettings. Folder names of research
// studies often are the patient ID, so the menu shows each study by its
// pseudonymous label only; the path is kept to reopen it, never shown.
#include <QSettings>
#include <QString>
#include <QStringList>

#include <algorithm>

#include <vector>

namespace motiontf::gui {

class RecentStudies {
public:
  struct Entry {
    QString label, source;
  };
  explicit RecentStudies(QSettings& settings, int keep = 8) : settings_(settings), keep_(keep) {}
  void add(const QString& label, const QString& source);  // newest first; a source, and a study's label, appears once
  std::vector<Entry> entries() const;
  QStringList menuTexts() const;                          // what the menu shows: labels only

private:
  QSettings& settings_;
  int keep_;
};

} // namespace motiontf::gui
