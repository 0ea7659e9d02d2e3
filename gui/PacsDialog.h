#pragma once
// File → Open from PACS…: a node (from the PACS node list, or typed), a
// search (date range, modality, description), the matching series under
// their pseudonymous labels, and Retrieve & open into the local study store.
// Network work runs off the GUI thread; a retrieve shows instances received
// of expected and can be cancelled; failures are one sentence in the dialog.
#include <QDialog>
#include <QString>

#include <memory>

class QCheckBox;
class QComboBox;
class QLabel;
class QLineEdit;
class QProgressBar;
class QPushButton;
class QSpinBox;
class QTableWidget;
class QTimer;

namespace motiontf::gui {

class PacsDialog : public QDialog {
  Q_OBJECT
public:
  explicit PacsDialog(QWidget* parent = nullptr);
  ~PacsDialog() override;

  // For scripted use and tests: the node and where studies land.
  void setNode(const QString& aeTitle, const QString& host, int port);
  void setStore(const QString& folder);
  void search();              // as the Search button
  void retrieveSelected();    // as Retrieve & open, on the selected row
  int resultCount() const;
  QString label(int row) const;  // the study label shown in a row
  void selectRow(int row);
  QString status() const;     // the last sentence shown
  bool busy() const;
  void reject() override;     // Close / Esc: a retrieve under way is cancelled

signals:
  void searched(int matches);
  void retrieved(const QString& studyFolder);  // complete and in the store: open it
  void failed(const QString& sentence);

private:
  struct Work;
  void start(std::shared_ptr<Work> work);
  void poll();
  void showStatus(const QString& sentence);
  void nodeChosen(int index);

  QComboBox* nodes_ = nullptr;
  QLineEdit *aet_ = nullptr, *host_ = nullptr, *ourAet_ = nullptr, *dateFrom_ = nullptr, *dateTo_ = nullptr, *modality_ = nullptr,
            *description_ = nullptr, *store_ = nullptr;
  QSpinBox* port_ = nullptr;
  QCheckBox* anonymise_ = nullptr;
  QTableWidget* table_ = nullptr;
  QProgressBar* bar_ = nullptr;
  QLabel* status_ = nullptr;
  QPushButton *searchButton_ = nullptr, *retrieveButton_ = nullptr, *cancelButton_ = nullptr, *echoButton_ = nullptr;
  QTimer* timer_ = nullptr;
  std::shared_ptr<Work> work_;
};

} // namespace motiontf::gui
