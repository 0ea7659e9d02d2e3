// An example desktop host: it links Qt only (none of motiontf), loads the
// viewer plugin by path with QPluginLoader, checks its metadata and
// interface version, embeds the viewer, and drives it through
// MotionTfViewerApi.h: a study from a folder and from memory, designs,
// phase and camera linking, and a loop export checked by ffprobe.
#include "MotionTfViewerApi.h"

#include <QApplication>
#include <QDir>
#include <QFile>
#include <QJsonObject>
#include <QPluginLoader>
#include <QProcess>
#include <QSignalSpy>
#include <QTemporaryDir>
#include <QVBoxLayout>
#include <QWidget>
#include <QtTest>

class QtPluginHost : public QObject {
  Q_OBJECT

private slots:
  void loadsAndDrivesTheViewer() {
    QPluginLoader loader(QStringLiteral(MOTIONTF_VIEWER_PLUGIN));
    const QJsonObject meta = loader.metaData();
    QCOMPARE(meta.value("IID").toString(), QStringLiteral(MOTIONTF_VIEWER_IID));
    QCOMPARE(meta.value("MetaData").toObject().value("apiMajor").toInt(), MOTIONTF_VIEWER_API_MAJOR);
    QObject* instance = loader.instance();
    QVERIFY2(instance, qPrintable(loader.errorString()));
    auto* factory = qobject_cast<MotionTfViewerFactory*>(instance);
    QVERIFY(factory);
    QCOMPARE(factory->apiMajor(), MOTIONTF_VIEWER_API_MAJOR);
    QVERIFY(factory->apiMinor() >= 0);
    const int factoryMinor = factory->apiMinor();

    QWidget window;
    auto* layout = new QVBoxLayout(&window);
    MotionTfViewer* viewer = factory->create(&window);
    layout->addWidget(viewer->widget());
    window.resize(900, 600);
    window.show();

    QCOMPARE(viewer->setDesigns({"fig3a-intensity", "fig8c-motion-times-intensity"}), QString());
    QVERIFY(!viewer->setDesigns({"no-such-design"}).isEmpty());
    QVERIFY(!viewer->setDesigns({"a", "b", "c"}).isEmpty());
    QCOMPARE(viewer->setDesigns({"fig3a-intensity", "fig8c-motion-times-intensity"}), QString());

    QSignalSpy loaded(viewer->widget(), SIGNAL(studyLoaded()));
    QSignalSpy failed(viewer->widget(), SIGNAL(loadFailed(QString)));
    QSignalSpy phases(viewer->widget(), SIGNAL(phaseChanged(int)));
    QVERIFY(loaded.isValid() && failed.isValid() && phases.isValid());
    // The rest drives it on a real series (loading and designs above need none).
    const QString study = QStringLiteral(MOTIONTF_SHARED_DATA "/sunnybrook_scd_sax/final_data/dicoms/SCD0000101");
    if (!QDir(study).exists()) QSKIP("the shared real series is not here");
    viewer->openFolder(study);
    QVERIFY2(loaded.wait(120000), failed.isEmpty() ? "no studyLoaded()" : qPrintable(failed.first().first().toString()));
    QVERIFY(viewer->hasStudy());
    QCOMPARE(viewer->phaseCount(), 20);
    const QString label = viewer->studyLabel();
    QVERIFY(label.startsWith("ST-"));

    // The host's phase drives ours, and ours is reported back.
    viewer->pause();
    phases.clear();
    viewer->setPhase(7);
    QCOMPARE(viewer->phase(), 7);
    QVERIFY(phases.count() > 0 || phases.wait(2000));
    QCOMPARE(phases.last().first().toInt(), 7);
    // The host's camera moves ours: what a loop shows changes with rotate()
    // and setView(), and only then (the same export twice is the same bytes).
    QTemporaryDir out;
    auto shown = [&](const QString& name) {
      const QString file = out.filePath(name + ".apng");
      [&] { QCOMPARE(viewer->exportLoop(file, 64, 64, 1), QString()); }();
      QFile f(file);
      return f.open(QIODevice::ReadOnly) ? f.readAll() : QByteArray();
    };
    const QByteArray before = shown("before");
    QVERIFY(!before.isEmpty());
    QCOMPARE(shown("again"), before);
    viewer->rotate(30);
    const QByteArray rotated = shown("rotated");
    QVERIFY2(rotated != before, "rotate(30) left the view as it was");
    viewer->setView(MotionTfViewer::View::ShortAxis);
    QVERIFY2(shown("short-axis") != rotated, "setView(ShortAxis) left the view as it was");

    // A loop of what it shows, checked by ffprobe.
    const QString loop = out.filePath("host.apng");
    QCOMPARE(viewer->exportLoop(loop, 256, 128, 1), QString());
    QProcess probe;
    probe.start("ffprobe", {"-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries", "stream=nb_read_frames,width,height",
                            "-of", "csv=p=0", loop});
    QVERIFY(probe.waitForFinished(60000));
    QCOMPARE(QString::fromUtf8(probe.readAllStandardOutput()).trimmed(), QStringLiteral("256,128,20"));
    QVERIFY(!viewer->exportLoop(out.filePath("x.gif"), 256, 128, 1).isEmpty());
    // The host's events keep flowing while a loop is written (minor version
    // 1): its timer sees the progress and cancels, and nothing is written.
    QVERIFY(factoryMinor >= 1);
    QCOMPARE(viewer->exportProgress(), -1.0);
    int ticks = 0;
    double seen = -1;
    QTimer tick;
    QObject::connect(&tick, &QTimer::timeout, [&] {
      ++ticks;
      seen = std::max(seen, viewer->exportProgress());
      if (ticks == 10) viewer->cancelExport();
    });
    tick.start(10);
    const QString cancelled = out.filePath("cancelled.mp4");
    const QString why = viewer->exportLoop(cancelled, 512, 512, 3);
    tick.stop();
    QVERIFY2(ticks >= 10, qPrintable(QString("the host's timer fired %1 times during the export").arg(ticks)));
    QVERIFY(seen >= 0);
    QVERIFY2(why.contains("cancelled"), qPrintable(why));
    QVERIFY(!QFile::exists(cancelled));
    QCOMPARE(viewer->exportProgress(), -1.0);

    // The same series from memory, as a host that holds the files would give it.
    QList<QByteArray> files;
    for (const QString& name : QDir(study).entryList({"*.dcm"}, QDir::Files)) {
      QFile f(QDir(study).filePath(name));
      QVERIFY(f.open(QIODevice::ReadOnly));
      files.push_back(f.readAll());
    }
    loaded.clear();
    QCOMPARE(viewer->openFiles(files), QString());
    QVERIFY2(loaded.wait(120000), "the in-memory study did not load");
    QCOMPARE(viewer->studyLabel(), label);
    QCOMPARE(viewer->phaseCount(), 20);
  }
};

QTEST_MAIN(QtPluginHost)
#include "QtPluginHost.moc"
