#include "StudyViewer.h"

#include "AtomicFile.h"
#include "BackgroundWork.h"
#include "DesignHistory.h"
#include "FramePipeline.h"
#include "FrameWorker.h"
#include "OpacityCurveEditor.h"
#include "SeriesTableModel.h"
#include "SessionFile.h"
#include "ViewerControls.h"
#include "ViewportScene.h"

#include <QCheckBox>
#include <QComboBox>
#include <QDoubleSpinBox>
#include <QFileDialog>
#include <QGridLayout>
#include <QHBoxLayout>
#include <QKeyEvent>
#include <QLabel>
#include <QLineEdit>
#include <QProgressBar>
#include <QPushButton>
#include <QScrollArea>
#include <QSlider>
#include <QTableView>
#include <QTimer>
#include <QVTKOpenGLNativeWidget.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <optional>
#include <sstream>

namespace motiontf::gui {

// One viewport: its design and history, its VTK scene, its frame worker.
struct Viewport {
  tf::TfDesign design = tf::preset("fig10-standard-dvr");
  DesignHistory history;
  std::unique_ptr<ViewportScene> scene;
  FrameWorker worker;
  bool standardDvr = false;
  int phaseOffset = 0;         // when phases are unlinked
  bool dirty = false;          // a frame was asked for while the worker was busy
  bool showing = false;        // the job in flight is one to show (not a background fill)
  StudyViewer::ShownFrame shown;
};

struct StudyViewer::Impl {
  std::shared_ptr<const Cine4D> cine;
  std::shared_ptr<LoadedInput> loaded;           // keeps what the cine came with
  std::shared_ptr<render::StudyInputs> study;
  std::shared_ptr<const flow::MotionResult> motion;
  BackgroundWork* work = nullptr;
  ViewerControls ui;
  render::ComposeSettings compose;
  std::vector<std::unique_ptr<Viewport>> viewports;
  int phase = 0, visible = 1, active = 0;
  bool linked = true, phasesLinked = true;
  bool interactive = false;  // the camera is moving: half resolution, refined when it rests
  bool renderPending = false;
  QTimer *refine = nullptr, *framePoll = nullptr, *playTimer = nullptr;
  QString error;
  std::string source;                  // what openStudy was given (for sessions)
  std::optional<Session> pendingSession;  // applied once the study has loaded
  Viewport& current() { return *viewports[size_t(active)]; }
};

StudyViewer::StudyViewer(QWidget* parent) : QWidget(parent), d_(std::make_unique<Impl>()) {
  buildUi();
  connectWork();
}

StudyViewer::~StudyViewer() {
  for (auto& v : d_->viewports) v->worker.wait();
}

void StudyViewer::buildUi() {
  Impl& d = *d_;
  d.ui = buildViewerControls(this);
  ViewerControls& c = d.ui;
  auto* viewArea = new QWidget(this);
  auto* grid = new QGridLayout(viewArea);
  grid->setContentsMargins(0, 0, 0, 0);
  grid->setSpacing(2);
  for (int i = 0; i < 4; ++i) {
    auto vp = std::make_unique<Viewport>();
    vp->scene = std::make_unique<ViewportScene>(viewArea, i, [this, i] { cameraMoved(i); });
    grid->addWidget(vp->scene->widget(), i / 2, i % 2);
    d.viewports.push_back(std::move(vp));
  }
  setViewportCount(1);
  auto* layout = new QHBoxLayout(this);
  auto* scroll = new QScrollArea(this);  // the controls scroll when the window is short
  scroll->setWidget(c.panel);
  scroll->setWidgetResizable(true);
  scroll->setFrameShape(QFrame::NoFrame);
  scroll->setHorizontalScrollBarPolicy(Qt::ScrollBarAlwaysOff);
  scroll->setFixedWidth(c.panel->width() + 16);
  layout->addWidget(scroll);
  layout->addWidget(viewArea, 1);

  d.framePoll = new QTimer(this);
  d.framePoll->setInterval(4);
  connect(d.framePoll, &QTimer::timeout, this, [this] { pollFrames(); });
  d.refine = new QTimer(this);
  d.refine->setSingleShot(true);
  d.refine->setInterval(250);
  connect(d.refine, &QTimer::timeout, this, [this] {
    d_->interactive = false;
    requestRender();
  });
  d.playTimer = new QTimer(this);
  d.playTimer->setTimerType(Qt::PreciseTimer);
  connect(d.playTimer, &QTimer::timeout, this, [this] { advancePlayback(); });
  setFramesPerSecond(15);
  connect(c.playButton, &QPushButton::clicked, this, [this] { isPlaying() ? pause() : play(); });
  connect(c.slider, &QSlider::valueChanged, this, [this](int v) { setPhase(v); });
  connect(c.layout, QOverload<int>::of(&QComboBox::activated), this, [this](int k) { setViewportCount(k == 0 ? 1 : k == 1 ? 2 : 4); });
  connect(c.presets, &QComboBox::textActivated, this, [this](const QString& n) { setPreset(n); });
  connect(c.opacityEdit, &QLineEdit::textEdited, this, [this](const QString& t) { setOpacityExpression(t); });
  connect(c.colourEdit, &QLineEdit::textEdited, this, [this](const QString& t) { setColourExpression(t); });
  connect(c.colourMap, &QComboBox::textActivated, this, [this](const QString& n) { setColourMap(n); });
  connect(c.curve, &OpacityCurveEditor::curveChanged, this, [this](const OpacityCurveEditor::Points& p) { setOpacityCurve(p); });
  connect(c.undoButton, &QPushButton::clicked, this, [this] { undo(); });
  connect(c.redoButton, &QPushButton::clicked, this, [this] { redo(); });
  connect(c.saveDesign, &QPushButton::clicked, this, [this] {
    const QString f = QFileDialog::getSaveFileName(this, tr("Save the design"), {}, tr("Designs (*.json)"));
    if (!f.isEmpty()) saveDesign(f);
  });
  connect(c.loadDesign, &QPushButton::clicked, this, [this] {
    const QString f = QFileDialog::getOpenFileName(this, tr("Load a design"), {}, tr("Designs (*.json)"));
    if (!f.isEmpty()) loadDesign(f);
  });
  connect(c.cancel, &QPushButton::clicked, this, [this] { cancelWork(); });
  connect(c.dvrToggle, &QCheckBox::toggled, this, [this](bool on) { setStandardDvr(activeViewport(), on); });
  connect(c.fps, QOverload<double>::of(&QDoubleSpinBox::valueChanged), this, [this](double v) { setFramesPerSecond(v); });
  connect(c.linkCameras, &QCheckBox::toggled, this, [this](bool on) { setCamerasLinked(on); });
  connect(c.linkPhases, &QCheckBox::toggled, this, [this](bool on) { setPhasesLinked(on); });
  connect(c.shortAxis, &QPushButton::clicked, this, [this] { setStandardView(View::ShortAxis); });
  connect(c.longAxis, &QPushButton::clicked, this, [this] { setStandardView(View::LongAxis); });
  connect(c.resetView, &QPushButton::clicked, this, [this] { setStandardView(View::Reset); });
  setFocusPolicy(Qt::StrongFocus);  // keys: see keyPressEvent
}

void StudyViewer::connectWork() {
  Impl& d = *d_;
  d.work = new BackgroundWork(this);
  auto idle = [this] {
    d_->ui.progress->setVisible(false), d_->ui.cancel->setVisible(false);
  };
  connect(d.work, &BackgroundWork::progress, this, [this](double f, const QString& what) {
    d_->ui.progress->setValue(int(100 * f));
    d_->ui.status->setText(what);
  });
  connect(d.work, &BackgroundWork::loaded, this, [this, idle](std::shared_ptr<LoadedInput> in) {
    idle();
    d_->loaded = in;
    if (in->scan) {
      d_->ui.seriesModel->setScan(std::move(*in->scan));
      d_->ui.seriesTable->setVisible(true);
      d_->ui.seriesTable->selectRow(d_->ui.seriesModel->selectedRow());
    } else {
      d_->ui.seriesTable->setVisible(false);
    }
    setStudy(std::shared_ptr<const Cine4D>(in, &in->cine));
    applySession();
    emit studyLoaded();
  });
  connect(d.work, &BackgroundWork::loadFailed, this, [this, idle](const QString& sentence) {
    idle();
    d_->ui.status->setText(sentence);
    emit loadFailed(sentence);
  });
  connect(d.work, &BackgroundWork::loadCancelled, this, [this, idle] {
    idle();
    d_->ui.status->setText(tr("Loading cancelled."));
  });
  connect(d.work, &BackgroundWork::motionReady, this, [this, idle](std::shared_ptr<const flow::MotionResult> m, bool fromCache) {
    idle();
    d_->motion = m;
    if (d_->study) d_->study->setMotion(std::shared_ptr<const MotionField4D>(m, &m->field));
    d_->ui.status->setText(tr("Motion ready (%1).").arg(fromCache ? tr("from the cache") : tr("computed and cached")));
    updateHistogram();
    emit motionReady();
    requestRender();
  });
  connect(d.work, &BackgroundWork::motionFailed, this, [this, idle](const QString& sentence) {
    idle();
    d_->ui.status->setText(sentence);
  });
  connect(d.work, &BackgroundWork::motionCancelled, this, [this, idle] {
    idle();
    d_->ui.status->setText(tr("Motion cancelled; designs that read mu or gmu cannot be shown."));
  });
}

void StudyViewer::openStudy(const QString& pathOrScene) {
  d_->source = pathOrScene.toStdString();
  d_->work->load(d_->source);
  d_->ui.progress->setValue(0);
  d_->ui.progress->setVisible(true), d_->ui.cancel->setVisible(true);
  d_->ui.status->setText(tr("Loading…"));
}

void StudyViewer::setStudy(std::shared_ptr<const Cine4D> cine) {
  Impl& d = *d_;
  pause();
  d.work->dropMotion();
  d.motion.reset();
  d.cine = std::move(cine);
  d.study = std::make_shared<render::StudyInputs>(*d.cine, d.cine);
  for (auto& vp : d.viewports) {
    vp->worker.setStudy(d.study, d.compose);  // waits for the frame in flight on the old study
    vp->dirty = vp->showing = false;
    vp->shown = {};
    vp->scene->setStudy(d.study->grid());
  }
  d.phase = 0;
  const auto& g = d.cine->geometry();
  d.ui.slider->blockSignals(true);
  d.ui.slider->setRange(0, int(g.size[3]) - 1);
  d.ui.slider->setValue(0);
  d.ui.slider->setEnabled(true);
  d.ui.slider->blockSignals(false);
  startMotionIfNeeded();
  refreshEditor();
  requestRender();
}

void StudyViewer::applySession() {
  Impl& d = *d_;
  if (!d.pendingSession) return;
  const Session s = std::move(*d.pendingSession);
  d.pendingSession.reset();
  setViewportCount(s.viewports);
  setCamerasLinked(s.camerasLinked);
  for (std::size_t i = 0; i < s.views.size(); ++i) {
    Viewport& vp = *d.viewports[i];
    vp.design = s.views[i].design;
    vp.standardDvr = s.views[i].standardDvr;
    vp.scene->setCameraState(s.views[i].camera);
  }
  setActiveViewport(0);
  setPhase(s.phase);
  startMotionIfNeeded();
  requestRender();
}

bool StudyViewer::hasStudy() const { return d_->cine != nullptr; }
QString StudyViewer::studyLabel() const { return d_->cine ? QString::fromStdString(d_->cine->studyLabel) : QString(); }
QString StudyViewer::studySource() const { return QString::fromStdString(d_->source); }
bool StudyViewer::hasMotion() const { return d_->motion != nullptr; }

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
  if (record && design.key() != v.design.key()) v.history.record(v.design);
  const bool opacityChanged = design.opacity.text() != v.design.opacity.text();
  v.design = design;
  d_->ui.undoButton->setEnabled(v.history.canUndo()), d_->ui.redoButton->setEnabled(v.history.canRedo());
  if (opacityChanged) QTimer::singleShot(0, this, [this] { updateHistogram(); });  // after the render request: the frame comes first
  d_->error.clear();
  d_->ui.errorLabel->clear();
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

void StudyViewer::updateHistogram() {
  Impl& d = *d_;
  const tf::TfDesign& des = d.current().design;
  if (!d.study || (des.usesMotion() && !d.motion)) return d.ui.curve->setHistogram({});
  const AttributeSet uses = des.opacity.attributes();
  const render::FrameVolumes fv = d.study->volumes(std::size_t(d.phase), uses, false);
  std::vector<double> bins(64, 0.0);
  for (std::size_t i = 0; i < fv.grid.count(); i += 3) {
    tf::AttributeSample a;
    if (uses & tf::UsesI) a.I = fv.attributes[0][i];
    if (uses & tf::UsesGI) a.gI = fv.attributes[1][i];
    if (uses & tf::UsesMu) a.mu = fv.attributes[2][i];
    if (uses & tf::UsesGMu) a.gmu = fv.attributes[3][i];
    bins[std::min<std::size_t>(63, std::size_t(std::clamp(des.opacity.evaluate(a), 0.0, 1.0) * 64))] += 1;
  }
  d.ui.curve->setHistogram(bins);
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
int StudyViewer::phase() const { return d_->phase; }
int StudyViewer::phaseCount() const { return d_->cine ? int(d_->cine->geometry().size[3]) : 0; }

void StudyViewer::setViewportCount(int n) {
  d_->visible = n >= 4 ? 4 : n >= 2 ? 2 : 1;
  d_->ui.layout->setCurrentIndex(d_->visible == 1 ? 0 : d_->visible == 2 ? 1 : 2);
  if (d_->active >= d_->visible) setActiveViewport(0);
  for (int i = 0; i < 4; ++i) d_->viewports[size_t(i)]->scene->widget()->setVisible(i < d_->visible);
  startMotionIfNeeded();
  requestRender();
}

int StudyViewer::viewportCount() const { return d_->visible; }

void StudyViewer::setActiveViewport(int i) {
  d_->active = std::clamp(i, 0, d_->visible - 1);
  d_->error.clear();
  d_->ui.errorLabel->clear();
  refreshEditor();
}

int StudyViewer::activeViewport() const { return d_->active; }

void StudyViewer::setStandardDvr(int i, bool on) {
  d_->viewports[size_t(std::clamp(i, 0, 3))]->standardDvr = on;
  if (i == d_->active) d_->ui.dvrToggle->setChecked(on);
  requestRender();
}

bool StudyViewer::standardDvr(int i) const { return d_->viewports[size_t(std::clamp(i, 0, 3))]->standardDvr; }

void StudyViewer::setCamerasLinked(bool linked) {
  d_->linked = linked;
  if (d_->ui.linkCameras->isChecked() != linked) d_->ui.linkCameras->setChecked(linked);
}

void StudyViewer::setPhasesLinked(bool linked) {
  d_->phasesLinked = linked;
  if (d_->ui.linkPhases->isChecked() != linked) d_->ui.linkPhases->setChecked(linked);
  if (linked)
    for (auto& vp : d_->viewports) vp->phaseOffset = 0;
  requestRender();
}

int StudyViewer::viewportPhase(int i) const {
  const int n = std::max(1, phaseCount());
  return ((d_->phase + d_->viewports[size_t(std::clamp(i, 0, 3))]->phaseOffset) % n + n) % n;
}

void StudyViewer::rotateViewport(int i, double degrees) { d_->viewports[size_t(std::clamp(i, 0, 3))]->scene->azimuth(degrees); }

void StudyViewer::setStandardView(View which) {
  Impl& d = *d_;
  if (!d.cine) return;
  const render::VolumeGrid grid = d.study->grid();
  auto axis = [&](int a) { return std::array<double, 3>{grid.direction[size_t(a)], grid.direction[size_t(3 + a)], grid.direction[size_t(6 + a)]}; };
  const auto rowAxis = axis(0), colAxis = axis(1), normal = axis(2);
  std::array<double, 3> centre{};
  for (int r = 0; r < 3; ++r) {
    centre[size_t(r)] = grid.originMm[size_t(r)];
    for (int a = 0; a < 3; ++a) centre[size_t(r)] += grid.direction[size_t(3 * r + a)] * 0.5 * double(grid.size[size_t(a)] - 1) * grid.spacingMm[size_t(a)];
  }
  ViewportScene& s = *d.current().scene;
  if (which == View::ShortAxis) s.lookAlong(centre, normal, {-colAxis[0], -colAxis[1], -colAxis[2]});  // rows down, as the scanner shows them
  else if (which == View::LongAxis) s.lookAlong(centre, rowAxis, normal);
  else s.resetCamera();
}

std::array<double, 3> StudyViewer::viewDirection(int i) const { return d_->viewports[size_t(std::clamp(i, 0, 3))]->scene->viewDirection(); }
std::array<double, 3> StudyViewer::cameraPosition(int i) const { return d_->viewports[size_t(std::clamp(i, 0, 3))]->scene->cameraPosition(); }

QString StudyViewer::saveSession(const QString& path) const {
  Session s;
  s.study = d_->source, s.viewports = d_->visible, s.camerasLinked = d_->linked, s.phase = d_->phase;
  for (const auto& vp : d_->viewports) s.views.push_back({vp->design, vp->standardDvr, vp->scene->cameraState()});
  try {
    writeFileAtomically(path.toStdString(), [&](const std::filesystem::path& tmp) {
      std::ofstream out(tmp);
      out << sessionToJson(s);
      return bool(out.flush());
    });
    return {};
  } catch (const std::exception& e) {
    return QString::fromUtf8(e.what());
  }
}

QString StudyViewer::restoreSession(const QString& path) {
  std::ifstream in(path.toStdString());
  if (!in) return tr("%1: cannot be read").arg(path);
  std::stringstream text;
  text << in.rdbuf();
  try {
    Session s = parseSession(text.str(), path.toStdString());  // refused before anything changes
    openStudy(QString::fromStdString(s.study));
    d_->pendingSession = std::move(s);
    return {};
  } catch (const std::exception& e) {
    return QString::fromUtf8(e.what());
  }
}

void StudyViewer::setPhase(int p) {
  Impl& d = *d_;
  if (!d.cine) return;
  p = std::clamp(p, 0, phaseCount() - 1);
  if (p == d.phase && !d.viewports[0]->scene->frame().isNull()) return;
  d.phase = p;
  d.ui.slider->blockSignals(true);
  d.ui.slider->setValue(p);
  d.ui.slider->blockSignals(false);
  emit phaseChanged(p);
  requestRender();
}

void StudyViewer::play() {
  if (!d_->cine) return;
  d_->playTimer->start();
  d_->ui.playButton->setText(tr("Pause"));
}

void StudyViewer::pause() {
  d_->playTimer->stop();
  d_->ui.playButton->setText(tr("Play"));
}

bool StudyViewer::isPlaying() const { return d_->playTimer->isActive(); }

void StudyViewer::setFramesPerSecond(double fps) {
  d_->playTimer->setInterval(int(std::lround(1000.0 / std::clamp(fps, 0.5, 60.0))));
  if (std::abs(d_->ui.fps->value() - fps) > 1e-9) d_->ui.fps->setValue(fps);
}

double StudyViewer::framesPerSecond() const { return d_->ui.fps->value(); }

void StudyViewer::advancePlayback() {
  // The next phase only once every visible viewport shows the last one: no phase is skipped.
  for (int i = 0; i < d_->visible; ++i) {
    const Viewport& v = *d_->viewports[size_t(i)];
    if (v.dirty || (v.showing && v.worker.busy())) return;
  }
  if (d_->renderPending) return;
  setPhase((phase() + 1) % std::max(1, phaseCount()));
}

void StudyViewer::setChainOfFlow(bool on) {
  d_->compose.chain = on;
  for (auto& vp : d_->viewports) vp->worker.setComposeSettings(d_->compose);
  startMotionIfNeeded();
  requestRender();
}

StudyViewer::ShownFrame StudyViewer::shownFrame(int i) const { return d_->viewports[size_t(std::clamp(i, 0, 3))]->shown; }
bool StudyViewer::cycleComplete(int i) const {
  const Viewport& v = *d_->viewports[size_t(std::clamp(i, 0, 3))];
  return !v.worker.busy() && v.worker.cycleComplete();
}

QImage StudyViewer::currentFrame(int i) const { return d_->viewports[size_t(i < 0 ? d_->active : std::clamp(i, 0, 3))]->scene->frame(); }

bool StudyViewer::isRendering() const {
  if (d_->renderPending) return true;
  for (const auto& vp : d_->viewports)
    if ((vp->showing && vp->worker.busy()) || vp->dirty) return true;
  return false;
}

bool StudyViewer::isBusy() const { return d_->work->loading() || d_->work->computingMotion(); }
void StudyViewer::cancelWork() { d_->work->cancel(); }

void StudyViewer::startMotionIfNeeded() {
  Impl& d = *d_;
  if (!d.cine || d.motion || d.work->computingMotion()) return;
  bool needed = d.compose.chain;  // the chain follows the motion, whatever the design reads
  for (int i = 0; i < d.visible; ++i) needed = needed || d.viewports[size_t(i)]->design.usesMotion();
  if (!needed) return;
  d.work->computeMotion(d.cine);
  d.ui.progress->setValue(0);
  d.ui.progress->setVisible(true), d.ui.cancel->setVisible(true);
}

void StudyViewer::keyPressEvent(QKeyEvent* e) {
  // Space plays or pauses, the arrows step one phase (the cycle wraps). Keys
  // typed into the expression editors never reach here.
  const int n = phaseCount();
  auto step = [&](int by) {
    if (!n) return;
    if (d_->phasesLinked) return setPhase((phase() + by + n) % n);
    d_->current().phaseOffset = (d_->current().phaseOffset + by + n) % n;  // only the active viewport moves
    requestRender();
  };
  if (e->key() == Qt::Key_Space) isPlaying() ? pause() : play();
  else if (e->key() == Qt::Key_Right) step(1);
  else if (e->key() == Qt::Key_Left) step(-1);
  else return QWidget::keyPressEvent(e);
  e->accept();
}

void StudyViewer::cameraMoved(int i) {
  Impl& d = *d_;
  d.interactive = true;
  d.refine->start();
  if (d.linked)
    for (int k = 0; k < 4; ++k)
      if (k != i) d.viewports[size_t(k)]->scene->copyCameraFrom(*d.viewports[size_t(i)]->scene);
  requestRender();
}

void StudyViewer::requestRender() {
  if (d_->renderPending) return;
  d_->renderPending = true;
  QTimer::singleShot(0, this, [this] { renderNow(); });
}

void StudyViewer::renderNow() {
  Impl& d = *d_;
  d.renderPending = false;
  if (!d.cine || !isVisible()) return;
  for (int i = 0; i < d.visible; ++i) renderViewport(i);
  const double t = d.cine->triggerTimesMs.size() > size_t(d.phase) ? d.cine->triggerTimesMs[size_t(d.phase)] : 0.0;
  QString rate;
  if (d.cine->rrIntervalMs > 0) rate = tr("   heart rate %1 bpm").arg(60000.0 / d.cine->rrIntervalMs, 0, 'f', 0);
  d.ui.phaseLabel->setText(
      tr("%1   phase %2 / %3   %4 ms%5").arg(QString::fromStdString(d.cine->studyLabel)).arg(d.phase + 1).arg(phaseCount()).arg(t, 0, 'f', 0).arg(rate));
}

void StudyViewer::renderViewport(int i) {
  Impl& d = *d_;
  Viewport& v = *d.viewports[size_t(i)];
  const int vphase = viewportPhase(i);
  v.scene->setColourBar(v.design);
  if (v.design.usesMotion() && !d.motion) return v.scene->showMessage(QString::fromStdString(v.design.name + ": computing motion..."));
  if (v.standardDvr) {
    v.dirty = false;
    v.scene->showStandardDvr(d.study->attributes().get(Attribute::I, size_t(vphase)), d.cine->geometry(), v.design,
                             tr("standard DVR (VTK vtkSmartVolumeMapper)\nintensity through the %1 map\nphase %2 / %3")
                                 .arg(QString::fromStdString(v.design.colourMap.name()))
                                 .arg(vphase + 1)
                                 .arg(phaseCount()));
    return;
  }
  if (v.worker.busy()) {  // one job at a time: asked again when it lands
    v.dirty = true;
    d.framePoll->start();
    return;
  }
  v.dirty = false;
  const auto [fullW, fullH] = v.scene->windowSize();
  FrameJob job{{v.design, v.scene->camera(d.interactive), {}}, std::size_t(vphase), isPlaying() ? FrameJob::Kind::ShowWithHistory : FrameJob::Kind::Show,
               fullW, fullH};
  v.showing = v.worker.start(std::move(job));
  d.framePoll->start();
}

void StudyViewer::pollFrames() {
  Impl& d = *d_;
  bool busy = false, shown = false;
  for (int i = 0; i < 4; ++i) {
    Viewport& v = *d.viewports[size_t(i)];
    if (std::optional<FrameResult> r = v.worker.take()) {
      const bool wasShow = v.showing;
      v.showing = false;
      if (!r->error.empty()) {
        d.ui.status->setText(QString::fromStdString(r->error));
      } else if (wasShow && r->frame && i < d.visible) {
        // A still frame stays as it was made; the cycle's composed frames show once it plays or steps.
        const auto& f = *r->frame;
        const double t = d.cine->triggerTimesMs.size() > f.phase ? d.cine->triggerTimesMs[f.phase] : 0.0;
        v.scene->showFrame(f, r->job.fullW, r->job.fullH,
                           tr("%1\nopacity %2\nphase %3 / %4   %5 ms   %6")
                               .arg(QString::fromStdString(r->job.view.design.name), QString::fromStdString(r->job.view.design.opacity.text()))
                               .arg(f.phase + 1)
                               .arg(phaseCount())
                               .arg(t, 0, 'f', 0)
                               .arg(QString::fromStdString(d.cine->studyLabel)));
        v.shown = {int(f.phase), f.history, r->fullHistory, f.fromCache};
        shown = true;
      }
    }
    if (v.worker.busy()) {
      busy = true;
      continue;
    }
    if (i >= d.visible || !d.cine) continue;
    if (v.dirty) {
      renderViewport(i);
    } else if (!d.interactive && !v.standardDvr && !v.worker.cycleComplete() && !(v.design.usesMotion() && !d.motion)) {
      // The camera rests: fill the cycle in the background, from this phase on.
      const auto [fullW, fullH] = v.scene->windowSize();
      v.worker.start({{v.design, v.scene->camera(false), {}}, std::size_t(viewportPhase(i)), FrameJob::Kind::Fill, fullW, fullH});
    }
    busy = busy || v.worker.busy();
  }
  if (!busy) d.framePoll->stop();
  if (shown) emit frameRendered();
}

} // namespace motiontf::gui
