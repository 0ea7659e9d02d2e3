#include "StudyViewerImpl.h"

#include "OpacityCurveEditor.h"
#include "SeriesReport.h"
#include "SeriesTableModel.h"

#include <QCheckBox>
#include <QComboBox>
#include <QDoubleSpinBox>
#include <QFileInfo>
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
#include <QVTKOpenGLStereoWidget.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <optional>
#include <sstream>

namespace motiontf::gui {

StudyViewer::StudyViewer(QWidget* parent) : QWidget(parent), d_(std::make_unique<Impl>()) {
  buildUi();
  connectWork();
  refreshEditor();  // the default design's curve and an empty history, before any study
}

StudyViewer::~StudyViewer() {
  for (auto& v : d_->viewports) v->worker.wait();
  if (d_->histogram.valid()) d_->histogram.wait();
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
    vp->scene = std::make_unique<ViewportScene>(viewArea, i, [this, i] { cameraMoved(i); }, [this] { requestRender(); });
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

  // The timers are named for the benchmarks' record of what held the GUI thread.
  d.framePoll = new QTimer(this);
  d.framePoll->setObjectName("framePoll");
  d.framePoll->setInterval(4);
  connect(d.framePoll, &QTimer::timeout, this, [this] { pollFrames(); });
  d.histogramPoll = new QTimer(this);
  d.histogramPoll->setObjectName("histogramPoll");
  d.histogramPoll->setInterval(10);
  connect(d.histogramPoll, &QTimer::timeout, this, [this] { pollHistogram(); });
  d.refine = new QTimer(this);
  d.refine->setObjectName("refine");
  d.refine->setSingleShot(true);
  d.refine->setInterval(250);
  connect(d.refine, &QTimer::timeout, this, [this] {
    d_->interactive = false;
    requestRender();
  });
  d.playTimer = new QTimer(this);
  d.playTimer->setObjectName("playTimer");
  d.playTimer->setTimerType(Qt::PreciseTimer);
  connect(d.playTimer, &QTimer::timeout, this, [this] { advancePlayback(); });
  setFramesPerSecond(15);
  connect(c.playButton, &QPushButton::clicked, this, [this] { isPlaying() ? pause() : play(); });
  connect(c.slider, &QSlider::valueChanged, this, [this](int v) { setPhase(v); });
  connect(c.layout, QOverload<int>::of(&QComboBox::activated), this, [this](int k) { setViewportCount(k == 0 ? 1 : k == 1 ? 2 : 4); });
  connect(c.presets, &QComboBox::textActivated, this, [this](const QString& n) { setPreset(n); });
  auto typed = [this](int field, const QString& t) {
    Impl& d = *d_;
    const auto now = std::chrono::steady_clock::now();
    d.mergeEdit = d.lastTextField == field && now - d.lastTextEdit < Impl::kTypingPause;
    const QString error = field == 1 ? setOpacityExpression(t) : setColourExpression(t);
    d.mergeEdit = false;
    // A run goes on from an edit that was applied (and so recorded, or merged
    // into one that was); a keystroke that does not parse yet applies nothing.
    if (error.isEmpty()) d.lastTextField = field, d.lastTextEdit = now;  // after applyDesign, which forgets it
  };
  connect(c.opacityEdit, &QLineEdit::textEdited, this, [typed](const QString& t) { typed(1, t); });
  connect(c.colourEdit, &QLineEdit::textEdited, this, [typed](const QString& t) { typed(2, t); });
  connect(c.colourMap, &QComboBox::textActivated, this, [this](const QString& n) { setColourMap(n); });
  connect(c.curve, &OpacityCurveEditor::curveChanged, this, [this, curve = c.curve](const OpacityCurveEditor::Points& p) {
    d_->mergeEdit = curve->dragging() && curve->gesture() == d_->lastCurveGesture;
    d_->lastCurveGesture = curve->gesture();
    setOpacityCurve(p);
    d_->mergeEdit = false;
  });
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
  connect(c.computeMotion, &QPushButton::clicked, this, [this] { computeMotionAgain(); });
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
    d_->source = in->source;  // the folder a study reference led to
    d_->remembered = rememberedStudy(in->source, in->scan ? &*in->scan : nullptr);
    if (in->scan) {
      d_->ui.seriesModel->setScan(std::move(*in->scan));
      d_->ui.seriesTable->setVisible(true);
      d_->ui.seriesTable->selectRow(d_->ui.seriesModel->selectedRow());
    } else {
      d_->ui.seriesTable->setVisible(false);
    }
    setStudy(std::shared_ptr<const Cine4D>(in, &in->cine));
    applySession();
    // What the loader noticed (a series left out, phases ordered without
    // trigger times): in the status, and whole in its tooltip.
    QStringList notes;
    for (const auto& w : in->cine.warnings) notes << QString::fromStdString(w);
    d_->loadNotes = notes.isEmpty() ? QString() : tr(" Note: %1").arg(notes.join(" "));
    d_->ui.status->setText(d_->loadNotes.trimmed());
    d_->ui.status->setToolTip(notes.join("\n"));
    emit studyLoaded();
  });
  connect(d.work, &BackgroundWork::loadFailed, this, [this, idle](const QString& sentence) {
    idle();
    d_->pendingSession.reset();  // the session was for the study that did not load
    d_->ui.status->setText(sentence);
    emit loadFailed(sentence);
  });
  connect(d.work, &BackgroundWork::loadCancelled, this, [this, idle] {
    idle();
    d_->pendingSession.reset();
    d_->ui.status->setText(tr("Loading cancelled."));
    emit loadCancelled();
  });
  connect(d.work, &BackgroundWork::motionReady, this, [this, idle](std::shared_ptr<const flow::MotionResult> m, bool fromCache) {
    idle();
    d_->motion = m;
    if (d_->study) d_->study->setMotion(std::shared_ptr<const MotionField4D>(m, &m->field));
    d_->ui.status->setText(tr("Motion ready (%1).").arg(fromCache ? tr("from the cache") : tr("computed and cached")) + d_->loadNotes);
    updateHistogram();
    emit motionReady();
    requestRender();
  });
  connect(d.work, &BackgroundWork::motionFailed, this, [this, idle](const QString& sentence) {
    idle();
    d_->motionStopped = tr("motion failed");
    d_->ui.status->setText(sentence);
    d_->ui.computeMotion->setVisible(true);
    requestRender();
  });
  connect(d.work, &BackgroundWork::motionCancelled, this, [this, idle] {
    idle();
    d_->motionStopped = tr("motion cancelled");
    d_->ui.status->setText(tr("Motion cancelled; designs that read mu, gmu or ev cannot be shown until Compute motion."));
    d_->ui.computeMotion->setVisible(true);
    requestRender();
  });
}

