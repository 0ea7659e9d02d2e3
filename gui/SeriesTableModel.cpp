#include "SeriesTableModel.h"

#include "SeriesReport.h"

#include <QBrush>
#include <QColor>

namespace motiontf::gui {

SeriesTableModel::SeriesTableModel(QObject* parent) : QAbstractTableModel(parent) {}

void SeriesTableModel::setScan(dicom::ScanResult scan) {
  beginResetModel();
  scan_ = std::move(scan);
  withheld_ = std::make_unique<dicom::IdentityWithholder>(scan_);
  endResetModel();
}

int SeriesTableModel::selectedRow() const {
  const auto* best = scan_.bestCine();
  for (size_t i = 0; i < scan_.series.size(); ++i)
    if (&scan_.series[i] == best) return int(i);
  return -1;
}

int SeriesTableModel::rowCount(const QModelIndex& parent) const { return parent.isValid() ? 0 : int(scan_.series.size()); }
int SeriesTableModel::columnCount(const QModelIndex& parent) const { return parent.isValid() ? 0 : ColumnCount; }

QVariant SeriesTableModel::data(const QModelIndex& index, int role) const {
  if (!index.isValid() || index.row() >= int(scan_.series.size())) return {};
  const auto& s = scan_.series[size_t(index.row())];
  const auto& L = s.layout;
  if (role == Qt::ToolTipRole) {
    auto said = [&](const std::string& text) { return QString::fromStdString(withheld_ ? (*withheld_)(dicom::relativeText(scan_, text)) : text); };
    if (!L.usable) return (s.isStack() ? QStringLiteral("Not one stack: ") : QStringLiteral("Not a cine: ")) + said(L.problem);
    QString tip = QStringLiteral("%1 images in %2 files").arg(s.images.size()).arg(s.fileCount);
    if (s.isStack()) tip = QStringLiteral("A stack of %1 single-slice series: ").arg(s.stackOf.size()) + tip;
    for (const auto& w : L.warnings) tip += "\n" + said(w);
    return tip;
  }
  if (role == Qt::ForegroundRole && !L.usable) return QBrush(QColor(128, 128, 128));
  if (role != Qt::DisplayRole) return {};
  switch (index.column()) {
    case Series:
      if (s.isStack()) return QString::fromStdString(dicom::seriesLabel(s));
      return s.seriesNumber ? QVariant(*s.seriesNumber) : QVariant(QStringLiteral("-"));
    case Study: return QString::fromStdString(s.studyLabel);
    case Modality: return QString::fromStdString(s.modality);
    case Description: return s.description.empty() ? QStringLiteral("(none)") : QString::fromStdString(s.description);
    case Matrix: return QStringLiteral("%1 x %2").arg(L.columns).arg(L.rows);
    case Slices: return L.slicePositions;
    case Phases: return L.phases;
    case PixelSpacing:
      return L.pixelSpacingMm[0] > 0 ? QStringLiteral("%1 x %2 mm").arg(L.pixelSpacingMm[1], 0, 'f', 3).arg(L.pixelSpacingMm[0], 0, 'f', 3)
                                     : QStringLiteral("-");
    case SliceSpacing: return L.usable ? QStringLiteral("%1 mm").arg(L.sliceSpacingMm, 0, 'f', 2) : QStringLiteral("-");
    case TriggerRange:
      return L.triggerMinMs ? QStringLiteral("%1 - %2 ms").arg(*L.triggerMinMs, 0, 'f', 1).arg(*L.triggerMaxMs, 0, 'f', 1)
                            : QStringLiteral("-");
    case Cine: return L.usable ? (index.row() == selectedRow() ? QStringLiteral("yes (selected)") : QStringLiteral("yes")) : QStringLiteral("no");
  }
  return {};
}

QVariant SeriesTableModel::headerData(int section, Qt::Orientation orientation, int role) const {
  if (orientation != Qt::Horizontal || role != Qt::DisplayRole) return {};
  static const char* names[] = {"Series", "Study", "Modality", "Description", "Matrix", "Slices", "Phases",
                                "Pixel spacing", "Slice spacing", "Trigger time", "Cine"};
  return section >= 0 && section < ColumnCount ? QString(names[section]) : QVariant();
}

} // namespace motiontf::gui
