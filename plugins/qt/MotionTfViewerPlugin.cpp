// The Qt plugin behind MotionTfViewerApi.h: the workstation's embeddable
// viewer (gui/StudyViewer) and its loop exporter, behind the stable
// interface. Nothing of motiontf's own headers reaches the host.
#include "MotionTfViewerApi.h"

#include "LoopExport.h"
#include "StudyViewer.h"

#include <QByteArray>
#include <QDir>
#include <QEventLoop>
#include <QFile>
#include <QObject>
#include <QPointer>
#include <QTemporaryDir>
#include <QTimer>

#include <atomic>
#include <chrono>
#include <future>
#include <memory>
#include <vector>

namespace {

class Viewer final : public motiontf::gui::StudyViewer, public MotionTfViewer {
public:
  explicit Viewer(QWidget* parent) : StudyViewer(parent) {
    auto forgetPrevious = [this] { previous_.clear(); };
    QObject::connect(this, &StudyViewer::studyLoaded, this, forgetPrevious);
    QObject::connect(this, &StudyViewer::loadFailed, this, forgetPrevious);
    QObject::connect(this, &StudyViewer::loadCancelled, this, forgetPrevious);
  }

  QWidget* widget() override { return this; }
  void openFolder(const QString& folder) override { openStudy(folder); }

  QString openFiles(const QList<QByteArray>& files) override {
    auto dir = std::make_unique<QTemporaryDir>();
    if (!dir->isValid()) return QStringLiteral("A private folder for the files could not be made.");
    int k = 0;
    for (const QByteArray& bytes : files) {
      QFile f(QDir(dir->path()).filePath(QStringLiteral("%1.dcm").arg(k++, 5, 10, QLatin1Char('0'))));
      if (!f.open(QIODevice::WriteOnly) || f.write(bytes) != bytes.size()) return QStringLiteral("The files could not be written to a private folder (disk full?).");
    }
    // The previous folder may still be loading: it goes once this one has
    // loaded, failed or been cancelled (a superseded load still winding down
    // then only fails sooner, and its result is dropped either way).
    if (files_) previous_.push_back(std::move(files_));
    files_ = std::move(dir);
    openStudy(files_->path());
    return {};
  }

  bool hasStudy() const override { return StudyViewer::hasStudy(); }
  QString studyLabel() const override { return StudyViewer::studyLabel(); }

  QString setDesigns(const QStringList& designs) override {
    const int n = int(designs.size());
    if (n != 1 && n != 2 && n != 4) return QStringLiteral("Give 1, 2 or 4 designs.");
    setViewportCount(n);
    for (int i = 0; i < n; ++i) {
      if (QFile::exists(designs[i])) {
        setActiveViewport(i);
        const QString e = loadDesign(designs[i]);
        if (!e.isEmpty()) return e;
      } else if (!setViewportPreset(i, designs[i])) {
        return QStringLiteral("'%1' is neither a design file nor a preset.").arg(designs[i]);
      }
    }
    setActiveViewport(0);
    return {};
  }

  int phaseCount() const override { return StudyViewer::phaseCount(); }
  int phase() const override { return StudyViewer::phase(); }
  void setPhase(int p) override { StudyViewer::setPhase(p); }
  void play() override { StudyViewer::play(); }
  void pause() override { StudyViewer::pause(); }
  void rotate(double degrees) override {
    for (int i = 0; i < viewportCount(); ++i) rotateViewport(i, degrees);
  }
  void setView(MotionTfViewer::View v) override {
    using V = MotionTfViewer::View;
    setStandardView(v == V::ShortAxis ? StudyViewer::View::ShortAxis : v == V::LongAxis ? StudyViewer::View::LongAxis : StudyViewer::View::Reset);
  }

