#include "StudyViewer.h"

#include "Attributes.h"
#include "Compose.h"
#include "FrameVolumes.h"
#include "ImportError.h"
#include "MotionTask.h"
#include "OpenCLContext.h"
#include "RayCaster.h"
#include "RayCasterOpenCL.h"
#include "Scene.h"
#include "StudyInput.h"
#include "TfDesign.h"

#include <QComboBox>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QImage>
#include <QLabel>
#include <QLineEdit>
#include <QProgressBar>
#include <QPushButton>
#include <QSlider>
#include <QTimer>
#include <QVBoxLayout>
#include <QVTKOpenGLNativeWidget.h>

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
#include <future>
#include <mutex>
#include <optional>

namespace motiontf::gui {

struct StudyViewer::Impl {
  // Study and what is derived from it.
  std::shared_ptr<const Cine4D> cine;
  std::unique_ptr<Attributes> attrs;
  std::optional<flow::MotionResult> motion;
  std::unique_ptr<flow::MotionTask> motionTask;
  tf::TfDesign design = tf::preset("fig10-standard-dvr");
  QString error;
  render::AttributeScales scales;
  unsigned scalesCover = 0;  // attributes the scales were computed for
  std::unique_ptr<render::OpenCLRayCaster> caster;
  std::unique_ptr<render::Composer> composer;
  render::ComposeSettings composeSettings;
  int phase = 0;
  QImage frame;
  bool renderPending = false;
  bool rendering = false;   // camera changes made while rendering are ours, not the user's
  // Background loading.
  std::shared_ptr<Progress> loadProgress;
  std::future<LoadedInput> loading;
  std::shared_ptr<std::pair<double, std::string>> loadStatus;
  std::shared_ptr<std::mutex> loadMutex;
  QTimer* poll = nullptr;
  QTimer* playTimer = nullptr;
  // Widgets.
  QComboBox* presets = nullptr;
  QLineEdit* colourEdit = nullptr;
  QLineEdit* opacityEdit = nullptr;
  QLabel* errorLabel = nullptr;
  QPushButton* playButton = nullptr;
  QSlider* slider = nullptr;
  QLabel* phaseLabel = nullptr;
  QProgressBar* progress = nullptr;
  QPushButton* cancel = nullptr;
  QLabel* status = nullptr;
  QVTKOpenGLNativeWidget* view = nullptr;
  // VTK: layer 0 shows our composed frame; layer 1 holds the camera the user moves.
  vtkNew<vtkGenericOpenGLRenderWindow> window;
  vtkNew<vtkRenderer> background, scene;
  vtkNew<vtkImageData> imageData;
  vtkNew<vtkImageActor> image;
  vtkNew<vtkTextActor> overlay;
  vtkNew<vtkActor> outline;
  vtkNew<vtkOutlineSource> outlineSource;
};

StudyViewer::StudyViewer(QWidget* parent) : QWidget(parent), d_(std::make_unique<Impl>()) {
  buildUi();
}

StudyViewer::~StudyViewer() {
  cancelWork();
  if (d_->loading.valid()) d_->loading.wait();
}

void StudyViewer::buildUi() {
  Impl& d = *d_;
  auto* controls = new QWidget(this);
  auto* form = new QFormLayout(controls);
  d.presets = new QComboBox(controls);
  for (const auto& n : tf::presetNames()) d.presets->addItem(QString::fromStdString(n));
  d.presets->setCurrentText(QString::fromStdString(d.design.name));
  d.colourEdit = new QLineEdit(QString::fromStdString(d.design.colour.text()), controls);
  d.opacityEdit = new QLineEdit(QString::fromStdString(d.design.opacity.text()), controls);
  d.errorLabel = new QLabel(controls);
  d.errorLabel->setStyleSheet("color: #c0392b");
  d.errorLabel->setWordWrap(true);
  d.playButton = new QPushButton(tr("Play"), controls);
  d.slider = new QSlider(Qt::Horizontal, controls);
  d.slider->setEnabled(false);
  d.phaseLabel = new QLabel(tr("no study"), controls);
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
  form->addRow(tr("Preset"), d.presets);
  form->addRow(tr("Colour"), d.colourEdit);
  form->addRow(tr("Opacity"), d.opacityEdit);
  form->addRow(d.errorLabel);
  form->addRow(d.playButton, d.slider);
  form->addRow(d.phaseLabel);
  form->addRow(d.progress, d.cancel);
  form->addRow(d.status);
  controls->setFixedWidth(340);  // messages wrap inside; the viewport never jumps

  d.view = new QVTKOpenGLNativeWidget(this);
  d.view->setRenderWindow(d.window);
  d.window->SetNumberOfLayers(2);
  d.background->SetLayer(0);
  d.background->SetBackground(0, 0, 0);
  d.background->InteractiveOff();
  d.scene->SetLayer(1);
  d.scene->SetPreserveColorBuffer(1);  // draw the outline and text over our frame
  d.window->AddRenderer(d.background);
  d.window->AddRenderer(d.scene);
  d.imageData->SetDimensions(1, 1, 1);
  d.imageData->AllocateScalars(VTK_UNSIGNED_CHAR, 3);
  d.image->GetMapper()->SetInputData(d.imageData);
  d.background->AddActor(d.image);
  vtkNew<vtkPolyDataMapper> om;
  om->SetInputConnection(d.outlineSource->GetOutputPort());
  d.outline->SetMapper(om);
  d.outline->GetProperty()->SetColor(0.35, 0.35, 0.35);
  d.outline->SetVisibility(false);
  d.scene->AddActor(d.outline);
  d.overlay->GetTextProperty()->SetFontSize(14);
  d.overlay->GetTextProperty()->SetColor(1, 1, 1);
  d.overlay->SetPosition(8, 8);
  d.scene->AddActor2D(d.overlay);
  vtkNew<vtkInteractorStyleTrackballCamera> style;
  d.window->GetInteractor()->SetInteractorStyle(style);
  // Our frame follows VTK's camera: re-render whenever it moves.
  d.scene->GetActiveCamera()->AddObserver(vtkCommand::ModifiedEvent, this, &StudyViewer::cameraMoved);

  auto* layout = new QHBoxLayout(this);
  layout->addWidget(controls);
  layout->addWidget(d.view, 1);

  d.poll = new QTimer(this);
  d.poll->setInterval(50);
  d.playTimer = new QTimer(this);
  setFramesPerSecond(10);
  connect(d.playTimer, &QTimer::timeout, this, [this] { setPhase((phase() + 1) % std::max(1, phaseCount())); });
  connect(d.playButton, &QPushButton::clicked, this, [this] { isPlaying() ? pause() : play(); });
  connect(d.slider, &QSlider::valueChanged, this, [this](int v) { setPhase(v); });
  connect(d.presets, &QComboBox::textActivated, this, [this](const QString& n) { setPreset(n); });
  connect(d.opacityEdit, &QLineEdit::textEdited, this, [this](const QString& t) { setOpacityExpression(t); });
  connect(d.colourEdit, &QLineEdit::textEdited, this, [this](const QString& t) { setColourExpression(t); });
  connect(d.cancel, &QPushButton::clicked, this, [this] { cancelWork(); });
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
          d.progress->setVisible(false), d.cancel->setVisible(false);
          setStudy(cine);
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
  d.loadProgress = std::make_shared<Progress>();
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
  d.loading = std::async(std::launch::async, [input, progress] { return loadStudyOrScene(input, *progress); });
  d.progress->setValue(0);
  d.progress->setVisible(true), d.cancel->setVisible(true);
  d.status->setText(tr("Loading…"));
  d.poll->start();
}

void StudyViewer::setStudy(std::shared_ptr<const Cine4D> cine) {
  Impl& d = *d_;
  pause();
  d.motionTask.reset();
  d.motion.reset();
  d.cine = std::move(cine);
  d.attrs = std::make_unique<Attributes>(*d.cine, [this]() -> const MotionField4D& {
    if (!d_->motion) throw std::logic_error("motion asked for before it was computed");
    return d_->motion->field;
  });
  d.scalesCover = 0;
  d.phase = 0;
  d.composer = std::make_unique<render::Composer>(d.composeSettings);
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
  d.outlineSource->SetBounds(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]);
  d.outline->SetVisibility(true);
  d.scene->ResetCamera(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]);
  startMotionIfNeeded();
  requestRender();
}

