#include "StudyViewer.h"

#include "Attributes.h"
#include "Compose.h"
#include "FrameVolumes.h"
#include "FrameImage.h"
#include "ImportError.h"
#include "OpacityCurveEditor.h"
#include "MotionTask.h"
#include "OpenCLContext.h"
#include "RayCaster.h"
#include "RayCasterOpenCL.h"
#include "Scene.h"
#include "SeriesTableModel.h"
#include "StudyInput.h"
#include "TfDesign.h"

#include <nlohmann/json.hpp>

#include <QCheckBox>
#include <QComboBox>
#include <QDoubleSpinBox>
#include <QFileDialog>
#include <QHeaderView>
#include <QKeyEvent>
#include <QTableView>
#include <QFormLayout>
#include <QGridLayout>
#include <QHBoxLayout>
#include <QImage>
#include <QLabel>
#include <QLineEdit>
#include <QProgressBar>
#include <QPushButton>
#include <QScrollArea>
#include <QSlider>
#include <QTimer>
#include <QVBoxLayout>
#include <QVTKOpenGLNativeWidget.h>

#include <vtkAnnotatedCubeActor.h>
#include <vtkCallbackCommand.h>
#include <vtkColorTransferFunction.h>
#include <vtkFloatArray.h>
#include <vtkLegendScaleActor.h>
#include <vtkOrientationMarkerWidget.h>
#include <vtkPiecewiseFunction.h>
#include <vtkPointData.h>
#include <vtkScalarBarActor.h>
#include <vtkSmartVolumeMapper.h>
#include <vtkVolume.h>
#include <vtkVolumeProperty.h>
#include <vtkCamera.h>
#include <vtkGenericOpenGLRenderWindow.h>
#include <vtkImageActor.h>
#include <vtkImageData.h>
#include <vtkImageMapper3D.h>
#include <vtkInteractorStyleTrackballCamera.h>
#include <vtkMatrix4x4.h>
#include <vtkNew.h>
#include <vtkOutlineSource.h>
#include <vtkPolyDataMapper.h>
#include <vtkProperty.h>
#include <vtkActor.h>
#include <vtkRenderWindowInteractor.h>
#include <vtkRenderer.h>
#include <vtkTextActor.h>
#include <vtkTextProperty.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <atomic>
#include <future>
#include <mutex>
#include <optional>

