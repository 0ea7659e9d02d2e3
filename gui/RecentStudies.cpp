#include "RecentStudies.h"

namespace motiontf::gui {

std::vector<RecentStudies::Entry> RecentStudies::entries() const {
  std::vector<Entry> out;
  const int n = settings_.beginReadArray("recentStudies");
  for (int i = 0; i < n; ++i) {
    settings_.setArrayIndex(i);
    out.push_back({settings_.value("label").toString(), settings_.value("source").toString()});
  }
  settings_.endArray();
  return out;
}

void RecentStudies::add(const QString& label, const QString& source) {
  std::vector<Entry> list = entries();
  // One entry per study: an earlier entry for it, by this source or by the
  // study's label (another path to the same study), goes.
  list.erase(std::remove_if(list.begin(), list.end(), [&](const Entry& e) { return e.source == source || (!label.isEmpty() && e.label == label); }),
             list.end());
  list.insert(list.begin(), {label, source});
  if (int(list.size()) > keep_) list.resize(size_t(keep_));
  settings_.beginWriteArray("recentStudies", int(list.size()));
  for (int i = 0; i < int(list.size()); ++i) {
    settings_.setArrayIndex(i);
    settings_.setValue("label", list[size_t(i)].label);
    settings_.setValue("source", list[size_t(i)].source);
  }
  settings_.endArray();
  settings_.sync();
}

QStringList RecentStudies::menuTexts() const {
  QStringList out;
  for (const auto& e : entries()) out << (e.label.isEmpty() ? QStringLiteral("(unlabelled study)") : e.label);
  return out;
}

} // namespace motiontf::gui
