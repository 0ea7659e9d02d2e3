#pragma once
// The study panel's table: every series of a scan with its cine geometry and
// the pseudonymous study label. Holds no patient name, ID or birth date.
#include "DicomScanner.h"

#include <QAbstractTableModel>

#include <memory>

namespace motiontf::gui {

class SeriesTableModel : public QAbstractTableModel {
  Q_OBJECT
public:
  enum Column { Series, Study, Modality, Description, Matrix, Slices, Phases, PixelSpacing, SliceSpacing, TriggerRange, Cine, ColumnCount };

  explicit SeriesTableModel(QObject* parent = nullptr);
  void setScan(dicom::ScanResult scan);
  const dicom::ScanResult& scan() const { return scan_; }
  // Row of the series the loader would pick, or -1.
  int selectedRow() const;

  int rowCount(const QModelIndex& parent = {}) const override;
  int columnCount(const QModelIndex& parent = {}) const override;
  QVariant data(const QModelIndex& index, int role = Qt::DisplayRole) const override;
  QVariant headerData(int section, Qt::Orientation orientation, int role = Qt::DisplayRole) const override;

private:
  dicom::ScanResult scan_;
  // Problems and warnings name files, whose folders are often named by the patient.
  std::unique_ptr<dicom::IdentityWithholder> withheld_;
};

} // namespace motiontf::gui