namespace motiontf::gui {

struct StudyViewer::FrameResult {
  std::vector<float> composed;
  int w = 0, h = 0, fullW = 0, fullH = 0, phase = 0;
  tf::TfDesign design;
};

// One viewport: its own design, camera, composer and VTK window. Layer 0
// shows our composed frame; layer 1 holds the camera the user moves, the
// volume outline and the text overlay.
struct Viewport {
  tf::TfDesign design;
  std::unique_ptr<render::OpenCLRayCaster> caster;
  std::unique_ptr<render::Composer> composer;
  QImage frame;
  QVTKOpenGLNativeWidget* view = nullptr;
  vtkNew<vtkGenericOpenGLRenderWindow> window;
  vtkNew<vtkRenderer> background, scene;
  vtkNew<vtkImageData> imageData;
  vtkNew<vtkImageActor> image;
  vtkNew<vtkTextActor> overlay;
  vtkNew<vtkActor> outline;
  vtkNew<vtkOutlineSource> outlineSource;
  unsigned long observer = 0;
  // Overlays: colour bar of the design's map, scale bar in mm, orientation (patient LPS).
  vtkNew<vtkScalarBarActor> colourBar;
  vtkNew<vtkColorTransferFunction> colourBarMap;
  vtkNew<vtkLegendScaleActor> scaleBar;
  vtkNew<vtkOrientationMarkerWidget> orientation;
  // The standard DVR view by VTK's own volume mapper (paper Fig. 10, top).
  bool standardDvr = false;
  vtkNew<vtkImageData> dvrImage;
  vtkNew<vtkSmartVolumeMapper> dvrMapper;
  vtkNew<vtkVolume> dvrVolume;
  vtkNew<vtkVolumeProperty> dvrProperty;
  std::vector<float> dvrData;
  std::vector<tf::TfDesign> undo, redo;  // design edits of this viewport
  int phaseOffset = 0;                    // when phases are unlinked
  // Ray casting and composing run off the GUI thread, one frame in flight
  // per viewport; the caster and composer belong to that work while it runs.
  std::future<StudyViewer::FrameResult> inFlight;
  bool dirty = false;                     // asked again while one was in flight
  std::atomic<bool> resetComposer{false}; // the sequence broke: the worker resets first
};

struct StudyViewer::Impl {
  // Study and what is derived from it.
  std::shared_ptr<const Cine4D> cine;
  std::unique_ptr<Attributes> attrs;
  std::optional<flow::MotionResult> motion;
  std::unique_ptr<flow::MotionTask> motionTask;
  QString error;
  render::AttributeScales scales;
  unsigned scalesCover = 0;  // attributes the scales were computed for
  std::mutex scalesMutex;    // the render workers extend the scales
  QTimer* renderPoll = nullptr;
  void waitForRenders() {
    for (auto& vp : viewports)
      if (vp->inFlight.valid()) vp->inFlight.wait();
  }
  render::ComposeSettings composeSettings;
  int phase = 0;
  std::vector<std::unique_ptr<Viewport>> viewports;
  int visible = 1, active = 0;
  bool linked = true;
  bool phasesLinked = true;
  bool interactive = false;   // the camera is moving: render at half resolution, refine when it stops
  QTimer* refine = nullptr;
  QCheckBox* linkCameras = nullptr;
  QCheckBox* linkPhases = nullptr;
  bool renderPending = false;
  bool rendering = false;   // camera changes made while rendering or linking are ours, not the user's
  // Background loading.
  std::shared_ptr<Progress> loadProgress;
  std::future<LoadedInput> loading;
  std::shared_ptr<std::pair<double, std::string>> loadStatus;
  std::shared_ptr<std::mutex> loadMutex;
  QTimer* poll = nullptr;
  QTimer* playTimer = nullptr;
  // Widgets.
  QComboBox* presets = nullptr;
  QComboBox* layout = nullptr;
  QLineEdit* colourEdit = nullptr;
  QLineEdit* opacityEdit = nullptr;
  QLabel* errorLabel = nullptr;
  QPushButton* playButton = nullptr;
  QSlider* slider = nullptr;
  QLabel* phaseLabel = nullptr;
  QProgressBar* progress = nullptr;
  QPushButton* cancel = nullptr;
  QLabel* status = nullptr;
  QGridLayout* grid = nullptr;
  QDoubleSpinBox* fps = nullptr;
  QCheckBox* dvrToggle = nullptr;
  QComboBox* colourMap = nullptr;
  OpacityCurveEditor* curve = nullptr;
  QPushButton* undoButton = nullptr;
  QPushButton* redoButton = nullptr;
  SeriesTableModel* seriesModel = nullptr;
  QTableView* seriesTable = nullptr;
  Viewport& current() { return *viewports[size_t(active)]; }
  std::string source;                 // what openStudy was given (for sessions)
  std::optional<nlohmann::json> pendingSession;  // applied once the study has loaded
};

StudyViewer::StudyViewer(QWidget* parent) : QWidget(parent), d_(std::make_unique<Impl>()) {
  buildUi();
}

StudyViewer::~StudyViewer() {
  d_->waitForRenders();
  cancelWork();
  if (d_->loading.valid()) d_->loading.wait();
}

void StudyViewer::buildUi() {
  Impl& d = *d_;
  auto* controls = new QWidget(this);
  auto* form = new QFormLayout(controls);
  d.layout = new QComboBox(controls);
  d.layout->setObjectName("layout");
  d.layout->addItems({tr("1 viewport"), tr("2 side by side"), tr("2 x 2")});
  d.presets = new QComboBox(controls);
  for (const auto& n : tf::presetNames()) d.presets->addItem(QString::fromStdString(n));
  d.presets->setCurrentText("fig10-standard-dvr");
  d.colourEdit = new QLineEdit("lut(I)", controls);
  d.opacityEdit = new QLineEdit("I", controls);
  d.errorLabel = new QLabel(controls);
  d.errorLabel->setStyleSheet("color: #c0392b");
  d.errorLabel->setWordWrap(true);
  d.playButton = new QPushButton(tr("Play"), controls);
  d.slider = new QSlider(Qt::Horizontal, controls);
  d.slider->setEnabled(false);
  d.phaseLabel = new QLabel(tr("no study"), controls);
  d.phaseLabel->setWordWrap(true);
  d.progress = new QProgressBar(controls);
  d.progress->setVisible(false);
  d.cancel = new QPushButton(tr("Cancel"), controls);
  d.cancel->setVisible(false);
  d.status = new QLabel(controls);
  d.status->setWordWrap(true);
  d.presets->setObjectName("preset");
  d.colourEdit->setObjectName("colourExpression");
  d.opacityEdit->setObjectName("opacityExpression");
  d.errorLabel->setObjectName("designError");
  d.playButton->setObjectName("play");
  d.slider->setObjectName("phaseSlider");
  d.status->setObjectName("status");
  form->addRow(tr("Layout"), d.layout);
  form->addRow(tr("Preset"), d.presets);
  form->addRow(tr("Colour"), d.colourEdit);
  form->addRow(tr("Opacity"), d.opacityEdit);
  form->addRow(d.errorLabel);
  d.colourMap = new QComboBox(controls);
  d.colourMap->setObjectName("colourMap");
  for (const auto& n : tf::colourMapNames()) d.colourMap->addItem(QString::fromStdString(n));
  form->addRow(tr("Colour map"), d.colourMap);
  d.curve = new OpacityCurveEditor(controls);
  d.curve->setObjectName("opacityCurve");
  d.curve->setToolTip(tr("Opacity against the opacity expression's value, over its histogram: click adds a point, drag moves it, right-click deletes it"));
  form->addRow(d.curve);
  auto* edits = new QWidget(controls);
  auto* editsRow = new QHBoxLayout(edits);
  editsRow->setContentsMargins(0, 0, 0, 0);
  d.undoButton = new QPushButton(tr("Undo"), edits);
  d.undoButton->setObjectName("undo");
  d.redoButton = new QPushButton(tr("Redo"), edits);
  d.redoButton->setObjectName("redo");
  auto* save = new QPushButton(tr("Save…"), edits);
  auto* load = new QPushButton(tr("Load…"), edits);
  for (auto* b : {d.undoButton, d.redoButton, save, load}) editsRow->addWidget(b);
  form->addRow(edits);
  connect(d.colourMap, &QComboBox::textActivated, this, [this](const QString& n) { setColourMap(n); });
  connect(d.curve, &OpacityCurveEditor::curveChanged, this, [this](const OpacityCurveEditor::Points& p) { setOpacityCurve(p); });
  connect(d.undoButton, &QPushButton::clicked, this, [this] { undo(); });
  connect(d.redoButton, &QPushButton::clicked, this, [this] { redo(); });
  connect(save, &QPushButton::clicked, this, [this] {
    const QString f = QFileDialog::getSaveFileName(this, tr("Save the design"), {}, tr("Designs (*.json)"));
    if (!f.isEmpty()) saveDesign(f);
  });
  connect(load, &QPushButton::clicked, this, [this] {
    const QString f = QFileDialog::getOpenFileName(this, tr("Load a design"), {}, tr("Designs (*.json)"));
    if (!f.isEmpty()) loadDesign(f);
  });
  d.fps = new QDoubleSpinBox(controls);
  d.fps->setObjectName("fps");
  d.fps->setRange(0.5, 60);
  d.fps->setValue(10);
  d.fps->setSuffix(tr(" frames/s"));
  d.seriesModel = new SeriesTableModel(this);
  d.seriesTable = new QTableView(controls);
  d.seriesTable->setObjectName("series");
  d.seriesTable->setModel(d.seriesModel);
  d.seriesTable->setSelectionBehavior(QAbstractItemView::SelectRows);
  d.seriesTable->horizontalHeader()->setSectionResizeMode(QHeaderView::ResizeToContents);
  d.seriesTable->setVisible(false);
  form->addRow(d.playButton, d.slider);
  form->addRow(tr("Speed"), d.fps);
  d.dvrToggle = new QCheckBox(tr("Standard DVR (VTK's volume mapper)"), controls);
  d.dvrToggle->setObjectName("standardDvr");
  form->addRow(d.dvrToggle);
  d.linkCameras = new QCheckBox(tr("Link cameras"), controls);
  d.linkCameras->setObjectName("linkCameras");
  d.linkCameras->setChecked(true);
  d.linkPhases = new QCheckBox(tr("Link phases"), controls);
  d.linkPhases->setObjectName("linkPhases");
  d.linkPhases->setChecked(true);
  form->addRow(d.linkCameras, d.linkPhases);
  connect(d.linkCameras, &QCheckBox::toggled, this, [this](bool on) { setCamerasLinked(on); });
  connect(d.linkPhases, &QCheckBox::toggled, this, [this](bool on) { setPhasesLinked(on); });
  auto* views = new QWidget(controls);
  auto* viewsRow = new QHBoxLayout(views);
  viewsRow->setContentsMargins(0, 0, 0, 0);
  auto* sax = new QPushButton(tr("Short axis"), views);
  auto* lax = new QPushButton(tr("Long axis"), views);
  auto* reset = new QPushButton(tr("Reset"), views);
  for (auto* b : {sax, lax, reset}) viewsRow->addWidget(b);
  form->addRow(views);
  connect(sax, &QPushButton::clicked, this, [this] { setStandardView(View::ShortAxis); });
  connect(lax, &QPushButton::clicked, this, [this] { setStandardView(View::LongAxis); });
  connect(reset, &QPushButton::clicked, this, [this] { setStandardView(View::Reset); });
  form->addRow(d.phaseLabel);
  form->addRow(d.progress, d.cancel);
  form->addRow(d.status);
  form->addRow(d.seriesTable);
  controls->setFixedWidth(340);  // messages wrap inside; the viewport never jumps

  auto* viewArea = new QWidget(this);
  d.grid = new QGridLayout(viewArea);
  d.grid->setContentsMargins(0, 0, 0, 0);
  d.grid->setSpacing(2);
  for (int i = 0; i < 4; ++i) {
    auto vp = std::make_unique<Viewport>();
    Viewport& v = *vp;
    v.design = tf::preset("fig10-standard-dvr");
    v.view = new QVTKOpenGLNativeWidget(viewArea);
    v.view->setObjectName(QString("viewport%1").arg(i));
    v.view->setRenderWindow(v.window);
    v.window->SetNumberOfLayers(2);
    v.background->SetLayer(0);
    v.background->SetBackground(0, 0, 0);
    v.background->InteractiveOff();
    v.scene->SetLayer(1);
    v.scene->SetPreserveColorBuffer(1);  // draw the outline and text over our frame
    v.window->AddRenderer(v.background);
    v.window->AddRenderer(v.scene);
    v.imageData->SetDimensions(1, 1, 1);
    v.imageData->AllocateScalars(VTK_UNSIGNED_CHAR, 3);
    v.image->GetMapper()->SetInputData(v.imageData);
    v.background->AddActor(v.image);
    vtkNew<vtkPolyDataMapper> om;
    om->SetInputConnection(v.outlineSource->GetOutputPort());
    v.outline->SetMapper(om);
    v.outline->GetProperty()->SetColor(0.35, 0.35, 0.35);
    v.outline->SetVisibility(false);
    v.scene->AddActor(v.outline);
    v.overlay->GetTextProperty()->SetFontSize(12);
    v.overlay->GetTextProperty()->SetColor(1, 1, 1);
    v.overlay->SetPosition(8, 8);
    v.scene->AddActor2D(v.overlay);
    v.colourBar->SetLookupTable(v.colourBarMap);
    v.colourBar->SetNumberOfLabels(3);
    v.colourBar->SetMaximumWidthInPixels(60);
    v.colourBar->SetPosition(0.88, 0.1);
    v.colourBar->SetWidth(0.1), v.colourBar->SetHeight(0.5);
    v.colourBar->GetLabelTextProperty()->SetFontSize(10);
    v.colourBar->GetTitleTextProperty()->SetFontSize(11);
    v.colourBar->SetVisibility(false);
    v.scene->AddActor2D(v.colourBar);
    v.scaleBar->AllAxesOff();
    v.scaleBar->BottomAxisVisibilityOn();  // a ruler along the bottom, labelled in mm (world distance)
    v.scaleBar->SetLabelModeToDistance();
    v.scaleBar->LegendVisibilityOff();
    v.scaleBar->SetVisibility(false);
    v.scene->AddViewProp(v.scaleBar);
    vtkNew<vtkAnnotatedCubeActor> cube;  // patient LPS: +x left, +y posterior, +z superior
    cube->SetXPlusFaceText("L"), cube->SetXMinusFaceText("R");
    cube->SetYPlusFaceText("P"), cube->SetYMinusFaceText("A");
    cube->SetZPlusFaceText("S"), cube->SetZMinusFaceText("I");
    cube->SetFaceTextScale(0.6);
    v.orientation->SetOrientationMarker(cube);
    v.orientation->SetInteractor(v.window->GetInteractor());
    v.orientation->SetViewport(0.0, 0.78, 0.18, 1.0);
    v.orientation->SetCurrentRenderer(v.scene);
    v.dvrVolume->SetMapper(v.dvrMapper);
    v.dvrVolume->SetProperty(v.dvrProperty);
    v.dvrVolume->SetVisibility(false);
    v.dvrMapper->SetRequestedRenderModeToGPU();
    v.scene->AddVolume(v.dvrVolume);
    vtkNew<vtkInteractorStyleTrackballCamera> style;
    v.window->GetInteractor()->SetInteractorStyle(style);
    // Our frame follows VTK's camera: re-render whenever it moves.
    auto cb = vtkSmartPointer<vtkCallbackCommand>::New();
    cb->SetClientData(new std::pair<StudyViewer*, int>(this, i));
    cb->SetCallback([](vtkObject*, unsigned long, void* client, void*) {
      auto* who = static_cast<std::pair<StudyViewer*, int>*>(client);
      who->first->cameraMoved(who->second);
    });
    cb->SetClientDataDeleteCallback([](void* client) { delete static_cast<std::pair<StudyViewer*, int>*>(client); });
    v.observer = v.scene->GetActiveCamera()->AddObserver(vtkCommand::ModifiedEvent, cb);
    d.grid->addWidget(v.view, i / 2, i % 2);
    d.viewports.push_back(std::move(vp));
  }
  layoutViewports();

  auto* layout = new QHBoxLayout(this);
  // The controls scroll when the window is short; their width is fixed so the viewports never jump.
  auto* scroll = new QScrollArea(this);
  scroll->setWidget(controls);
  scroll->setWidgetResizable(true);
  scroll->setFrameShape(QFrame::NoFrame);
  scroll->setHorizontalScrollBarPolicy(Qt::ScrollBarAlwaysOff);
  scroll->setFixedWidth(controls->width() + 16);
  layout->addWidget(scroll);
  layout->addWidget(viewArea, 1);

  d.renderPoll = new QTimer(this);
  d.renderPoll->setInterval(8);
  connect(d.renderPoll, &QTimer::timeout, this, [this] {
    bool busy = false, shown = false;
    for (int i = 0; i < 4; ++i) {
      Viewport& v = *d_->viewports[size_t(i)];
      if (!v.inFlight.valid()) continue;
      if (v.inFlight.wait_for(std::chrono::seconds(0)) != std::future_status::ready) {
        busy = true;
        continue;
      }
      try {
        showResult(i, v.inFlight.get());
        shown = true;
      } catch (const std::exception& e) {
        d_->status->setText(QString::fromUtf8(e.what()));
      }
      if (v.dirty) {
        v.dirty = false;
        renderViewport(i);
        busy = busy || v.inFlight.valid();
      }
    }
    if (!busy) d_->renderPoll->stop();
    if (shown) emit frameRendered();
  });
  d.refine = new QTimer(this);
  d.refine->setSingleShot(true);
  d.refine->setInterval(250);
  connect(d.refine, &QTimer::timeout, this, [this] {
    d_->interactive = false;
    requestRender();
  });
  d.poll = new QTimer(this);
  d.poll->setInterval(50);
  d.playTimer = new QTimer(this);
  setFramesPerSecond(10);
  connect(d.playTimer, &QTimer::timeout, this, [this] { setPhase((phase() + 1) % std::max(1, phaseCount())); });
  connect(d.playButton, &QPushButton::clicked, this, [this] { isPlaying() ? pause() : play(); });
  connect(d.slider, &QSlider::valueChanged, this, [this](int v) { setPhase(v); });
  connect(d.layout, QOverload<int>::of(&QComboBox::activated), this, [this](int k) { setViewportCount(k == 0 ? 1 : k == 1 ? 2 : 4); });
  connect(d.presets, &QComboBox::textActivated, this, [this](const QString& n) { setPreset(n); });
  connect(d.opacityEdit, &QLineEdit::textEdited, this, [this](const QString& t) { setOpacityExpression(t); });
  connect(d.colourEdit, &QLineEdit::textEdited, this, [this](const QString& t) { setColourExpression(t); });
  connect(d.cancel, &QPushButton::clicked, this, [this] { cancelWork(); });
  connect(d.dvrToggle, &QCheckBox::toggled, this, [this](bool on) { setStandardDvr(activeViewport(), on); });
  connect(d.fps, QOverload<double>::of(&QDoubleSpinBox::valueChanged), this, [this](double v) { setFramesPerSecond(v); });
  setFocusPolicy(Qt::StrongFocus);  // keys: see keyPressEvent
  connect(d.poll, &QTimer::timeout, this, [this] {
    Impl& d = *d_;
    if (d.loading.valid()) {
      {
        std::lock_guard lock(*d.loadMutex);
        d.progress->setValue(int(100 * d.loadStatus->first));
        d.status->setText(QString::fromStdString(d.loadStatus->second));
      }
      if (d.loading.wait_for(std::chrono::seconds(0)) == std::future_status::ready) {
        try {
          LoadedInput in = d.loading.get();
          auto cine = std::make_shared<Cine4D>(std::move(in.cine));
          if (in.scan) {
            d.seriesModel->setScan(std::move(*in.scan));
            d.seriesTable->setVisible(true);
            d.seriesTable->selectRow(d.seriesModel->selectedRow());
          } else {
            d.seriesTable->setVisible(false);
          }
          d.progress->setVisible(false), d.cancel->setVisible(false);
          setStudy(cine);
          if (d.pendingSession) {
            const nlohmann::json j = *d.pendingSession;
            d.pendingSession.reset();
            setViewportCount(j.value("viewports", 1));
            setCamerasLinked(j.value("camerasLinked", true));
            int i = 0;
            for (const auto& v : j.at("views")) {
              Viewport& vp = *d.viewports[size_t(i)];
              vp.design = tf::parseDesign(v.at("design").dump(), "session");
              vp.standardDvr = v.value("standardDvr", false);
              vtkCamera* c = vp.scene->GetActiveCamera();
              d.rendering = true;
              c->SetPosition(v.at("camera").at("position").get<std::array<double, 3>>().data());
              c->SetFocalPoint(v.at("camera").at("focalPoint").get<std::array<double, 3>>().data());
              c->SetViewUp(v.at("camera").at("viewUp").get<std::array<double, 3>>().data());
              c->SetViewAngle(v.at("camera").at("viewAngle").get<double>());
              d.rendering = false;
              if (++i == 4) break;
            }
            setActiveViewport(0);
            setPhase(j.value("phase", 0));
            startMotionIfNeeded();
          }
          emit studyLoaded();
        } catch (const Cancelled&) {
          d.status->setText(tr("Loading cancelled."));
        } catch (const std::exception& e) {
          d.status->setText(QString::fromUtf8(e.what()));
          emit loadFailed(QString::fromUtf8(e.what()));
        }
        d.progress->setVisible(false), d.cancel->setVisible(false);
      }
    }
    if (d.motionTask) {
      d.progress->setValue(int(100 * d.motionTask->fraction()));
      d.status->setText(tr("Motion: %1").arg(QString::fromStdString(d.motionTask->status())));
      if (d.motionTask->done()) {
        try {
          d.motion = d.motionTask->result();
          d.status->setText(tr("Motion ready (%1).").arg(d.motionTask->fromCache() ? tr("from the cache") : tr("computed and cached")));
          d.motionTask.reset();
          d.progress->setVisible(false), d.cancel->setVisible(false);
          updateHistogram();
          emit motionReady();
          requestRender();
        } catch (const Cancelled&) {
          d.motionTask.reset();
          d.status->setText(tr("Motion cancelled; designs that read mu or gmu cannot be shown."));
        } catch (const std::exception& e) {
          d.motionTask.reset();
          d.status->setText(QString::fromUtf8(e.what()));
        }
        d.progress->setVisible(false), d.cancel->setVisible(false);
      }
    }
    if (!d.loading.valid() && !d.motionTask) d.poll->stop();
  });
}

void StudyViewer::openStudy(const QString& pathOrScene) {
  Impl& d = *d_;
  cancelWork();
  if (d.loading.valid()) d.loading.wait();
  d.loadStatus = std::make_shared<std::pair<double, std::string>>(0.0, "opening");
  d.loadMutex = std::make_shared<std::mutex>();
  auto status = d.loadStatus;
  auto mutex = d.loadMutex;
  d.loadProgress = std::make_shared<Progress>([status, mutex](double f, const std::string& what) {
    std::lock_guard lock(*mutex);
    *status = {f, what};
  });
  auto progress = d.loadProgress;
  const std::string input = pathOrScene.toStdString();
  d.source = input;
  d.loading = std::async(std::launch::async, [input, progress] { return loadStudyOrScene(input, *progress); });
  d.progress->setValue(0);
  d.progress->setVisible(true), d.cancel->setVisible(true);
  d.status->setText(tr("Loading…"));
  d.poll->start();
}

void StudyViewer::setStudy(std::shared_ptr<const Cine4D> cine) {
  Impl& d = *d_;
  pause();
  d.waitForRenders();  // the workers read the study being replaced
  d.motionTask.reset();
  d.motion.reset();
  d.cine = std::move(cine);
  d.attrs = std::make_unique<Attributes>(*d.cine, [this]() -> const MotionField4D& {
    if (!d_->motion) throw std::logic_error("motion asked for before it was computed");
    return d_->motion->field;
  });
  d.scalesCover = 0;
  d.phase = 0;
  const auto& g = d.cine->geometry();
  d.slider->blockSignals(true);
  d.slider->setRange(0, int(g.size[3]) - 1);
  d.slider->setValue(0);
  d.slider->setEnabled(true);
  d.slider->blockSignals(false);
  // The outline of the volume in world space sets up VTK's camera.
  const render::VolumeGrid grid = render::gridOf(g);
  double lo[3] = {1e30, 1e30, 1e30}, hi[3] = {-1e30, -1e30, -1e30};
  for (int k = 0; k < 8; ++k)
    for (int r = 0; r < 3; ++r) {
      double p = grid.originMm[size_t(r)];
      for (int a = 0; a < 3; ++a) p += grid.direction[size_t(3 * r + a)] * (((k >> a) & 1) ? double(grid.size[size_t(a)] - 1) * grid.spacingMm[size_t(a)] : 0.0);
      lo[r] = std::min(lo[r], p), hi[r] = std::max(hi[r], p);
    }
  d.rendering = true;
  for (auto& vp : d.viewports) {
    vp->composer = std::make_unique<render::Composer>(d.composeSettings);
    vp->frame = QImage();
    vp->outlineSource->SetBounds(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]);
    vp->outline->SetVisibility(true);
    vp->scene->ResetCamera(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]);
    vp->colourBar->SetVisibility(true);
    vp->scaleBar->SetVisibility(true);
    vp->orientation->SetEnabled(1);
    vp->orientation->InteractiveOff();
    // VTK's own mapper renders in world space through the volume's matrix.
    vtkNew<vtkMatrix4x4> m;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) m->SetElement(r, c, grid.direction[size_t(3 * r + c)]);
      m->SetElement(r, 3, grid.originMm[size_t(r)]);
    }
    vp->dvrVolume->SetUserMatrix(m);
  }
  d.rendering = false;
  startMotionIfNeeded();
  refreshEditor();
  requestRender();
}