void StudyViewer::openStudy(const QString& pathOrScene) {
  d_->pendingSession.reset();  // a session restored for a study that has not loaded yet is not for this one
  // A folder or file by its absolute path (the recent list and sessions
  // then find it from any working folder); a scene by its name.
  const QFileInfo asPath(pathOrScene);
  d_->source = (asPath.exists() ? asPath.absoluteFilePath() : pathOrScene).toStdString();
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
  d.motionStopped.clear();  // a new study's motion is computed afresh
  d.ui.computeMotion->setVisible(false);
  d.cine = std::move(cine);
  d.study = std::make_shared<render::StudyInputs>(*d.cine, d.cine);
  for (auto& vp : d.viewports) {
    vp->worker.setStudy(d.study, d.compose);  // waits for the frame in flight on the old study
    vp->dirty = vp->showing = vp->fallbackSaid = false;
    vp->shown = {};
    vp->fullFrameMs = vp->onScreenMs = Viewport::kNotMeasured;  // on this study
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
  setPhasesLinked(s.phasesLinked);
  if (!s.phasesLinked)
    for (std::size_t i = 0; i < s.views.size(); ++i) d.viewports[i]->phaseOffset = s.views[i].phaseOffset;
  setActiveViewport(0);
  setPhase(phaseCount() ? s.phase % phaseCount() : 0);
  startMotionIfNeeded();
  requestRender();
}

bool StudyViewer::hasStudy() const { return d_->cine != nullptr; }
QString StudyViewer::identityWarning() const {
  if (!d_->cine || !d_->loaded || !d_->loaded->scan) return {};
  const auto& scan = d_->ui.seriesModel->scan();
  const int row = d_->ui.seriesModel->selectedRow();
  if (row < 0 || row >= int(scan.series.size()) || !scan.series[std::size_t(row)].carriesIdentity) return {};
  return QString::fromStdString(dicom::identityNote(scan.series[std::size_t(row)], "File → Write anonymised copy… makes one and opens it"));
}

QString StudyViewer::studyLabel() const { return d_->cine ? QString::fromStdString(d_->cine->studyLabel) : QString(); }
QString StudyViewer::studySource() const { return QString::fromStdString(d_->source); }
QString StudyViewer::rememberedSource() const { return QString::fromStdString(d_->remembered); }
bool StudyViewer::hasMotion() const { return d_->motion != nullptr; }
void StudyViewer::setEditBudgetMs(double ms) { d_->editBudgetMs = std::max(0.0, ms); }
double StudyViewer::editBudgetMs() const { return d_->editBudgetMs; }
double StudyViewer::lastFullFrameMs(int i) const { return d_->viewports[size_t(std::clamp(i, 0, 3))]->fullFrameMs; }
double StudyViewer::lastOnScreenMs(int i) const { return d_->viewports[size_t(std::clamp(i, 0, 3))]->onScreenMs; }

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
  // The study on screen, as it is remembered (without identity): none has
  // been shown while the first one loads, or when it failed.
  if (d_->remembered.empty()) return tr("No study has been shown yet, so there is no session to save.");
  Session s;
  s.study = studyForSessionFile(d_->remembered, path.toStdString()), s.viewports = d_->visible, s.camerasLinked = d_->linked, s.phasesLinked = d_->phasesLinked, s.phase = d_->phase;
  for (const auto& vp : d_->viewports) s.views.push_back({vp->design, vp->standardDvr, vp->scene->cameraState(), vp->phaseOffset});
  try {
    writeSessionFile(s, path.toStdString());
    return {};
  } catch (const std::exception& e) {
    return QString::fromUtf8(e.what());
  }
}

