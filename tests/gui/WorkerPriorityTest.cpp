// The viewer's GUI thread outranks its workers: while a study loads and its
// motion is computed (the flow on OpenCL's worker threads, the closure and
// the evidence on threads of their own) and its frames are made, every
// thread started meanwhile that does any measurable work (a clock tick)
// runs at a lower priority than the GUI thread. Where the kernel takes a
// requested time slice, the GUI thread runs with the short one the
// application asks for, and every worker with the scheduler's default. A
// process of its own: the OpenCL device must first open inside the viewer,
// as in the application.
#include "MotionCache.h"
#include "OpenCLContext.h"
#include "StudyViewer.h"
#include "TestData.h"
#include "ThreadPriority.h"

#include <QApplication>
#include <QFile>
#include <QDir>
#include <QSignalSpy>
#include <QSurfaceFormat>
#include <QTimer>
#include <QVTKOpenGLStereoWidget.h>
#include <QtTest/QtTest>

#include <map>

#include <sys/resource.h>
#include <unistd.h>

using motiontf::gui::StudyViewer;

namespace {

bool shortSlices = false;  // the kernel took askForShortTimeSlices() for the GUI thread

struct ThreadUse {
  QString name;
  double cpuSeconds = 0;  // the most seen
  int nice = 0;           // when it was seen so
  long sliceNs = -1;      // then too (/proc/self/task/*/sched: "se.slice"; -1 where not shown)
};

long sliceOf(const QString& tid) {
  QFile f("/proc/self/task/" + tid + "/sched");
  if (!f.open(QIODevice::ReadOnly)) return -1;
  for (const QByteArray& line : f.readAll().split('\n'))
    if (line.startsWith("se.slice")) return line.mid(line.indexOf(':') + 1).trimmed().toLong();
  return -1;
}

// Every thread of this process now: its name, CPU time and nice value (/proc/self/task/*/stat).
void sample(std::map<long, ThreadUse>& seen) {
  const long tick = sysconf(_SC_CLK_TCK);
  for (const QString& tid : QDir("/proc/self/task").entryList(QDir::Dirs | QDir::NoDotAndDotDot)) {
    QFile f("/proc/self/task/" + tid + "/stat");
    if (!f.open(QIODevice::ReadOnly)) continue;  // it ended meanwhile
    const QByteArray line = f.readAll();
    const int open = line.indexOf('('), close = line.lastIndexOf(')');
    if (open < 0 || close < open) continue;
    // After the name: state is field 3; utime 14, stime 15, nice 19.
    const QList<QByteArray> rest = line.mid(close + 2).split(' ');
    if (rest.size() < 17) continue;
    ThreadUse& u = seen[tid.toLong()];
    u.name = QString::fromUtf8(line.mid(open + 1, close - open - 1));
    const double cpu = double(rest[11].toLongLong() + rest[12].toLongLong()) / double(tick);
    if (cpu > u.cpuSeconds) u.cpuSeconds = cpu, u.nice = rest[16].toInt(), u.sliceNs = sliceOf(tid);
  }
}

} // namespace

class WorkerPriorityTest : public QObject {
  Q_OBJECT
private slots:
  void workersRunBelowTheGuiThread() {
    motiontf::test::ScratchDir cache;  // the motion is computed, not read from an earlier run's cache
    qputenv("MOTIONTF_CACHE_DIR", QByteArray::fromStdString(cache.path.string()));
    const int guiNice = getpriority(PRIO_PROCESS, 0);  // Linux: the calling thread's
    if (guiNice >= 19) QSKIP("the process runs at nice 19: no lower priority is left for its workers");
    StudyViewer viewer;
    viewer.resize(700, 500);
    viewer.show();
    QVERIFY(QTest::qWaitForWindowExposed(&viewer));
    std::map<long, ThreadUse> seen, before;
    sample(before);
    QTimer poll;
    QObject::connect(&poll, &QTimer::timeout, [&] { sample(seen); });
    poll.start(20);
    QSignalSpy loaded(&viewer, &StudyViewer::studyLoaded);
    viewer.openStudy("clean");
    QTRY_VERIFY_WITH_TIMEOUT(loaded.count() == 1, 60000 * motiontf::test::kSlowdown);
    viewer.setPreset("fig8c-motion-times-intensity");  // reads mu: the flow starts
    QTRY_VERIFY_WITH_TIMEOUT(viewer.hasMotion(), 180000 * motiontf::test::kSlowdown);
    QTRY_VERIFY_WITH_TIMEOUT(!viewer.isRendering(), 30000 * motiontf::test::kSlowdown);
    poll.stop();
    sample(seen);
    motiontf::flow::MotionCache::waitForPendingWrites();  // before the cache folder goes
    QCOMPARE(getpriority(PRIO_PROCESS, 0), guiNice);
    // The threads that were there before the study (the GUI thread, Qt's and
    // the GL driver's) are not the viewer's workers.
    // The slices, where the kernel shows them (se.slice: 6.14 and later, or backported).
    const long guiSlice = sliceOf(QString::number(getpid()));
    const bool checkSlices = shortSlices && guiSlice >= 0;
    if (checkSlices) QVERIFY2(guiSlice == 200000, qPrintable(QString("the GUI thread's slice is %1 ns").arg(guiSlice)));
    int workers = 0, slicesChecked = 0;
    for (const auto& [tid, u] : seen) {
      if (before.count(tid) || u.cpuSeconds <= 0) continue;
      ++workers;
      QVERIFY2(u.nice > guiNice, qPrintable(QString("thread %1 '%2' worked %3 s at nice %4, the GUI thread's is %5")
                                                .arg(tid).arg(u.name).arg(u.cpuSeconds, 0, 'f', 2).arg(u.nice).arg(guiNice)));
      if (checkSlices && u.sliceNs >= 0) {
        ++slicesChecked;
        QVERIFY2(u.sliceNs > guiSlice, qPrintable(QString("thread %1 '%2' worked with the GUI thread's short slice (%3 ns)").arg(tid).arg(u.name).arg(u.sliceNs)));
      }
    }
    if (checkSlices) QVERIFY2(slicesChecked > 0, "no worker's slice could be read");  // one that ended meanwhile has none
    else if (!shortSlices) qInfo("the short time slice was not granted (an older kernel, or refused): the slices were not checked");
    else qInfo("this kernel shows no time slices in /proc: the slices were not checked");
    // The load and the motion task's threads at least; with an OpenCL device
    // (open by now: asking does not open it here) also the device's opening
    // and its pool, which the flow ran on.
    const bool device = motiontf::ocl::Context::shared() != nullptr;
    qInfo("%d worker threads seen working, OpenCL device: %s", workers, device ? "yes" : "no");
    QVERIFY2(workers >= (device ? 5 : 3), qPrintable(QString("only %1 worker threads seen working").arg(workers)));
  }
};

int main(int argc, char** argv) {
  shortSlices = motiontf::askForShortTimeSlices();  // as the application's window does, before any thread
  QSurfaceFormat::setDefaultFormat(QVTKOpenGLStereoWidget::defaultFormat());
  QApplication app(argc, argv);
  WorkerPriorityTest t;
  return QTest::qExec(&t, argc, argv);
}

#include "WorkerPriorityTest.moc"