bool StudyViewer::hasStudy() const { return d_->cine != nullptr; }
QString StudyViewer::studyLabel() const { return d_->cine ? QString::fromStdString(d_->cine->studyLabel) : QString(); }
QString StudyViewer::studySource() const { return QString::fromStdString(d_->source); }

QString StudyViewer::editExpression(const QString& text, bool opacity) {
  tf::TfDesign next = d_->current().design;
  QLineEdit* edit = opacity ? d_->opacityEdit : d_->colourEdit;
  try {
    tf::Expression e = tf::Expression::parse(text.toStdString());
    if (opacity && e.isColour()) throw tf::ExpressionError(0, "opacity must be a number; lut(...) gives a colour");
    (opacity ? next.opacity : next.colour) = std::move(e);
  } catch (const tf::ExpressionError& e) {
    d_->error = (opacity ? tr("Opacity: %1") : tr("Colour: %1")).arg(QString::fromUtf8(e.what()));
    d_->errorLabel->setText(d_->error);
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
    d_->error = QString::fromUtf8(e.what());
    d_->errorLabel->setText(d_->error);
    return false;
  }
}

void StudyViewer::applyDesign(const tf::TfDesign& design, bool record) {
  Impl& d = *d_;
  Viewport& v = d.current();
  if (record && design.key() != v.design.key()) {
    v.undo.push_back(v.design);
    if (v.undo.size() > 100) v.undo.erase(v.undo.begin());
    v.redo.clear();
  }
  const bool opacityChanged = design.opacity.text() != v.design.opacity.text();
  v.design = design;
  if (d.undoButton) d.undoButton->setEnabled(!v.undo.empty()), d.redoButton->setEnabled(!v.redo.empty());
  if (opacityChanged) QTimer::singleShot(0, this, [this] { updateHistogram(); });  // after the render request: the frame comes first
  d.error.clear();
  d.errorLabel->clear();
  v.resetComposer = true;
  startMotionIfNeeded();
  requestRender();
}

