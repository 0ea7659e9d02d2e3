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

#include <memory>
#include <vector>

namespace {

class Viewer final : public motiontf::gui::StudyViewer, public MotionTfViewer {
public:
  explicit Viewer(QWidget* parent) : StudyViewer(parent) {}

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
    // The previous folder may still be loading: it goes with the viewer, not now.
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
    try {
      motiontf::gui::LoopOptions o;
      o.tiles = exportTiles();
      o.width = width, o.height = height, o.beats = beats;
      o.validate();
      // The chain of flow and the motion designs need the study's motion,
      // which the viewer computes in the background: wait for it here (the
      // call blocks, events keep flowing).
      bool needsMotion = o.compose.chain;
      for (const auto& t : o.tiles) needsMotion = needsMotion || t.design.usesMotion();
      if (needsMotion && !hasMotion()) {
        // The host may close the viewer or open another study meanwhile.
        QPointer<Viewer> self(this);
        QEventLoop wait;
        QObject::connect(this, &StudyViewer::motionReady, &wait, &QEventLoop::quit);
        QObject::connect(this, &StudyViewer::loadFailed, &wait, &QEventLoop::quit);
        QObject::connect(this, &StudyViewer::studyLoaded, &wait, &QEventLoop::quit);
        QObject::connect(this, &QObject::destroyed, &wait, &QEventLoop::quit);
        QTimer::singleShot(30 * 60 * 1000, &wait, &QEventLoop::quit);
        wait.exec();
        if (!self) return QStringLiteral("The viewer was closed before its motion was ready.");
        if (!hasMotion()) return QStringLiteral("The study's motion was not ready (another study was opened, or 30 minutes passed).");
        o.tiles = exportTiles();
      }
      motiontf::gui::exportLoop(studyInputs(), o, out.toStdString());
      return {};
    } catch (const std::exception& e) {
      return QString::fromStdString(e.what());
    }
  }

private:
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