bool StudyViewer::hasStudy() const { return d_->cine != nullptr; }

QString StudyViewer::setOpacityExpression(const QString& text) {
  tf::TfDesign next = d_->design;
  try {
    next.opacity = tf::Expression::parse(text.toStdString());
    if (next.opacity.isColour()) throw tf::ExpressionError(0, "opacity must be a number; lut(...) gives a colour");
  } catch (const tf::ExpressionError& e) {
    d_->error = tr("Opacity: %1").arg(QString::fromUtf8(e.what()));
    d_->errorLabel->setText(d_->error);
    return d_->error;
  }
  next.name = "custom";
  if (d_->opacityEdit->text() != text) d_->opacityEdit->setText(text);
  applyDesign(next);
  return {};
}

QString StudyViewer::setColourExpression(const QString& text) {
  tf::TfDesign next = d_->design;
  try {
    next.colour = tf::Expression::parse(text.toStdString());
  } catch (const tf::ExpressionError& e) {
    d_->error = tr("Colour: %1").arg(QString::fromUtf8(e.what()));
    d_->errorLabel->setText(d_->error);
    return d_->error;
  }
  next.name = "custom";
  if (d_->colourEdit->text() != text) d_->colourEdit->setText(text);
  applyDesign(next);
  return {};
}