QString StudyViewer::restoreSession(const QString& path) {
  std::ifstream in(path.toStdString());
  if (!in) return tr("%1: cannot be read").arg(path);
  // A session is a few kilobytes; anything past 1 MiB is not one, and is not read.
  if (QFileInfo(path).size() > (1 << 20)) return tr("%1: larger than 1 MiB, which no session is; not read").arg(path);
  std::stringstream text;
  text << in.rdbuf();
  try {
    Session s = parseSession(text.str(), path.toStdString());  // refused before anything changes
    openStudy(QString::fromStdString(studyFromSessionFile(s.study, path.toStdString())));
    d_->pendingSession = std::move(s);
    return {};
  } catch (const std::exception& e) {
    return QString::fromUtf8(e.what());
  }
}

bool StudyViewer::isBusy() const { return d_->work->loading() || d_->work->computingMotion(); }
// The work the progress bar shows: a load while one runs (the open study's
// motion, if it is computed meanwhile, goes on), else the motion.
void StudyViewer::cancelWork() {
  if (d_->work->loading()) d_->work->cancelLoad();
  else d_->work->cancelMotion();
}

void StudyViewer::computeMotionAgain() {
  d_->motionStopped.clear();
  d_->ui.computeMotion->setVisible(false);
  startMotionIfNeeded();
  requestRender();
}

void StudyViewer::startMotionIfNeeded() {
  Impl& d = *d_;
  if (!d.cine || d.motion || d.work->computingMotion() || !d.motionStopped.isEmpty()) return;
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

} // namespace motiontf::gui