void StudyViewer::refreshEditor() {
  Impl& d = *d_;
  const Viewport& v = d.current();
  d.presets->setCurrentText(QString::fromStdString(v.design.name));
  d.colourEdit->setText(QString::fromStdString(v.design.colour.text()));
  d.opacityEdit->setText(QString::fromStdString(v.design.opacity.text()));
  d.colourMap->setCurrentText(QString::fromStdString(v.design.colourMap.name()));
  d.curve->setCurve(v.design.curve.points());
  d.undoButton->setEnabled(!v.undo.empty());
  d.redoButton->setEnabled(!v.redo.empty());
  if (d.dvrToggle) {
    d.dvrToggle->blockSignals(true);
    d.dvrToggle->setChecked(v.standardDvr);
    d.dvrToggle->blockSignals(false);
  }
  updateHistogram();
}

void StudyViewer::updateHistogram() {
  Impl& d = *d_;
  const tf::TfDesign& des = d.current().design;
  if (!d.cine || !d.attrs || (des.usesMotion() && !d.motion)) {
    d.curve->setHistogram({});
    return;
  }
  const auto& g = d.cine->geometry();
  const unsigned uses = des.opacity.attributes();
  if ((d.scalesCover & uses) != uses) {
    d.scales = render::studyScales(*d.attrs, g.size[3], uses | d.scalesCover);
    d.scalesCover |= uses;
  }
  const render::FrameVolumes fv = render::frameVolumes(*d.attrs, g, size_t(d.phase), uses, d.scales);
  std::vector<double> bins(64, 0.0);
  for (std::size_t i = 0; i < g.voxelsPerPhase(); i += 3) {
    tf::AttributeSample a;
    if (uses & tf::UsesI) a.I = fv.attributes[0][i];
    if (uses & tf::UsesGI) a.gI = fv.attributes[1][i];
    if (uses & tf::UsesMu) a.mu = fv.attributes[2][i];
    if (uses & tf::UsesGMu) a.gmu = fv.attributes[3][i];
    const double v = std::clamp(des.opacity.evaluate(a), 0.0, 1.0);
    bins[std::min<std::size_t>(63, std::size_t(v * 64))] += 1;
  }
  d.curve->setHistogram(bins);
}

