// The study viewer's frames and playback: every visible viewport asks its
// FrameWorker for the frame of its phase; once the camera rests the worker
// fills the viewport's cycle, and playback shows composed frames from it,
// advancing only once the last phase is on screen.
#include "StudyViewerImpl.h"

#include "LoopExport.h"

#include "OpacityCurveEditor.h"
#include "SeriesTableModel.h"

#include <QVTKOpenGLStereoWidget.h>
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

std::vector<LoopTile> StudyViewer::exportTiles() const {
  std::vector<LoopTile> tiles;
  for (int i = 0; i < d_->visible; ++i) {
    const Viewport& v = *d_->viewports[size_t(i)];
    LoopTile t;
    t.design = v.design;
    t.camera = v.scene->camera(false);
    t.phaseOffset = v.phaseOffset;
    tiles.push_back(std::move(t));
  }
  return tiles;
}

std::shared_ptr<render::StudyInputs> StudyViewer::studyInputs() const { return d_->study; }

render::Camera StudyViewer::renderCamera(int i) const { return d_->viewports[size_t(std::clamp(i, 0, 3))]->scene->camera(false); }

StudyViewer::ShownFrame StudyViewer::shownFrame(int i) const { return d_->viewports[size_t(std::clamp(i, 0, 3))]->shown; }
bool StudyViewer::cycleComplete(int i) const {
  const Viewport& v = *d_->viewports[size_t(std::clamp(i, 0, 3))];
  return !v.worker.busy() && v.worker.cycleComplete();
}

QRect StudyViewer::viewportRect(int i) const {
  const QWidget* w = d_->viewports[size_t(std::clamp(i, 0, 3))]->scene->widget();
  return QRect(w->mapTo(this, QPoint(0, 0)), w->size());
}

QImage StudyViewer::currentFrame(int i) const { return d_->viewports[size_t(i < 0 ? d_->active : std::clamp(i, 0, 3))]->scene->frame(); }

bool StudyViewer::isRendering() const {
  if (d_->renderPending) return true;
  for (const auto& vp : d_->viewports)
    if ((vp->showing && vp->worker.busy()) || vp->dirty || vp->refineDue) return true;
  return false;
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
  if (v.design.usesMotion() && !d.motion)
    return v.scene->showMessage(QString::fromStdString(v.design.name) + ": " +
                                (d.motionStopped.isEmpty() ? tr("computing motion...") : d.motionStopped + tr("; Compute motion starts it again")));
  if (v.standardDvr) {
    v.dirty = false;
    v.scene->showStandardDvr(*d.study->attributes().get(Attribute::I, size_t(vphase)), d.cine->geometry(), v.design,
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
  const int divisor = v.preview && v.dragging ? 4 : (d.interactive || v.preview) ? 2 : 1;
  FrameJob job{{v.design, v.scene->camera(divisor), {}},
               std::size_t(vphase),
               isPlaying() ? FrameJob::Kind::ShowWithHistory : FrameJob::Kind::Show,
               fullW,
               fullH,
               ++d.requests};
  v.showing = v.worker.start(std::move(job));
  d.lastShowRequest = std::chrono::steady_clock::now();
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
      // A full frame of a design already edited again is not shown: the
      // newer edit's preview follows. Previews always are (in a drag each is
      // the newest frame there is, and frames land in the order asked for).
      const bool reduced = r->frame && int(r->frame->width) < r->job.fullW;
      const bool stale = v.dirty && !reduced && r->job.view.design.key() != v.design.key();
      if (!r->fallback.empty() && !v.fallbackSaid) {
        v.fallbackSaid = true;
        QString why = QString::fromStdString(r->fallback);
        while (why.endsWith('.')) why.chop(1);
        d.ui.status->setText(tr("%1; the CPU reference renders instead (slower).").arg(why));
      }
      if (!r->error.empty()) {
        d.ui.status->setText(QString::fromStdString(r->error));
      } else if (wasShow && r->frame && i < d.visible && !stale) {
        // A still frame stays as it was made; the cycle's composed frames show once it plays or steps.
        const auto& f = *r->frame;
        const double t = d.cine->triggerTimesMs.size() > f.phase ? d.cine->triggerTimesMs[f.phase] : 0.0;
        const auto shownAt = std::chrono::steady_clock::now();
        v.scene->showFrame(f, r->job.fullW, r->job.fullH,
                           tr("%1\nopacity %2\nphase %3 / %4   %5 ms   %6")
                               .arg(QString::fromStdString(r->job.view.design.name), QString::fromStdString(r->job.view.design.opacity.text()))
                               .arg(f.phase + 1)
                               .arg(phaseCount())
                               .arg(t, 0, 'f', 0)
                               .arg(QString::fromStdString(d.cine->studyLabel)));
        v.onScreenMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - shownAt).count();
        v.shown = {int(f.phase), f.history, r->fullHistory, f.fromCache, int(f.width), int(f.height), r->job.serial, r->job.view.design.key()};
        shown = true;
        if (!reduced && !f.fromCache)  // what the next edit's full frame will take (Viewport::fullFrameMs)
          v.fullFrameMs = r->ms + v.onScreenMs;
        // An edit's preview landed with nothing newer waiting: refine it,
        // now, or in a drag once the edits pause (the next one is due
        // within 100 ms, and a full frame in flight would hold up its
        // preview).
        if (v.preview && !v.dirty) {
          if (!v.dragging) {
            v.preview = false;
            v.dirty = true;
          } else {
            const auto edit = v.lastEdit;
            const auto wait = std::chrono::duration_cast<std::chrono::milliseconds>(edit + Impl::kDragPause - std::chrono::steady_clock::now());
            v.refineDue = true;
            QTimer::singleShot(std::max<int>(0, int(wait.count())), this, [this, i, edit] {
              Viewport& w = *d_->viewports[size_t(i)];
              if (w.lastEdit != edit) return;  // edited again: that edit's preview decides
              w.refineDue = false;
              if (!w.preview || w.dirty) return;  // refined already, or a frame is asked for anyway
              w.preview = false;
              w.dirty = true;
              requestRender();
            });
          }
        }
      }
    }
    if (v.worker.busy()) {
      busy = true;
      continue;
    }
    if (i >= d.visible || !d.cine) continue;
    // The chain's cycle is made again once the motion lands (its frames then
    // carry motion buffers), so while the flow runs a fill would only take
    // the cores from it.
    const bool motionComing = d.compose.chain && !d.motion && d.work->computingMotion();
    if (v.dirty) {
      renderViewport(i);
    } else if (!d.interactive && !v.standardDvr && !v.worker.cycleComplete() && !(v.design.usesMotion() && !d.motion) && !motionComing) {
      // The view rests: fill the cycle in the background, from this phase on.
      if (std::chrono::steady_clock::now() - d.lastShowRequest < Impl::kFillAfterRest) {
        busy = true;  // look again shortly
        continue;
      }
      const auto [fullW, fullH] = v.scene->windowSize();
      v.worker.start({{v.design, v.scene->camera(false), {}}, std::size_t(viewportPhase(i)), FrameJob::Kind::Fill, fullW, fullH});
    }
    busy = busy || v.worker.busy();
  }
  if (!busy) d.framePoll->stop();
  if (shown) emit frameRendered();
}

} // namespace motiontf::gui
