#pragma once
// File > Export loop...: the options of `motiontf export` for what the
// viewer's viewports show (their designs, cameras and phase offsets), run
// in the background with a progress bar and Cancel. The format follows the
// file name's extension.
#include <QDialog>

#include <future>
#include <memory>

class QCheckBox;
class QComboBox;
class QDoubleSpinBox;
class QLabel;
class QLineEdit;
class QProgressBar;
class QPushButton;
class QSpinBox;
class QTimer;

namespace motiontf {
class Progress;
}

namespace motiontf::gui {

class StudyViewer;
struct LoopResult;

class ExportDialog : public QDialog {
  Q_OBJECT
public:
  explicit ExportDialog(StudyViewer* viewer, QWidget* parent = nullptr);
  ~ExportDialog() override;

  void setOutput(const QString& path);
  void setSize(int width, int height);
  void setBeats(int beats);
  // Starts the export; false (with the sentence shown) when it cannot start.
  bool start();
  void cancel();
  bool running() const;
  QString message() const;  // the last sentence shown

signals:
  void finished(bool ok, const QString& sentence);

private:
  void poll();

  StudyViewer* viewer_;
  QLineEdit *out_ = nullptr, *note_ = nullptr;
  QSpinBox *width_ = nullptr, *height_ = nullptr, *beats_ = nullptr, *history_ = nullptr;
  QComboBox* rate_ = nullptr;
  QDoubleSpinBox* rateValue_ = nullptr;
  QCheckBox *chain_ = nullptr, *phase_ = nullptr, *design_ = nullptr, *colourBar_ = nullptr, *scaleBar_ = nullptr, *label_ = nullptr, *mark_ = nullptr;
  QProgressBar* progress_ = nullptr;
  QLabel* status_ = nullptr;
  QPushButton *export_ = nullptr, *cancel_ = nullptr;
  QTimer* timer_ = nullptr;
  struct Work;
  std::unique_ptr<Work> work_;
};

} // namespace motiontf::gui