bool StudyViewer::setColourMap(const QString& name) {
  tf::TfDesign next = d_->current().design;
  try {
    next.colourMap = tf::colourMap(name.toStdString());
  } catch (const std::invalid_argument& e) {
    d_->error = QString::fromUtf8(e.what());
    d_->errorLabel->setText(d_->error);
    return false;
  }
  next.name = "custom";
  d_->colourMap->setCurrentText(name);
  applyDesign(next);
  return true;
}

void StudyViewer::setOpacityCurve(const std::vector<std::pair<double, double>>& points) {
  tf::TfDesign next = d_->current().design;
  try {
    next.curve = tf::OpacityCurve(points);
  } catch (const std::invalid_argument& e) {
    d_->error = QString::fromUtf8(e.what());
    d_->errorLabel->setText(d_->error);
    return;
  }
  next.name = "custom";
  if (d_->curve->curve() != points) d_->curve->setCurve(points);
  applyDesign(next);
}

std::vector<std::pair<double, double>> StudyViewer::opacityCurve() const { return d_->viewports[size_t(d_->active)]->design.curve.points(); }

void StudyViewer::undo() {
  Viewport& v = d_->current();
  if (v.undo.empty()) return;
  v.redo.push_back(v.design);
  const tf::TfDesign back = v.undo.back();
  v.undo.pop_back();
  applyDesign(back, false);
  refreshEditor();
}

