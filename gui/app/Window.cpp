// The standalone window: a thin QMainWindow around the embeddable
// StudyViewer (File > Open, drag and drop, `motiontf DIR`), and `--demo`,
// which opens the built-in phantom with a 2 x 2 comparison of I, gI, mu and
// mu*I, playing. Without a display the demo says so in one line and renders
// the same comparison to an image file instead.
#include "Commands.h"

#include "CommandSupport.h"

#include "Anonymiser.h"
#include "AtomicFile.h"
#include "ExportDialog.h"
#include "PacsDialog.h"
#include "FramePipeline.h"
#include "LoopExport.h"
#include "MotionCache.h"
#include "RecentStudies.h"
#include "StudyInput.h"
#include "StudyViewer.h"
#include "TfDesign.h"
#include "ThreadPriority.h"
#include "WindowGrab.h"

#include <QApplication>
#include <QDir>
#include <QFileInfo>
#include <QProgressDialog>
#include <QRandomGenerator>
#include <QDragEnterEvent>
#include <QFileDialog>
#include <QGuiApplication>
#include <QImage>
#include <QMainWindow>
#include <QMenu>
#include <QMenuBar>
#include <QSettings>
#include <QMimeData>
#include <QStatusBar>
#include <QSurfaceFormat>
#include <QTimer>
#include <QVTKOpenGLStereoWidget.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <future>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <filesystem>

#include <unistd.h>

namespace motiontf::app {

namespace {

const char* kDemoScene = "distractors";
const char* kDemoPresets[4] = {"fig3a-intensity", "fig3b-intensity-gradient", "fig3c-motion", "fig8c-motion-times-intensity"};

class Window : public QMainWindow {
public:
  Window() {
    viewer_ = new gui::StudyViewer(this);
    setCentralWidget(viewer_);
    setAcceptDrops(true);
    setWindowTitle("motiontf");
    auto* file = menuBar()->addMenu(tr("&File"));
    file->addAction(tr("&Open study folder…"), this, [this] {
      const QString dir = QFileDialog::getExistingDirectory(this, tr("Open a study folder"));
      if (!dir.isEmpty()) open(dir);
    }, QKeySequence::Open);
    file->addAction(tr("Open &phantom scene…"), this, [this] {
      const QString f = QFileDialog::getOpenFileName(this, tr("Open a phantom scene"), {}, tr("Scenes (*.json)"));
      if (!f.isEmpty()) open(f);
    });
    file->addAction(tr("Open from &PACS…"), this, [this] {
      auto* dialog = new gui::PacsDialog(this);
      dialog->setAttribute(Qt::WA_DeleteOnClose);
      connect(dialog, &gui::PacsDialog::retrieved, this, [this, dialog](const QString& folder) {
        open(folder);
        dialog->accept();
      });
      dialog->show();
    });
    recentMenu_ = file->addMenu(tr("Open &recent"));
    rebuildRecent();
    file->addSeparator();
    file->addAction(tr("Save &session…"), this, [this] {
      const QString f = QFileDialog::getSaveFileName(this, tr("Save the session"), {}, tr("Sessions (*.json)"));
      if (f.isEmpty()) return;
      const QString err = viewer_->saveSession(f);
      statusBar()->showMessage(err.isEmpty() ? tr("Session saved.") : err);
    });
    file->addAction(tr("&Restore session…"), this, [this] {
      const QString f = QFileDialog::getOpenFileName(this, tr("Restore a session"), {}, tr("Sessions (*.json)"));
      if (f.isEmpty()) return;
      const QString err = viewer_->restoreSession(f);
      if (!err.isEmpty()) statusBar()->showMessage(err);
    });
    anonymiseAction_ = file->addAction(tr("Write &anonymised copy…"), this, [this] { writeAnonymisedCopy(); });
    anonymiseAction_->setEnabled(false);
    file->addSeparator();
    file->addAction(tr("&Export loop…"), this, [this] {
      auto* dialog = new gui::ExportDialog(viewer_, this);
      dialog->setAttribute(Qt::WA_DeleteOnClose);
      dialog->show();
    });
    file->addSeparator();
    file->addAction(tr("&Quit"), this, &QWidget::close, QKeySequence::Quit);
    connect(viewer_, &gui::StudyViewer::loadFailed, this, [this](const QString& s) { statusBar()->showMessage(s); });
    connect(viewer_, &gui::StudyViewer::loadCancelled, this, [this] { statusBar()->showMessage(tr("Loading cancelled."), 4000); });
    connect(viewer_, &gui::StudyViewer::studyLoaded, this, [this] {
      statusBar()->showMessage(tr("Study loaded."), 4000);
      setWindowTitle("motiontf — " + viewer_->studyLabel());  // the pseudonym, never the folder
      const QString identity = viewer_->identityWarning();
      anonymiseAction_->setEnabled(!identity.isEmpty());
      if (!identity.isEmpty()) statusBar()->showMessage(identity);
      if (!viewer_->rememberedSource().isEmpty()) {
        gui::RecentStudies(settings_).add(viewer_->studyLabel(), viewer_->rememberedSource());
        rebuildRecent();
      }
    });
    resize(1280, 800);
  }
  gui::StudyViewer* viewer() { return viewer_; }
  void open(const QString& what) {
    statusBar()->showMessage(tr("Loading…"));
    viewer_->openStudy(what);
  }

protected:
  void dragEnterEvent(QDragEnterEvent* e) override {
    if (e->mimeData()->hasUrls()) e->acceptProposedAction();
  }
  void dropEvent(QDropEvent* e) override {
    const auto urls = e->mimeData()->urls();
    if (!urls.isEmpty() && urls.first().isLocalFile()) open(urls.first().toLocalFile());
  }

private:
  // The open study's folder, de-identified into a new folder beside a chosen
  // one, then opened (the work off the GUI thread, with progress and cancel).
  void writeAnonymisedCopy() {
    const QString source = viewer_->studySource();
    if (source.isEmpty() || !QFileInfo(source).isDir()) return;
    const QString parent = QFileDialog::getExistingDirectory(this, tr("Where the anonymised copy goes"));
    if (parent.isEmpty()) return;
    // Not named from the study's label: that is a hash of the original UID, and would link the copy to it.
    const QString out = QDir(parent).filePath(QString("anonymised-%1").arg(QRandomGenerator::global()->generate(), 8, 16, QChar('0')));
    auto fraction = std::make_shared<std::atomic<int>>(0);
    auto task = std::make_shared<Progress>([fraction](double f, const std::string&) { *fraction = int(f * 1000); });
    auto* dialog = new QProgressDialog(tr("Writing the anonymised copy…"), tr("Cancel"), 0, 1000, this);
    dialog->setAttribute(Qt::WA_DeleteOnClose);
    dialog->setMinimumDuration(0);
    auto result = std::make_shared<std::future<std::string>>(std::async(std::launch::async, [task, source, out] {
      lowerThisThreadPriority();
      try {
        dicom::Anonymiser().anonymiseFolder(source.toStdString(), out.toStdString(), *task);
        return std::string();
      } catch (const Cancelled&) {
        return std::string("Cancelled; no copy was written.");
      } catch (const std::exception& e) {
        return std::string(e.what());
      }
    }));
    connect(dialog, &QProgressDialog::canceled, this, [task] { task->cancel(); });
    // Closing the window mid-copy: cancel first, so that the wait for the
    // task (the future goes with the dialog's timer) is at most one file.
    connect(dialog, &QObject::destroyed, [task] { task->cancel(); });
    auto* timer = new QTimer(dialog);
    connect(timer, &QTimer::timeout, this, [this, timer, dialog, fraction, result, out, source] {
      dialog->setValue(*fraction);
      if (result->wait_for(std::chrono::seconds(0)) != std::future_status::ready) return;
      timer->stop();
      const std::string error = result->get();
      dialog->close();
      if (!error.empty()) {
        // The source folder's name can carry identity: never shown.
        QString sentence = QString::fromStdString(error);
        sentence.replace(source, tr("the study folder"));
        statusBar()->showMessage(sentence);
        return;
      }
      open(out);
    });
    timer->start(50);
  }