  QString exportLoop(const QString& out, int width, int height, int beats) override {
    if (!StudyViewer::hasStudy() || !studyInputs()) return QStringLiteral("No study is open.");
    if (running_.progress) return QStringLiteral("An export is already under way; wait for it or cancel it first.");
    // Under way from here (a wait for the motion included): cancelExport()
    // stops it, and a second call is refused. The host may delete the viewer
    // in either wait; then nothing of it is touched again.
    QPointer<Viewer> self(this);
    auto fraction = std::make_shared<std::atomic<double>>(0.0);
    auto progress = std::make_shared<motiontf::Progress>([fraction](double f, const std::string&) { fraction->store(f); });
    running_ = {progress, fraction};
    struct Ended {
      QPointer<Viewer>& self;
      ~Ended() {
        if (self) self->running_ = {};
      }
    } ended{self};
    try {
      motiontf::gui::LoopOptions o;
      o.tiles = exportTiles();
      o.width = width, o.height = height, o.beats = beats;
      o.validate();
      // The chain of flow and the motion designs need the study's motion,
      // which the viewer computes in the background: wait for it here.
      bool needsMotion = o.compose.chain;
      for (const auto& t : o.tiles) needsMotion = needsMotion || t.design.usesMotion();
      if (needsMotion && !hasMotion()) {
        QEventLoop wait;
        QObject::connect(this, &StudyViewer::motionReady, &wait, &QEventLoop::quit);
        QObject::connect(this, &StudyViewer::loadFailed, &wait, &QEventLoop::quit);
        QObject::connect(this, &StudyViewer::studyLoaded, &wait, &QEventLoop::quit);
        QObject::connect(this, &QObject::destroyed, &wait, &QEventLoop::quit);
        QTimer cancelled;
        QObject::connect(&cancelled, &QTimer::timeout, &wait, [&] {
          if (progress->cancelled()) wait.quit();
        });
        cancelled.start(50);
        QTimer::singleShot(30 * 60 * 1000, &wait, &QEventLoop::quit);
        wait.exec();
        if (!self) return QStringLiteral("The viewer was closed before its motion was ready.");
        if (progress->cancelled()) return QStringLiteral("The export was cancelled; nothing was written.");
        if (!hasMotion()) return QStringLiteral("The study's motion was not ready (another study was opened, or 30 minutes passed).");
        o.tiles = exportTiles();
      }
      // On a thread of its own, the host's events flowing meanwhile.
      auto work = std::async(std::launch::async, [study = studyInputs(), o, path = out.toStdString(), progress] {
        motiontf::gui::exportLoop(study, o, path, *progress);
      });
      QEventLoop wait;
      QTimer poll;
      QObject::connect(&poll, &QTimer::timeout, &wait, [&] {
        if (work.wait_for(std::chrono::seconds(0)) == std::future_status::ready) wait.quit();
      });
      QObject::connect(this, &QObject::destroyed, &wait, &QEventLoop::quit);
      poll.start(20);
      wait.exec();
      if (!self) {
        progress->cancel();
        work.wait();
        return QStringLiteral("The viewer was closed during the export; nothing was written.");
      }
      try {
        work.get();
      } catch (const motiontf::Cancelled&) {
        return QStringLiteral("The export was cancelled; nothing was written.");
      }
      return {};
    } catch (const std::exception& e) {
      return QString::fromStdString(e.what());
    }
  }

  double exportProgress() const override { return running_.fraction ? running_.fraction->load() : -1.0; }
  void cancelExport() override {
    if (running_.progress) running_.progress->cancel();
  }

private:
  struct Running {
    std::shared_ptr<motiontf::Progress> progress;
    std::shared_ptr<std::atomic<double>> fraction;
  } running_;
  std::unique_ptr<QTemporaryDir> files_;
  std::vector<std::unique_ptr<QTemporaryDir>> previous_;
};

} // namespace

class MotionTfViewerPlugin : public QObject, public MotionTfViewerFactory {
  Q_OBJECT
  Q_PLUGIN_METADATA(IID MOTIONTF_VIEWER_IID FILE "motiontf_viewer.json")
  Q_INTERFACES(MotionTfViewerFactory)

public:
  int apiMajor() const override { return MOTIONTF_VIEWER_API_MAJOR; }
  int apiMinor() const override { return MOTIONTF_VIEWER_API_MINOR; }
  MotionTfViewer* create(QWidget* parent) override { return new Viewer(parent); }
};

#include "MotionTfViewerPlugin.moc"