void StudyViewer::redo() {
  Viewport& v = d_->current();
  if (v.redo.empty()) return;
  v.undo.push_back(v.design);
  const tf::TfDesign again = v.redo.back();
  v.redo.pop_back();
  applyDesign(again, false);
  refreshEditor();
}

bool StudyViewer::canUndo() const { return !d_->viewports[size_t(d_->active)]->undo.empty(); }
bool StudyViewer::canRedo() const { return !d_->viewports[size_t(d_->active)]->redo.empty(); }

QString StudyViewer::saveDesign(const QString& path) {
  try {
    tf::saveDesign(d_->current().design, path.toStdString());
    d_->status->setText(tr("Design saved."));
    return {};
  } catch (const std::exception& e) {
    d_->error = QString::fromUtf8(e.what());
    d_->errorLabel->setText(d_->error);
    return d_->error;
  }
}

QString StudyViewer::loadDesign(const QString& path) {
  try {
    applyDesign(tf::loadDesign(path.toStdString()));
    refreshEditor();
    return {};
  } catch (const std::exception& e) {
    d_->error = QString::fromUtf8(e.what());
    d_->errorLabel->setText(d_->error);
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
  d_->layout->setCurrentIndex(d_->visible == 1 ? 0 : d_->visible == 2 ? 1 : 2);
  if (d_->active >= d_->visible) setActiveViewport(0);
  layoutViewports();
  requestRender();
}

int StudyViewer::viewportCount() const { return d_->visible; }

void StudyViewer::layoutViewports() {
  for (int i = 0; i < 4; ++i) d_->viewports[size_t(i)]->view->setVisible(i < d_->visible);
}

void StudyViewer::setActiveViewport(int i) {
  Impl& d = *d_;
  d.active = std::clamp(i, 0, d.visible - 1);
  d.error.clear();
  d.errorLabel->clear();
  refreshEditor();
}

int StudyViewer::activeViewport() const { return d_->active; }

void StudyViewer::setStandardDvr(int i, bool on) {
  d_->viewports[size_t(std::clamp(i, 0, 3))]->standardDvr = on;
  if (d_->dvrToggle && i == d_->active) d_->dvrToggle->setChecked(on);
  requestRender();
}

bool StudyViewer::standardDvr(int i) const { return d_->viewports[size_t(std::clamp(i, 0, 3))]->standardDvr; }
void StudyViewer::setCamerasLinked(bool linked) {
  d_->linked = linked;
  if (d_->linkCameras && d_->linkCameras->isChecked() != linked) d_->linkCameras->setChecked(linked);
}

void StudyViewer::setPhasesLinked(bool linked) {
  d_->phasesLinked = linked;
  if (d_->linkPhases && d_->linkPhases->isChecked() != linked) d_->linkPhases->setChecked(linked);
  if (linked)
    for (auto& vp : d_->viewports) vp->phaseOffset = 0;
  requestRender();
}

int StudyViewer::viewportPhase(int i) const {
  const int n = std::max(1, phaseCount());
  return ((d_->phase + d_->viewports[size_t(std::clamp(i, 0, 3))]->phaseOffset) % n + n) % n;
}

void StudyViewer::rotateViewport(int i, double degrees) {
  Viewport& v = *d_->viewports[size_t(std::clamp(i, 0, 3))];
  v.scene->GetActiveCamera()->Azimuth(degrees);  // fires ModifiedEvent: cameraMoved links and re-renders
  v.scene->GetActiveCamera()->OrthogonalizeViewUp();
}

void StudyViewer::setStandardView(View which) {
  Impl& d = *d_;
  if (!d.cine) return;
  const auto& g = d.cine->geometry();
  const render::VolumeGrid grid = render::gridOf(g);
  auto axis = [&](int a) { return std::array<double, 3>{grid.direction[size_t(a)], grid.direction[size_t(3 + a)], grid.direction[size_t(6 + a)]}; };
  const auto rowAxis = axis(0), colAxis = axis(1), normal = axis(2);
  double centre[3];
  for (int r = 0; r < 3; ++r) {
    centre[r] = grid.originMm[size_t(r)];
    for (int a = 0; a < 3; ++a) centre[r] += grid.direction[size_t(3 * r + a)] * 0.5 * double(grid.size[size_t(a)] - 1) * grid.spacingMm[size_t(a)];
  }
  vtkCamera* c = d.current().scene->GetActiveCamera();
  const double dist = c->GetDistance();
  std::array<double, 3> look{}, up{};
  if (which == View::ShortAxis) look = normal, up = {-colAxis[0], -colAxis[1], -colAxis[2]};  // rows down, as the scanner shows them
  else if (which == View::LongAxis) look = rowAxis, up = normal;
  else {
    d.current().scene->ResetCamera();
    return;
  }
  c->SetFocalPoint(centre);
  c->SetPosition(centre[0] - dist * look[0], centre[1] - dist * look[1], centre[2] - dist * look[2]);
  c->SetViewUp(up.data());  // the camera's ModifiedEvent links the others and re-renders
}

std::array<double, 3> StudyViewer::viewDirection(int i) const {
  std::array<double, 3> v{};
  d_->viewports[size_t(std::clamp(i, 0, 3))]->scene->GetActiveCamera()->GetDirectionOfProjection(v.data());
  return v;
}

QString StudyViewer::saveSession(const QString& path) const {
  const Impl& d = *d_;
  nlohmann::json j;
  j["version"] = 1;
  j["study"] = d.source;
  j["viewports"] = d.visible;
  j["camerasLinked"] = d.linked;
  j["phase"] = d.phase;
  j["views"] = nlohmann::json::array();
  for (const auto& vp : d.viewports) {
    vtkCamera* c = vp->scene->GetActiveCamera();
    std::array<double, 3> pos{}, focal{}, up{};
    c->GetPosition(pos.data()), c->GetFocalPoint(focal.data()), c->GetViewUp(up.data());
    j["views"].push_back({{"design", nlohmann::json::parse(tf::designToJson(vp->design))},
                          {"standardDvr", vp->standardDvr},
                          {"camera", {{"position", pos}, {"focalPoint", focal}, {"viewUp", up}, {"viewAngle", c->GetViewAngle()}}}});
  }
  const std::string tmp = path.toStdString() + ".partial";
  {
    std::ofstream out(tmp);
    out << j.dump(2) << "\n";
    if (!out.flush()) return tr("%1: cannot be written").arg(path);
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path.toStdString(), ec);
  return ec ? tr("%1: cannot be written (%2)").arg(path, QString::fromStdString(ec.message())) : QString();
}

QString StudyViewer::restoreSession(const QString& path) {
  std::ifstream in(path.toStdString());
  if (!in) return tr("%1: cannot be read").arg(path);
  try {
    nlohmann::json j = nlohmann::json::parse(in);
    if (j.value("version", 0) != 1) return tr("%1: not a motiontf session (version 1)").arg(path);
    for (const auto& v : j.at("views")) (void)tf::parseDesign(v.at("design").dump(), path.toStdString());  // refuse before changing anything
    const std::string study = j.at("study").get<std::string>();
    openStudy(QString::fromStdString(study));
    d_->pendingSession = j;
    return {};
  } catch (const std::exception& e) {
    return tr("%1: %2").arg(path, QString::fromUtf8(e.what()));
  }
}

std::array<double, 3> StudyViewer::cameraPosition(int i) const {
  std::array<double, 3> p{};
  d_->viewports[size_t(std::clamp(i, 0, 3))]->scene->GetActiveCamera()->GetPosition(p.data());
  return p;
}

void StudyViewer::setPhase(int p) {
  Impl& d = *d_;
  if (!d.cine) return;
  p = std::clamp(p, 0, phaseCount() - 1);
  if (p == d.phase && !d.viewports[0]->frame.isNull()) return;
  d.phase = p;
  d.slider->blockSignals(true);
  d.slider->setValue(p);
  d.slider->blockSignals(false);
  emit phaseChanged(p);
  requestRender();
}

void StudyViewer::play() {
  if (!d_->cine) return;
  d_->playTimer->start();
  d_->playButton->setText(tr("Pause"));
}
void StudyViewer::pause() {
  d_->playTimer->stop();
  d_->playButton->setText(tr("Play"));
}
bool StudyViewer::isPlaying() const { return d_->playTimer->isActive(); }
void StudyViewer::setFramesPerSecond(double fps) {
  d_->playTimer->setInterval(int(1000.0 / std::clamp(fps, 0.5, 60.0)));
  if (d_->fps && std::abs(d_->fps->value() - fps) > 1e-9) d_->fps->setValue(fps);
}
void StudyViewer::setChainOfFlow(bool on) {
  d_->waitForRenders();
  d_->composeSettings.chain = on;
  if (d_->cine)
    for (auto& vp : d_->viewports) vp->composer = std::make_unique<render::Composer>(d_->composeSettings);
  requestRender();
}

QImage StudyViewer::currentFrame(int i) const { return d_->viewports[size_t(i < 0 ? d_->active : std::clamp(i, 0, 3))]->frame; }
bool StudyViewer::isRendering() const {
  if (d_->renderPending) return true;
  for (const auto& vp : d_->viewports)
    if (vp->inFlight.valid() || vp->dirty) return true;
  return false;
}

bool StudyViewer::isBusy() const { return d_->loading.valid() || d_->motionTask != nullptr; }

void StudyViewer::cancelWork() {
  if (d_->loadProgress) d_->loadProgress->cancel();
  if (d_->motionTask) d_->motionTask->cancel();
}

void StudyViewer::startMotionIfNeeded() {
  Impl& d = *d_;
  if (!d.cine || d.motion || d.motionTask) return;
  bool needed = false;
  for (int i = 0; i < d.visible; ++i) needed = needed || d.viewports[size_t(i)]->design.usesMotion();
  if (!needed) return;
  d.motionTask = std::make_unique<flow::MotionTask>(*d.cine, flow::FlowParams{});
  d.progress->setValue(0);
  d.progress->setVisible(true), d.cancel->setVisible(true);
  d.poll->start();
}

void StudyViewer::keyPressEvent(QKeyEvent* e) {
  // Space plays or pauses, the arrows step one phase (the cycle wraps). Keys
  // typed into the expression editors never reach here.
  const int n = phaseCount();
  auto step = [&](int by) {
    if (!n) return;
    if (d_->phasesLinked) return setPhase((phase() + by + n) % n);
    d_->current().phaseOffset = (d_->current().phaseOffset + by + n) % n;  // only the active viewport moves
    d_->current().resetComposer = true;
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
  if (d.rendering) return;
  d.interactive = true;
  d.refine->start();
  d.viewports[size_t(i)]->resetComposer = true;
  if (d.linked) {
    d.rendering = true;  // our copies are not user moves
    vtkCamera* from = d.viewports[size_t(i)]->scene->GetActiveCamera();
    for (int k = 0; k < 4; ++k)
      if (k != i) {
        d.viewports[size_t(k)]->scene->GetActiveCamera()->DeepCopy(from);
        d.viewports[size_t(k)]->resetComposer = true;
      }
    d.rendering = false;
  }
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
  startMotionIfNeeded();
  for (int i = 0; i < d.visible; ++i) renderViewport(i);
  const auto& g = d.cine->geometry();
  const double t = d.cine->triggerTimesMs.size() > size_t(d.phase) ? d.cine->triggerTimesMs[size_t(d.phase)] : 0.0;
  QString rate;
  if (d.cine->rrIntervalMs > 0) rate = tr("   heart rate %1 bpm").arg(60000.0 / d.cine->rrIntervalMs, 0, 'f', 0);
  d.phaseLabel->setText(tr("%1   phase %2 / %3   %4 ms%5").arg(QString::fromStdString(d.cine->studyLabel)).arg(d.phase + 1).arg(g.size[3]).arg(t, 0, 'f', 0).arg(rate));
}

void StudyViewer::renderViewport(int i) {
  Impl& d = *d_;
  Viewport& v = *d.viewports[size_t(i)];
  d.rendering = true;
  struct Done {
    bool& flag;
    ~Done() { flag = false; }
  } done{d.rendering};
  const auto& g = d.cine->geometry();
  const int vphase = viewportPhase(i);
  if (v.design.usesMotion() && !d.motion) {
    v.overlay->SetInput((v.design.name + ": computing motion...").c_str());
    v.window->Render();
    return;
  }
  // Colour bar: the design's map over [0,1], titled with what drives colour.
  v.colourBarMap->RemoveAllPoints();
  for (const auto& p : v.design.colourMap.points()) v.colourBarMap->AddRGBPoint(p[0], p[1], p[2], p[3]);
  v.colourBar->SetTitle(v.design.colour.text().c_str());
  if (v.standardDvr) {
    // Intensity through the design's map and curve, by vtkSmartVolumeMapper.
    const auto& I = d.attrs->get(Attribute::I, size_t(vphase));
    v.dvrData.assign(I.begin(), I.end());
    v.dvrImage->SetDimensions(int(g.size[0]), int(g.size[1]), int(g.size[2]));
    v.dvrImage->SetSpacing(g.spacingMm.data());
    v.dvrImage->SetOrigin(0, 0, 0);
    vtkNew<vtkFloatArray> arr;
    arr->SetArray(v.dvrData.data(), vtkIdType(v.dvrData.size()), 1);
    v.dvrImage->GetPointData()->SetScalars(arr);
    v.dvrMapper->SetInputData(v.dvrImage);
    vtkNew<vtkColorTransferFunction> ctf;
    for (const auto& p : v.design.colourMap.points()) ctf->AddRGBPoint(p[0], p[1], p[2], p[3]);
    vtkNew<vtkPiecewiseFunction> otf;
    for (const auto& p : v.design.curve.points()) otf->AddPoint(p.first, p.second);
    v.dvrProperty->SetColor(ctf);
    v.dvrProperty->SetScalarOpacity(otf);
    v.dvrProperty->SetInterpolationTypeToLinear();
    v.dvrProperty->SetScalarOpacityUnitDistance(1.0);
    v.dvrVolume->SetVisibility(true);
    v.image->SetVisibility(false);
    v.overlay->SetInput(tr("standard DVR (VTK vtkSmartVolumeMapper)\nintensity through the %1 map\nphase %2 / %3")
                            .arg(QString::fromStdString(v.design.colourMap.name()))
                            .arg(vphase + 1)
                            .arg(g.size[3])
                            .toUtf8()
                            .constData());
    v.scene->ResetCameraClippingRange();
    v.window->Render();
    return;
  }
  v.dvrVolume->SetVisibility(false);
  v.image->SetVisibility(true);
  if (v.inFlight.valid()) {  // one at a time: render again when it lands
    v.dirty = true;
    return;
  }
  const int* sz = v.window->GetSize();
  const int fullW = std::max(1, sz[0]), fullH = std::max(1, sz[1]);
  const int w = d.interactive ? std::max(1, fullW / 2) : fullW, h = d.interactive ? std::max(1, fullH / 2) : fullH;
  vtkCamera* cam = v.scene->GetActiveCamera();
  v.scene->ResetCameraClippingRange();
  render::Camera c;
  c.width = w, c.height = h;
  vtkMatrix4x4* view = cam->GetViewTransformMatrix();
  vtkMatrix4x4* proj = cam->GetProjectionTransformMatrix(double(w) / h, -1, 1);
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) c.view[size_t(4 * r + k)] = view->GetElement(r, k), c.projection[size_t(4 * r + k)] = proj->GetElement(r, k);
  const MotionField4D* motion = d.motion ? &d.motion->field : nullptr;
  const std::string uid = d.cine->seriesInstanceUid;
  Impl* impl = &d;
  Viewport* vp = &v;
  v.inFlight = std::async(std::launch::async, [impl, vp, design = v.design, c, g, vphase, motion, uid, w, h, fullW, fullH]() {
    const unsigned uses = design.attributes();
    render::AttributeScales scales;
    {
      std::lock_guard lock(impl->scalesMutex);
      if ((impl->scalesCover & uses) != uses) {
        impl->scales = render::studyScales(*impl->attrs, g.size[3], uses | impl->scalesCover);
        impl->scalesCover |= uses;
      }
      scales = impl->scales;
    }
    const render::FrameVolumes fv = render::frameVolumes(*impl->attrs, g, size_t(vphase), uses, scales, motion);
    render::FrameBuffers fb;
    render::RenderSettings s;
    if (ocl::Context::shared()) {
      if (!vp->caster) vp->caster = std::make_unique<render::OpenCLRayCaster>();
      vp->caster->setInputs(design, fv.inputs(), s);
      fb = vp->caster->render(c);
    } else {
      fb = render::raycastReference(design, fv.inputs(), c, s);
    }
    if (vp->resetComposer.exchange(false)) vp->composer->reset();
    std::string camKey;
    for (double x : c.view) camKey += std::to_string(x) + ",";
    StudyViewer::FrameResult r;
    r.composed = vp->composer->push(std::move(fb), {uid, design.key(), camKey, size_t(vphase), g.size[3]});
    r.w = w, r.h = h, r.fullW = fullW, r.fullH = fullH, r.phase = vphase, r.design = design;
    return r;
  });
  d.renderPoll->start();
}

void StudyViewer::showResult(int i, FrameResult r) {
  Impl& d = *d_;
  Viewport& v = *d.viewports[size_t(i)];
  const auto& g = d.cine->geometry();
  const int w = r.w, h = r.h, fullW = r.fullW, fullH = r.fullH, vphase = r.phase;
  const std::vector<float>& composed = r.composed;
  d.rendering = true;
  struct Done {
    bool& flag;
    ~Done() { flag = false; }
  } done{d.rendering};
  // Show it: VTK image (rows bottom-up, as ours) in the background layer.
  v.imageData->SetDimensions(w, h, 1);
  v.imageData->SetSpacing(double(fullW) / w, double(fullH) / h, 1);  // a half-resolution frame fills the viewport too
  v.imageData->AllocateScalars(VTK_UNSIGNED_CHAR, 3);
  auto* px = static_cast<unsigned char*>(v.imageData->GetScalarPointer());
  v.frame = frameToImage(composed, w, h);
  for (int y = 0; y < h; ++y) std::memcpy(px + 3 * size_t(y) * size_t(w), v.frame.constScanLine(h - 1 - y), 3 * size_t(w));  // VTK rows bottom-up
  v.imageData->Modified();
  v.background->ResetCamera();
  vtkCamera* bc = v.background->GetActiveCamera();
  bc->ParallelProjectionOn();
  const double sx = double(fullW) / w, sy = double(fullH) / h;
  bc->SetFocalPoint(0.5 * (w - 1) * sx, 0.5 * (h - 1) * sy, 0);
  bc->SetPosition(0.5 * (w - 1) * sx, 0.5 * (h - 1) * sy, 1000);
  bc->SetViewUp(0, 1, 0);
  bc->SetParallelScale(0.5 * h * sy);
  v.background->ResetCameraClippingRange();
  const double t = d.cine->triggerTimesMs.size() > size_t(vphase) ? d.cine->triggerTimesMs[size_t(vphase)] : 0.0;
  const QString text = tr("%1\nopacity %2\nphase %3 / %4   %5 ms   %6")
                           .arg(QString::fromStdString(r.design.name), QString::fromStdString(r.design.opacity.text()))
                           .arg(vphase + 1)
                           .arg(g.size[3])
                           .arg(t, 0, 'f', 0)
                           .arg(QString::fromStdString(d.cine->studyLabel));
  v.overlay->SetInput(text.toUtf8().constData());
  v.window->Render();
}

} // namespace motiontf::gui