  void rebuildRecent() {
    recentMenu_->clear();
    const gui::RecentStudies recent(settings_);
    const auto entries = recent.entries();
    const QStringList texts = recent.menuTexts();  // labels only, never the path
    for (std::size_t i = 0; i < entries.size(); ++i) {
      const QString source = entries[i].source;
      recentMenu_->addAction(texts[int(i)], this, [this, source] { open(source); });
    }
    recentMenu_->setEnabled(!entries.empty());
  }
  gui::StudyViewer* viewer_ = nullptr;
  QSettings settings_{"motiontf", "motiontf"};
  QMenu* recentMenu_ = nullptr;
  QAction* anonymiseAction_ = nullptr;
};

bool haveDisplay() {
  const char* d = std::getenv("DISPLAY");
  const char* w = std::getenv("WAYLAND_DISPLAY");
  return (d && *d) || (w && *w);
}

// The demo's comparison without a window: a still of the loop export (our
// ray caster, no GL needed), four tiles annotated with their designs.
int renderDemoHeadless(const std::filesystem::path& out) {
  HeadlessGui headless;
  auto in = std::make_shared<gui::LoadedInput>(gui::loadStudyOrScene(kDemoScene, Progress::none(), false));
  auto study = std::make_shared<render::StudyInputs>(in->cine, in);
  auto motion = std::make_shared<flow::MotionResult>(flow::cachedMotion(in->cine, flow::FlowParams{}));
  study->setMotion(std::shared_ptr<const MotionField4D>(motion, &motion->field));
  const std::size_t phase = 4;
  gui::LoopOptions o;
  o.width = o.height = 960;
  for (const char* preset : kDemoPresets) o.tiles.push_back({tf::preset(preset), 0, 20, std::nullopt, 0});
  try {
    sayFallback(gui::exportStill(study, o, phase, out).fallbackReason);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "motiontf: %s\n", e.what());
    return 1;
  }
  std::printf("No display: rendered the demo comparison (I, gI, mu, mu*I on the '%s' phantom, phase %zu) headlessly to %s\n", kDemoScene, phase,
              std::filesystem::absolute(out).c_str());
  return 0;
}

} // namespace

