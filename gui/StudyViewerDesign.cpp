// The study viewer's design editor: expressions, presets, colour map,
// opacity curve and its histogram, undo and redo, design files.
#include "StudyViewerImpl.h"
#include "ThreadPriority.h"

#include "OpacityCurveEditor.h"
#include "SeriesTableModel.h"

#include <QCheckBox>
#include <QComboBox>
#include <QDoubleSpinBox>
#include <QLabel>
#include <QLineEdit>
#include <QProgressBar>
#include <QPushButton>
#include <QSlider>

#include <algorithm>
#include <cmath>

namespace motiontf::gui {

void StudyViewer::showError(const QString& sentence) {
  d_->error = sentence;
  d_->ui.errorLabel->setText(sentence);
}

QString StudyViewer::editExpression(const QString& text, bool opacity) {
  tf::TfDesign next = d_->current().design;
  QLineEdit* edit = opacity ? d_->ui.opacityEdit : d_->ui.colourEdit;
  try {
    tf::Expression e = tf::Expression::parse(text.toStdString());
    if (opacity && e.isColour()) throw tf::ExpressionError(0, "opacity must be a number; lut(...) gives a colour");
    (opacity ? next.opacity : next.colour) = std::move(e);
  } catch (const tf::ExpressionError& e) {
    showError((opacity ? tr("Opacity: %1") : tr("Colour: %1")).arg(QString::fromUtf8(e.what())));
    return d_->error;
  }
  next.name = "custom";
  if (edit->text() != text) edit->setText(text);
  applyDesign(next);
  return {};
}

QString StudyViewer::setOpacityExpression(const QString& text) { return editExpression(text, true); }
QString StudyViewer::setColourExpression(const QString& text) { return editExpression(text, false); }
bool StudyViewer::setPreset(const QString& name) { return setViewportPreset(d_->active, name); }

bool StudyViewer::setViewportPreset(int i, const QString& name) {
  if (i < 0 || i >= 4) return false;
  try {
    const tf::TfDesign p = tf::preset(name.toStdString());
    const int keep = d_->active;
    d_->active = i;
    applyDesign(p);
    d_->active = keep;
    if (i == d_->active) refreshEditor();
    return true;
  } catch (const std::invalid_argument& e) {
    showError(QString::fromUtf8(e.what()));
    return false;
  }
}

void StudyViewer::applyDesign(const tf::TfDesign& design, bool record) {
  Viewport& v = d_->current();
  if (record && design.key() != v.design.key() && !d_->mergeEdit) v.history.record(v.design);
  d_->lastTextField = 0;  // the typing lambdas set it again after their own edit
  const bool opacityChanged = design.opacity.text() != v.design.opacity.text();
  v.design = design;
  d_->ui.undoButton->setEnabled(v.history.canUndo()), d_->ui.redoButton->setEnabled(v.history.canRedo());
  if (opacityChanged) QTimer::singleShot(0, this, [this] { updateHistogram(); });  // after the render request: the frame comes first
  d_->error.clear();
  d_->ui.errorLabel->clear();
  v.refineDue = false;  // a drag's pending refine was for the design before this one
  const auto now = std::chrono::steady_clock::now();
  v.dragging = now - v.lastEdit < Impl::kDragPause;
  v.lastEdit = now;
  v.preview = v.dragging || v.fullFrameMs > d_->editBudgetMs;
  startMotionIfNeeded();
  requestRender();
}

void StudyViewer::refreshEditor() {
  ViewerControls& c = d_->ui;
  const Viewport& v = d_->current();
  c.presets->setCurrentText(QString::fromStdString(v.design.name));
  c.colourEdit->setText(QString::fromStdString(v.design.colour.text()));
  c.opacityEdit->setText(QString::fromStdString(v.design.opacity.text()));
  c.colourMap->setCurrentText(QString::fromStdString(v.design.colourMap.name()));
  c.curve->setCurve(v.design.curve.points());
  c.undoButton->setEnabled(v.history.canUndo());
  c.redoButton->setEnabled(v.history.canRedo());
  c.dvrToggle->blockSignals(true);
  c.dvrToggle->setChecked(v.standardDvr);
  c.dvrToggle->blockSignals(false);
  updateHistogram();
}

namespace {

// The opacity expression's values over the phase (every third voxel), in 64 bins.
std::vector<double> opacityHistogram(render::StudyInputs& study, const tf::TfDesign& des, std::size_t phase) {
  const AttributeSet uses = des.opacity.attributes();
  const render::FrameVolumes fv = study.volumes(phase, uses, false);
  std::vector<double> bins(64, 0.0);
  for (std::size_t i = 0; i < fv.grid.count(); i += 3) {
    tf::AttributeSample a;
    if (uses & tf::UsesI) a.I = fv.attributes[0][i];
    if (uses & tf::UsesGI) a.gI = fv.attributes[1][i];
    if (uses & tf::UsesMu) a.mu = fv.attributes[2][i];
    if (uses & tf::UsesGMu) a.gmu = fv.attributes[3][i];
    if (uses & tf::UsesEv) a.ev = fv.attributes[4][i];
    bins[std::min<std::size_t>(63, std::size_t(std::clamp(des.opacity.evaluate(a), 0.0, 1.0) * 64))] += 1;
  }
  return bins;
}

} // namespace

void StudyViewer::updateHistogram() {
  Impl& d = *d_;
  const tf::TfDesign& des = d.current().design;
  if (!d.study || (des.usesMotion() && !d.motion)) return d.ui.curve->setHistogram({});
  // Off the GUI thread (the first use of an attribute computes it); one at a
  // time, asked again when it lands if the design changed meanwhile. Not
  // while the viewports make the frames an edit asked for: it would take a
  // core from them, and the frame comes first.
  if (d.histogram.valid()) {
    d.histogramAgain = true;
    return;
  }
  if (isRendering()) {
    d.histogramDeferred = true;
    d.histogramPoll->start();
    return;
  }
  d.histogramDeferred = false;
  d.histogram = std::async(std::launch::async, [study = d.study, des, phase = std::size_t(d.phase)] {
    lowerThisThreadPriority();
    return opacityHistogram(*study, des, phase);
  });
  d.histogramPoll->start();
}

void StudyViewer::pollHistogram() {
  Impl& d = *d_;
  if (!d.histogram.valid()) {
    if (!d.histogramDeferred) d.histogramPoll->stop();
    else if (!isRendering()) updateHistogram();
    return;
  }
  if (d.histogram.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return;
  d.histogramPoll->stop();
  try {
    d.ui.curve->setHistogram(d.histogram.get());
  } catch (const std::exception& e) {
    d.ui.curve->setHistogram({});
    showError(QString::fromUtf8(e.what()));
  }
  if (d.histogramAgain) {
    d.histogramAgain = false;
    updateHistogram();
  }
}

bool StudyViewer::setColourMap(const QString& name) {
  tf::TfDesign next = d_->current().design;
  try {
    next.colourMap = tf::colourMap(name.toStdString());
  } catch (const std::invalid_argument& e) {
    showError(QString::fromUtf8(e.what()));
    return false;
  }
  next.name = "custom";
  d_->ui.colourMap->setCurrentText(name);
  applyDesign(next);
  return true;
}

void StudyViewer::setOpacityCurve(const std::vector<std::pair<double, double>>& points) {
  tf::TfDesign next = d_->current().design;
  try {
    next.curve = tf::OpacityCurve(points);
  } catch (const std::invalid_argument& e) {
    return showError(QString::fromUtf8(e.what()));
  }
  next.name = "custom";
  if (d_->ui.curve->curve() != points) d_->ui.curve->setCurve(points);
  applyDesign(next);
}

std::vector<std::pair<double, double>> StudyViewer::opacityCurve() const { return d_->viewports[size_t(d_->active)]->design.curve.points(); }

std::string StudyViewer::designKey(int i) const { return d_->viewports[size_t(std::clamp(i, 0, 3))]->design.key(); }

void StudyViewer::undo() {
  Viewport& v = d_->current();
  if (!v.history.canUndo()) return;
  applyDesign(v.history.undo(v.design), false);
  refreshEditor();
}

void StudyViewer::redo() {
  Viewport& v = d_->current();
  if (!v.history.canRedo()) return;
  applyDesign(v.history.redo(v.design), false);
  refreshEditor();
}

bool StudyViewer::canUndo() const { return d_->viewports[size_t(d_->active)]->history.canUndo(); }
bool StudyViewer::canRedo() const { return d_->viewports[size_t(d_->active)]->history.canRedo(); }

QString StudyViewer::saveDesign(const QString& path) {
  try {
    tf::saveDesign(d_->current().design, path.toStdString());
    d_->ui.status->setText(tr("Design saved."));
    return {};
  } catch (const std::exception& e) {
    showError(QString::fromUtf8(e.what()));
    return d_->error;
  }
}

QString StudyViewer::loadDesign(const QString& path) {
  try {
    applyDesign(tf::loadDesign(path.toStdString()));
    refreshEditor();
    return {};
  } catch (const std::exception& e) {
    showError(QString::fromUtf8(e.what()));
    return d_->error;
  }
}

QString StudyViewer::designName() const { return QString::fromStdString(d_->viewports[size_t(d_->active)]->design.name); }
QString StudyViewer::viewportDesignName(int i) const { return QString::fromStdString(d_->viewports[size_t(std::clamp(i, 0, 3))]->design.name); }
QString StudyViewer::designError() const { return d_->error; }

} // namespace motiontf::gui
