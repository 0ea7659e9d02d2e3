#include "ExportDialog.h"
#include "ThreadPriority.h"

#include "LoopExport.h"
#include "StudyViewer.h"

#include <QCheckBox>
#include <QComboBox>
#include <QDialogButtonBox>
#include <QDoubleSpinBox>
#include <QFileDialog>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QLabel>
#include <QLineEdit>
#include <QProgressBar>
#include <QPushButton>
#include <QSpinBox>
#include <QTimer>

#include <atomic>

namespace motiontf::gui {

struct ExportDialog::Work {
  std::atomic<double> fraction{0};
  Progress progress{[this](double f, const std::string&) { fraction.store(f); }};
  std::future<LoopResult> result;
  QString out;
};

ExportDialog::ExportDialog(StudyViewer* viewer, QWidget* parent) : QDialog(parent), viewer_(viewer) {
  setWindowTitle(tr("Export loop"));
  auto* form = new QFormLayout(this);
  auto* row = new QWidget(this);
  auto* rowLayout = new QHBoxLayout(row);
  rowLayout->setContentsMargins(0, 0, 0, 0);
  out_ = new QLineEdit(row);
  out_->setObjectName("exportOut");
  out_->setPlaceholderText(tr("loop.mp4, .webm, .apng, .dcm, or a folder for PNG frames"));
  auto* browse = new QPushButton(tr("Browse…"), row);
  rowLayout->addWidget(out_, 1), rowLayout->addWidget(browse);
  form->addRow(tr("File"), row);
  connect(browse, &QPushButton::clicked, this, [this] {
    const QString f = QFileDialog::getSaveFileName(this, tr("Export the loop"), {}, tr("Loops (*.mp4 *.webm *.apng *.dcm)"));
    if (!f.isEmpty()) out_->setText(f);
  });
  auto spin = [this](int lo, int hi, int value, const char* name) {
    auto* s = new QSpinBox(this);
    s->setRange(lo, hi), s->setValue(value), s->setObjectName(name);
    return s;
  };
  width_ = spin(16, 7680, 1280, "exportWidth"), height_ = spin(16, 4320, 720, "exportHeight");
  auto* size = new QWidget(this);
  auto* sizeLayout = new QHBoxLayout(size);
  sizeLayout->setContentsMargins(0, 0, 0, 0);
  sizeLayout->addWidget(width_), sizeLayout->addWidget(new QLabel("×", size)), sizeLayout->addWidget(height_);
  form->addRow(tr("Size (pixels)"), size);
  beats_ = spin(1, 100, 1, "exportBeats");
  form->addRow(tr("Beats"), beats_);
  rate_ = new QComboBox(this);
  rate_->addItems({tr("real time, slowed down by"), tr("frames per second")});
  rateValue_ = new QDoubleSpinBox(this);
  rateValue_->setRange(0.1, 240), rateValue_->setDecimals(2), rateValue_->setValue(1);
  auto* rate = new QWidget(this);
  auto* rateLayout = new QHBoxLayout(rate);
  rateLayout->setContentsMargins(0, 0, 0, 0);
  rateLayout->addWidget(rate_), rateLayout->addWidget(rateValue_);
  form->addRow(tr("Speed"), rate);
  chain_ = new QCheckBox(tr("Chain of flow, history"), this);
  chain_->setChecked(true);
  history_ = spin(1, 16, 4, "exportHistory");
  form->addRow(chain_, history_);
  auto check = [this](const QString& text) {
    auto* c = new QCheckBox(text, this);
    c->setChecked(true);
    return c;
  };
  phase_ = check(tr("Phase and trigger time")), design_ = check(tr("Design")), colourBar_ = check(tr("Colour bar"));
  scaleBar_ = check(tr("Scale bar (mm)")), label_ = check(tr("Study label")), mark_ = check(tr("Research use only"));
  for (auto* c : {phase_, design_, colourBar_, scaleBar_, label_, mark_}) form->addRow(c);
  note_ = new QLineEdit(this);
  form->addRow(tr("Note"), note_);
  progress_ = new QProgressBar(this);
  progress_->setRange(0, 100);
  status_ = new QLabel(this);
  status_->setWordWrap(true);
  status_->setObjectName("exportStatus");
  form->addRow(progress_);
  form->addRow(status_);
  auto* buttons = new QDialogButtonBox(this);
  export_ = buttons->addButton(tr("Export"), QDialogButtonBox::AcceptRole);
  cancel_ = buttons->addButton(QDialogButtonBox::Cancel);
  form->addRow(buttons);
  connect(export_, &QPushButton::clicked, this, [this] { start(); });
  connect(cancel_, &QPushButton::clicked, this, [this] { running() ? cancel() : reject(); });
  timer_ = new QTimer(this);
  timer_->setInterval(50);
  connect(timer_, &QTimer::timeout, this, [this] { poll(); });
}

ExportDialog::~ExportDialog() {
  if (work_ && work_->result.valid()) {
    work_->progress.cancel();
    work_->result.wait();
  }
}

void ExportDialog::setOutput(const QString& path) { out_->setText(path); }
void ExportDialog::setSize(int width, int height) { width_->setValue(width), height_->setValue(height); }
void ExportDialog::setBeats(int beats) { beats_->setValue(beats); }
bool ExportDialog::running() const { return work_ && work_->result.valid(); }
QString ExportDialog::message() const { return status_->text(); }
void ExportDialog::cancel() {
  if (work_) work_->progress.cancel();
}

bool ExportDialog::start() {
  if (running()) return false;
  auto study = viewer_->studyInputs();
  auto fail = [this](const QString& s) {
    status_->setText(s);
    return false;
  };
  if (!study) return fail(tr("Open a study first."));
  if (out_->text().isEmpty()) return fail(tr("Name the file to write (its extension chooses the format)."));
  LoopOptions o;
  o.tiles = viewer_->exportTiles();
  o.width = width_->value(), o.height = height_->value(), o.beats = beats_->value();
  if (rate_->currentIndex() == 0) o.slowdown = rateValue_->value();
  else o.fps = rateValue_->value();
  o.compose.chain = chain_->isChecked();
  o.compose.history = history_->value();
  o.annotations = {phase_->isChecked(), design_->isChecked(), colourBar_->isChecked(), scaleBar_->isChecked(), label_->isChecked(), mark_->isChecked(),
                   note_->text().toStdString()};
  try {
    refuseLoopThatCannotFit(o, study->phases(), out_->text().toStdString());  // validates the options too, before any frame
    for (const auto& t : o.tiles)
      if ((t.design.usesMotion() || o.compose.chain) && !study->motion()) return fail(tr("The motion is still being computed; export once it is ready."));
  } catch (const std::exception& e) {
    return fail(QString::fromUtf8(e.what()));
  }
  work_ = std::make_unique<Work>();
  work_->out = out_->text();
  const std::filesystem::path out = work_->out.toStdString();
  Work* w = work_.get();
  w->result = std::async(std::launch::async, [study, o, out, w] {
    lowerThisThreadPriority();
    return exportLoop(study, o, out, w->progress);
  });
  export_->setEnabled(false);
  status_->setText(tr("Exporting…"));
  timer_->start();
  return true;
}

void ExportDialog::poll() {
  if (!work_) return timer_->stop();
  progress_->setValue(int(100 * work_->fraction.load()));
  if (work_->result.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return;
  timer_->stop();
  export_->setEnabled(true);
  bool ok = false;
  QString sentence;
  try {
    const LoopResult r = work_->result.get();
    ok = true;
    sentence = tr("Exported %1 frames (%2 × %3, %4 frames/s, %5) to %6.")
                   .arg(r.frames)
                   .arg(r.width)
                   .arg(r.height)
                   .arg(r.fps, 0, 'f', 2)
                   .arg(render::loopFormatName(r.format))
                   .arg(work_->out);
  } catch (const Cancelled&) {
    sentence = tr("Export cancelled; nothing was written.");
  } catch (const std::exception& e) {
    sentence = QString::fromUtf8(e.what());
  }
  work_.reset();
  status_->setText(sentence);
  emit finished(ok, sentence);
}

} // namespace motiontf::gui