int runWindow(const WindowArgs& a) {
  if (!haveDisplay()) {
    if (!a.demo) {
      std::fprintf(stderr, "motiontf: no display (DISPLAY is not set); the window cannot open. Use the command-line tools (motiontf --help), or --demo to render the demo comparison to an image.\n");
      return 2;
    }
    const std::filesystem::path out = a.demoImage.empty() ? std::filesystem::path("motiontf-demo.png") : a.demoImage;
    try {
      requireNewFile(out);  // before the phantom and its motion
    } catch (const std::invalid_argument& e) {
      std::fprintf(stderr, "motiontf: %s\n", e.what());
      return 2;
    }
    return renderDemoHeadless(out);
  }
  askForShortTimeSlices();  // before Qt and the GL driver start their threads from this one
  QSurfaceFormat::setDefaultFormat(QVTKOpenGLStereoWidget::defaultFormat());
  int argc = 1;
  char arg0[] = "motiontf";
  char* argv[] = {arg0, nullptr};
  QApplication app(argc, argv);
  Window w;
  w.show();
  if (a.demo) {
    gui::StudyViewer* v = w.viewer();
    v->setViewportCount(4);
    for (int i = 0; i < 4; ++i) v->setViewportPreset(i, kDemoPresets[i]);
    QObject::connect(v, &gui::StudyViewer::studyLoaded, v, [v] { v->play(); });
    w.open(kDemoScene);
  } else if (!a.study.empty()) {
    w.open(QString::fromStdString(a.study));
  }
  // Scripted runs: the window, each viewport's own frame (the pipeline's
  // image, no overlays) and where each viewport sits in the window.
  auto finish = [&](int code) {  // by value: a failed write changes it
    if (!a.saveSession.empty()) {
      const QString err = w.viewer()->saveSession(QString::fromStdString(a.saveSession));
      if (!err.isEmpty()) {
        std::fprintf(stderr, "motiontf: %s\n", err.toUtf8().constData());
        code = code ? code : 2;
      }
    }
    if (!a.screenshot.empty()) {
      const QImage shot = gui::grabWindow(w);
      shot.save(QString::fromStdString(a.screenshot));
      gui::StudyViewer* v = w.viewer();
      const std::filesystem::path base = std::filesystem::path(a.screenshot).replace_extension();
      nlohmann::json places = nlohmann::json::array();
      const double scale = double(shot.width()) / w.width();  // the grab's pixels per window point
      for (int i = 0; i < v->viewportCount(); ++i) {
        v->currentFrame(i).save(QString::fromStdString(base.string() + "-viewport-" + std::to_string(i) + ".png"));
        const QRect inViewer = v->viewportRect(i);
        const QRect r(v->mapTo(&w, inViewer.topLeft()) * scale, inViewer.size() * scale);
        places.push_back({{"x", r.x()}, {"y", r.y()}, {"width", r.width()}, {"height", r.height()}});
      }
      const std::string text = nlohmann::json{{"ready", code == 0}, {"viewports", places}}.dump(2) + "\n";
      try {
        writeFileAtomically(base.string() + ".json", [&](const std::filesystem::path& tmp) {
          std::ofstream out(tmp);
          out << text;
          return bool(out.flush());
        });
      } catch (const std::exception& e) {
        std::fprintf(stderr, "motiontf: %s\n", e.what());
        code = code ? code : 2;
      }
    }
    app.exit(code);
  };
  if (a.quitAfterMs > 0) {
    if (a.quitWhenReady) {
      auto* poll = new QTimer(&app);
      QObject::connect(poll, &QTimer::timeout, &app, [&, poll] {
        gui::StudyViewer* v = w.viewer();
        bool ready = v->hasStudy() && v->hasMotion() && !v->isBusy();
        for (int i = 0; ready && i < v->viewportCount(); ++i) ready = !v->currentFrame(i).isNull();
        if (!ready) return;
        // Hold the picture still, so that the window and the viewports' frames are captured at one phase.
        if (v->isPlaying()) v->pause();
        if (v->isRendering()) return;
        poll->stop();
        finish(0);
      });
      poll->start(200);
    }
    QTimer::singleShot(a.quitAfterMs, &app, [&] {
      if (a.quitWhenReady)
        std::fprintf(stderr, "motiontf: not ready after %d ms (the study, its motion or a viewport's frame is still being made).\n", a.quitAfterMs);
      finish(a.quitWhenReady ? 3 : 0);
    });
  }
  return app.exec();
}

} // namespace motiontf::app