bool StudyViewer::setPreset(const QString& name) {
  try {
    const tf::TfDesign p = tf::preset(name.toStdString());
    d_->presets->setCurrentText(name);
    d_->colourEdit->setText(QString::fromStdString(p.colour.text()));
    d_->opacityEdit->setText(QString::fromStdString(p.opacity.text()));
    applyDesign(p);
    return true;
  } catch (const std::invalid_argument& e) {
    d_->error = QString::fromUtf8(e.what());
    d_->errorLabel->setText(d_->error);
    return false;
  }
}

void StudyViewer::applyDesign(const tf::TfDesign& design) {
  Impl& d = *d_;
  d.design = design;
  d.error.clear();
  d.errorLabel->clear();
  if (d.composer) d.composer->reset();
  startMotionIfNeeded();
  requestRender();
}

QString StudyViewer::designName() const { return QString::fromStdString(d_->design.name); }
QString StudyViewer::designError() const { return d_->error; }
int StudyViewer::phase() const { return d_->phase; }
int StudyViewer::phaseCount() const { return d_->cine ? int(d_->cine->geometry().size[3]) : 0; }

void StudyViewer::setPhase(int p) {
  Impl& d = *d_;
  if (!d.cine) return;
  p = std::clamp(p, 0, phaseCount() - 1);
  if (p == d.phase && d.frame.isNull() == false) return;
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
void StudyViewer::setFramesPerSecond(double fps) { d_->playTimer->setInterval(int(1000.0 / std::clamp(fps, 0.5, 60.0))); }
void StudyViewer::setChainOfFlow(bool on) {
  d_->composeSettings.chain = on;
  if (d_->cine) d_->composer = std::make_unique<render::Composer>(d_->composeSettings);
  requestRender();
}

QImage StudyViewer::currentFrame() const { return d_->frame; }
bool StudyViewer::isBusy() const { return d_->loading.valid() || d_->motionTask != nullptr; }

void StudyViewer::cancelWork() {
  if (d_->loadProgress) d_->loadProgress->cancel();
  if (d_->motionTask) d_->motionTask->cancel();
}

void StudyViewer::startMotionIfNeeded() {
  Impl& d = *d_;
  if (!d.cine || d.motion || d.motionTask || !d.design.usesMotion()) return;
  d.motionTask = std::make_unique<flow::MotionTask>(*d.cine, flow::FlowParams{});
  d.progress->setValue(0);
  d.progress->setVisible(true), d.cancel->setVisible(true);
  d.poll->start();
}

void StudyViewer::cameraMoved() {
  if (d_->rendering) return;
  if (d_->composer) d_->composer->reset();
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
  d.rendering = true;
  struct Done {
    bool& flag;
    ~Done() { flag = false; }
  } done{d.rendering};
  const auto& g = d.cine->geometry();
  if (d.design.usesMotion() && !d.motion) {
    d.overlay->SetInput("computing motion...");
    d.window->Render();
    return;
  }
  const unsigned uses = d.design.attributes();
  if ((d.scalesCover & uses) != uses) {
    d.scales = render::studyScales(*d.attrs, g.size[3], uses | d.scalesCover);
    d.scalesCover |= uses;
  }
  const int* sz = d.window->GetSize();
  const int w = std::max(1, sz[0]), h = std::max(1, sz[1]);
  vtkCamera* cam = d.scene->GetActiveCamera();
  d.scene->ResetCameraClippingRange();
  render::Camera c;
  c.width = w, c.height = h;
  vtkMatrix4x4* view = cam->GetViewTransformMatrix();
  vtkMatrix4x4* proj = cam->GetProjectionTransformMatrix(double(w) / h, -1, 1);
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) c.view[size_t(4 * i + j)] = view->GetElement(i, j), c.projection[size_t(4 * i + j)] = proj->GetElement(i, j);
  const render::FrameVolumes fv = render::frameVolumes(*d.attrs, g, size_t(d.phase), uses, d.scales, d.motion ? &d.motion->field : nullptr);
  render::FrameBuffers fb;
  render::RenderSettings s;
  if (ocl::Context::shared()) {
    if (!d.caster) d.caster = std::make_unique<render::OpenCLRayCaster>();
    d.caster->setInputs(d.design, fv.inputs(), s);
    fb = d.caster->render(c);
  } else {
    fb = render::raycastReference(d.design, fv.inputs(), c, s);
  }
  std::string camKey;
  for (double v : c.view) camKey += std::to_string(v) + ",";
  const std::vector<float> composed = d.composer->push(std::move(fb), {d.cine->seriesInstanceUid, d.design.key(), camKey, size_t(d.phase), g.size[3]});
  // Show it: VTK image (rows bottom-up, as ours) in the background layer.
  d.imageData->SetDimensions(w, h, 1);
  d.imageData->AllocateScalars(VTK_UNSIGNED_CHAR, 3);
  auto* px = static_cast<unsigned char*>(d.imageData->GetScalarPointer());
  QImage img(w, h, QImage::Format_RGB888);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float* q = &composed[4 * size_t(y * w + x)];
      unsigned char rgb[3];
      for (int k = 0; k < 3; ++k) rgb[k] = static_cast<unsigned char>(std::lround(255.0f * std::clamp(q[k], 0.0f, 1.0f)));
      std::memcpy(px + 3 * size_t(y * w + x), rgb, 3);
      img.setPixel(x, h - 1 - y, qRgb(rgb[0], rgb[1], rgb[2]));
    }
  d.imageData->Modified();
  d.frame = img;
  d.background->ResetCamera();
  vtkCamera* bc = d.background->GetActiveCamera();
  bc->ParallelProjectionOn();
  bc->SetFocalPoint(0.5 * (w - 1), 0.5 * (h - 1), 0);
  bc->SetPosition(0.5 * (w - 1), 0.5 * (h - 1), 1000);
  bc->SetViewUp(0, 1, 0);
  bc->SetParallelScale(0.5 * h);
  d.background->ResetCameraClippingRange();
  const double t = d.cine->triggerTimesMs.size() > size_t(d.phase) ? d.cine->triggerTimesMs[size_t(d.phase)] : 0.0;
  const QString text = tr("%1   phase %2 / %3   %4 ms   %5").arg(QString::fromStdString(d.cine->studyLabel)).arg(d.phase + 1).arg(g.size[3]).arg(t, 0, 'f', 0).arg(QString::fromStdString(d.design.name));
  d.overlay->SetInput(text.toUtf8().constData());
  d.phaseLabel->setText(text);
  d.window->Render();
  emit frameRendered();
}

} // namespace motiontf::gui
