// Interaction in the real StudyViewer widget, viewport 512 x 512, on the
// demo's study (the distractors phantom): the time from a TF edit to its
// first frame on screen (the half-size preview) and to its full frame, for
// curve, colour-map and expression edits; a drag (edits faster than frames);
// how long the GUI thread is ever blocked meanwhile, and by what; and, given a study
// folder, the time from opening it to its first frame, to the end of its
// flow in the background, and to beating from the cached flow. Run under
// xvfb-run (VTK shows the frame through Mesa).
//   viewer_latency [--edits N] [--study FOLDER [--open-only]]
#include "Allocator.h"
#include "RayCaster.h"
#include "StudyViewer.h"
#include "ThreadPriority.h"

#include <CLI/CLI.hpp>

#include <QApplication>
#include <QElapsedTimer>
#include <QFile>
#include <QSignalSpy>
#include <QSurfaceFormat>
#include <QTemporaryDir>
#include <QThread>
#include <QTimer>
#include <QVTKOpenGLStereoWidget.h>
#include <QtTest/QtTest>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

#include <fcntl.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

using motiontf::gui::StudyViewer;

namespace {

// Waits in the event loop (asleep between events, as a user's session is:
// a loop that polls would take a core from the viewer's own workers).
bool waitFor(const std::function<bool()>& done, int ms) {
  QElapsedTimer t;
  t.start();
  QTimer tick;  // wakes the wait at least every 2 ms to look at `done`
  tick.start(2);
  while (!done()) {
    if (t.elapsed() > ms) return false;
    QCoreApplication::processEvents(QEventLoop::AllEvents | QEventLoop::WaitForMoreEvents);
  }
  return true;
}

void pause(int ms) {
  waitFor([] { return false; }, ms);
}

// The process's resident memory now (MB), from /proc.
double residentMb() {
  QFile f("/proc/self/status");
  if (!f.open(QIODevice::ReadOnly)) return 0;
  for (const QByteArray& line : f.readAll().split('\n'))
    if (line.startsWith("VmRSS:")) return line.mid(6).trimmed().split(' ').front().toDouble() / 1024.0;
  return 0;
}

double at(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[size_t(q * double(v.size() - 1) + 0.5)];
}

// The longest gaps between the ticks of a 1 ms timer on the GUI thread: how
// long the window was ever unable to answer.
struct StallProbe {
  QTimer timer;
  QElapsedTimer clock;
  std::vector<double> gaps;
  qint64 last = -1;
  StallProbe() {
    timer.setInterval(1);
    timer.setTimerType(Qt::PreciseTimer);
    QObject::connect(&timer, &QTimer::timeout, [this] {
      const qint64 now = clock.nsecsElapsed();
      if (last >= 0) gaps.push_back(double(now - last) * 1e-6);
      last = now;
    });
    clock.start();
    timer.start();
  }
  void reset() {  // watch afresh from here on
    gaps.clear();
    last = -1;
  }
};

// The GUI thread's processor time so far (ms, its CPU clock) and its time
// waiting for a core (ms, the kernel's schedstat, NaN where unreadable): a
// block longer than both together slept, on the X server, the GL driver's
// threads or a lock.
struct ThreadTimes {
  double cpuMs = 0, runQueueMs = 0;
  static ThreadTimes now() {
    static const int schedstat = ::open("/proc/thread-self/schedstat", O_RDONLY | O_CLOEXEC);  // first opened on the GUI thread
    ThreadTimes t;
    timespec cpu{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &cpu);
    t.cpuMs = double(cpu.tv_sec) * 1e3 + double(cpu.tv_nsec) * 1e-6;
    t.runQueueMs = NAN;
    char text[96];
    const ssize_t n = schedstat >= 0 ? ::pread(schedstat, text, sizeof text - 1, 0) : -1;
    unsigned long long waiting = 0;
    if (n > 0) {
      text[n] = 0;
      if (std::sscanf(text, "%*llu %llu", &waiting) == 1) t.runQueueMs = double(waiting) * 1e-6;  // the second field
    }
    return t;
  }
};

// The GUI thread's events, each timed: the longest blocks name their cause
// (the receiver's object name or class, and the event's type) and how much
// of them the thread ran and how much it waited for a core.
struct TimedApplication : QApplication {
  using QApplication::QApplication;
  std::vector<std::pair<double, std::string>> slow;  // top-level events over 8 ms since cleared
  int depth = 0;
  bool notify(QObject* o, QEvent* e) override {
    if (QThread::currentThread() != thread()) return QApplication::notify(o, e);  // the GUI thread's events only
    QElapsedTimer t;
    t.start();
    const ThreadTimes before = depth == 0 ? ThreadTimes::now() : ThreadTimes{};
    ++depth;
    const bool r = QApplication::notify(o, e);
    --depth;
    const double ms = double(t.nsecsElapsed()) * 1e-6;
    if (depth == 0 && ms > 8) {
      const QString who = o->objectName().isEmpty() ? QString(o->metaObject()->className()) : o->objectName();
      const char* what = e->type() == QEvent::Timer ? "timer" : e->type() == QEvent::MetaCall ? "queued call" : e->type() == QEvent::UpdateRequest ? "repaint"
                         : e->type() == QEvent::Resize ? "resize" : e->type() == QEvent::Expose ? "expose" : "event";
      const ThreadTimes after = ThreadTimes::now();
      char onCpu[80];
      const double waited = after.runQueueMs - before.runQueueMs;
      if (std::isfinite(waited)) std::snprintf(onCpu, sizeof onCpu, " (%.1f ms on a core, %.1f waiting for one)", after.cpuMs - before.cpuMs, waited);
      else std::snprintf(onCpu, sizeof onCpu, " (%.1f ms on a core)", after.cpuMs - before.cpuMs);
      slow.emplace_back(ms, who.toStdString() + " " + what + " " + std::to_string(e->type()) + onCpu);
    }
    return r;
  }
  // The k longest since the last call, "12.3 ms framePoll timer; ..."
  std::string longest(std::size_t k) {
    std::sort(slow.begin(), slow.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    std::string s;
    for (std::size_t i = 0; i < std::min(k, slow.size()); ++i) {
      char b[32];
      std::snprintf(b, sizeof b, "%.1f ms ", slow[i].first);
      s += (i ? "; " : "") + std::string(b) + slow[i].second;
    }
    slow.clear();
    return s.empty() ? "none over 8 ms" : s;
  }
};

struct Edit {
  const char* what;
  std::function<void(StudyViewer&, int)> apply;  // the k-th edit
  bool firstUseOnly = false;                     // every edit builds a kernel no run has built
};

} // namespace

int main(int argc, char** argv) {
  motiontf::tuneAllocatorForLargeBlocks();
  CLI::App cli{"Time from a TF edit to the updated frame in the study viewer"};
  int edits = 20;
  std::string study;
  cli.add_option("--edits", edits, "edits per row")->check(CLI::Range(4, 1000));
  bool openOnly = false;
  cli.add_option("--study", study,
                 "a study folder: also time opening it (its flow not cached: this run's own cache folder) to its first frame, to the end of its flow "
                 "in the background, and, opened again with the flow cached, to the first frame composed from the full history");
  cli.add_flag("--open-only", openOnly, "with --study: time the opening only, not the edits");
  CLI11_PARSE(cli, argc, argv);
  QTemporaryDir motionCache;  // with --study: the study's flow is not in the cache when it first opens
  if (!study.empty()) qputenv("MOTIONTF_CACHE_DIR", motionCache.path().toUtf8());
  const bool shortSlices = motiontf::askForShortTimeSlices();  // as the application's window does
  QSurfaceFormat::setDefaultFormat(QVTKOpenGLStereoWidget::defaultFormat());
  TimedApplication app(argc, argv);
  StudyViewer viewer;
  viewer.show();
  auto* view = viewer.findChild<QVTKOpenGLStereoWidget*>("viewport0");
  // Size the window so that the viewport is 512 x 512 device pixels.
  viewer.resize(900, 560);
  pause(200);
  viewer.resize(viewer.width() + (512 - view->width()), viewer.height() + (512 - view->height()));
  pause(200);
  std::printf("viewport %d x %d; the GUI thread's short time slices: %s\n", view->width(), view->height(), shortSlices ? "granted" : "not granted");
  // With --open-only the first viewer stays empty: it sizes the others, and
  // the memory measured is that of the study's own viewer.
  const bool demo = !openOnly || study.empty();
  QSignalSpy loaded(&viewer, &StudyViewer::studyLoaded);
  if (demo) {
    viewer.openStudy("distractors");
    if (!waitFor([&] { return loaded.count() > 0; }, 120000)) return 1;
    viewer.setPreset("fig8c-motion-times-intensity");
    if (!waitFor([&] { return viewer.hasMotion(); }, 300000)) return 1;  // the chain asks for it as the study opens
    viewer.setPhase(4);
  }
  pause(500);
  const int fullW = viewer.renderCamera(0).width;
  StallProbe stalls;
  app.longest(0);  // from here on
  if (!openOnly) {
    QSignalSpy frames(&viewer, &StudyViewer::frameRendered);
    // Each frame shown during the edits: the GUI thread's time to show it, by size.
    std::vector<double> onScreenFull, onScreenReduced;
    auto onScreen = QObject::connect(&viewer, &StudyViewer::frameRendered, [&] {
      (viewer.shownFrame(0).width == fullW ? onScreenFull : onScreenReduced).push_back(viewer.lastOnScreenMs(0));
    });
    const std::vector<std::vector<std::pair<double, double>>> curves = {
        {{0, 0}, {0.15, 0}, {1, 0.5}}, {{0, 0}, {0.2, 0}, {1, 0.6}}, {{0, 0}, {0.1, 0}, {1, 0.4}}, {{0, 0}, {0.25, 0}, {1, 0.55}}};
    const std::vector<const char*> maps = {"viridis", "rainbow", "greyscale", "red-green"};
    int unique = 0;  // expressions no earlier run built (PoCL's kernel cache is on disk): a constant of this run's own
    const std::string stamp = std::to_string(QDateTime::currentMSecsSinceEpoch() % 100000);

    std::printf("\n| edit | design | first frame median ms (a half-size preview unless the last full frame came within the edit budget) | p90 | full frame median ms | p90 | n | its last full frame in the worker + on screen ms (against the edit budget) |\n|---|---|---|---|---|---|---|---|\n");
    struct Design {
      const char* preset;
      std::vector<std::string> opacities;  // already built after their first use
      std::string base;                    // a fresh constant is appended for kernels never built
    };
    const std::vector<Design> designs = {{"fig3a-intensity", {"I*0.9", "I", "I*0.8", "pow(I, 1.2)"}, "I*0.9"},
                                         {"fig8c-motion-times-intensity", {"mu*I*0.9", "mu*I", "mu*I*0.8", "min(mu, I)"}, "mu*I*0.9"}};
    for (const Design& d : designs) {
      const std::vector<Edit> kinds = {
          {"opacity curve", [&](StudyViewer& v, int k) { v.setOpacityCurve(curves[size_t(k) % curves.size()]); }},
          {"colour map", [&](StudyViewer& v, int k) { v.setColourMap(maps[size_t(k) % maps.size()]); }},
          {"opacity expression, kernel built before", [&](StudyViewer& v, int k) { v.setOpacityExpression(QString::fromStdString(d.opacities[size_t(k) % d.opacities.size()])); }},
          {"opacity expression, kernel never built",
           [&](StudyViewer& v, int) { v.setOpacityExpression(QString::fromStdString(d.base + stamp + std::to_string(++unique))); },
           true},
      };
      for (const Edit& e : kinds) {
        viewer.setPreset(d.preset);
        if (!waitFor([&] { return !viewer.isRendering(); }, 30000)) return 1;
        // Warm-up: the expressions the "built before" row cycles through.
        if (!e.firstUseOnly)
          for (int k = 0; k < 4; ++k) {
            e.apply(viewer, k);
            if (!waitFor([&] { return !viewer.isRendering(); }, 30000)) return 1;
          }
        std::vector<double> first, full;
        const int n = e.firstUseOnly ? std::max(4, edits / 4) : edits;
        for (int k = 0; k < n; ++k) {
          const int before = frames.count();
          QElapsedTimer t;
          t.start();
          e.apply(viewer, k);
          const std::string key = viewer.designKey(0);
          if (!waitFor([&] { return frames.count() > before; }, 30000)) return 1;
          first.push_back(double(t.nsecsElapsed()) * 1e-6);
          if (!waitFor([&] { return viewer.shownFrame(0).width == fullW && viewer.shownFrame(0).designKey == key; }, 30000)) return 1;
          full.push_back(double(t.nsecsElapsed()) * 1e-6);
          if (!waitFor([&] { return !viewer.isRendering(); }, 30000)) return 1;
          pause(120);  // a separate edit, not part of a drag (edits under 100 ms apart are previewed at a quarter of the size)
        }
        std::printf("| %s | %s | %.1f | %.1f | %.1f | %.1f | %zu | %.1f |\n", e.what, d.preset, at(first, 0.5), at(first, 0.9), at(full, 0.5), at(full, 0.9), first.size(),
                    viewer.lastFullFrameMs(0));
        std::fflush(stdout);
      }
    }

    // A drag: a curve edit every 16 ms for a second, as the curve editor sends them.
    std::printf("\n| drag (curve edits every 16 ms, 1 s) | design | edits | frames shown | edit to a frame at least as new, median ms | p90 | last edit to its full frame ms | stale frames |\n"
                "|---|---|---|---|---|---|---|---|\n");
    for (const Design& d : designs) {
      viewer.setPreset(d.preset);
      if (!waitFor([&] { return !viewer.isRendering(); }, 30000)) return 1;
      std::vector<std::string> keys;        // the design of each edit, in order
      std::vector<qint64> editAt;           // when each edit was made
      std::vector<std::pair<qint64, StudyViewer::ShownFrame>> shown;
      QElapsedTimer t;
      t.start();
      auto c = QObject::connect(&viewer, &StudyViewer::frameRendered, [&] { shown.push_back({t.nsecsElapsed(), viewer.shownFrame(0)}); });
      for (int k = 0; k < 62; ++k) {
        editAt.push_back(t.nsecsElapsed());
        viewer.setOpacityCurve({{0, 0}, {0.1 + 0.002 * k, 0}, {1, 0.4 + 0.003 * k}});
        keys.push_back(viewer.designKey(0));
        const qint64 next = qint64(k + 1) * 16000000;
        waitFor([&] { return t.nsecsElapsed() >= next; }, 1000);
      }
      const qint64 lastEdit = editAt.back();
      if (!waitFor([&] { return !viewer.isRendering(); }, 30000)) return 1;
      QObject::disconnect(c);
      // Per edit: the first frame that lands after it showing it or a later edit.
      auto editOf = [&](const std::string& key) { return int(std::find(keys.begin(), keys.end(), key) - keys.begin()); };
      std::vector<double> answer;
      for (std::size_t e = 0; e < editAt.size(); ++e)
        for (const auto& [when, f] : shown)
          if (when > editAt[e] && editOf(f.designKey) >= int(e) && editOf(f.designKey) < int(keys.size())) {
            answer.push_back(double(when - editAt[e]) * 1e-6);
            break;
          }
      int stale = 0, latest = -1;
      double lastFull = -1;
      for (const auto& [when, f] : shown) {
        const int e = editOf(f.designKey);
        if (e < latest) ++stale;  // an older design after a newer one
        latest = std::max(latest, e);
        if (e == int(keys.size()) - 1 && f.width == fullW && lastFull < 0) lastFull = double(when - lastEdit) * 1e-6;
      }
      std::printf("| | %s | %zu | %zu | %.1f | %.1f | %.1f | %d |\n", d.preset, keys.size(), shown.size(), at(answer, 0.5), at(answer, 0.9), lastFull, stale);
      std::fflush(stdout);
    }
    QObject::disconnect(onScreen);
    std::printf("\n| frames shown during the edits above | n | on the GUI thread (our image to VTK and its Render()), median ms | p90 | max |\n|---|---|---|---|---|\n");
    std::printf("| full size (%d x %d) | %zu | %.2f | %.2f | %.2f |\n", fullW, viewer.renderCamera(0).height, onScreenFull.size(), at(onScreenFull, 0.5), at(onScreenFull, 0.9),
                at(onScreenFull, 1.0));
    std::printf("| reduced (previews) | %zu | %.2f | %.2f | %.2f |\n", onScreenReduced.size(), at(onScreenReduced, 0.5), at(onScreenReduced, 0.9), at(onScreenReduced, 1.0));
    std::printf("\nGUI thread during all the edits above: longest block %.1f ms, 99th percentile gap %.1f ms between 1 ms timer ticks (%zu ticks); the longest events: %s\n",
                at(stalls.gaps, 1.0), at(stalls.gaps, 0.99), stalls.gaps.size(), app.longest(3).c_str());

    // Playback: once the camera rests the viewer fills the viewport's cycle
    // in the background; played at the default speed for 3 s, each frame
    // shown is composed from the cycle.
    viewer.setPreset("fig8c-motion-times-intensity");
    if (!waitFor([&] { return !viewer.isRendering() && viewer.cycleComplete(0); }, 180000)) return 1;
    std::vector<std::pair<qint64, StudyViewer::ShownFrame>> played;
    QElapsedTimer t;
    t.start();
    auto c = QObject::connect(&viewer, &StudyViewer::frameRendered, [&] { played.push_back({t.nsecsElapsed(), viewer.shownFrame(0)}); });
    viewer.play();
    pause(3000);
    viewer.pause();
    QObject::disconnect(c);
    const int full = int(std::count_if(played.begin(), played.end(), [](const auto& p) { return p.second.history == p.second.fullHistory; }));
    const double fps = played.size() > 1 ? 1e9 * double(played.size() - 1) / double(played.back().first - played.front().first) : 0;
    std::printf("\n| playback, 3 s | design | the viewer's speed (frames/s) | frames shown | composed %d x %d frames shown per second | frames composed from the full history |\n|---|---|---|---|---|---|\n",
                fullW, viewer.renderCamera(0).height);
    std::printf("| | fig8c-motion-times-intensity | %.1f | %zu | %.2f | %d |\n", viewer.framesPerSecond(), played.size(), fps, full);
    std::fflush(stdout);
  }

  if (!study.empty()) {
    // Opening the study, each time in a viewer of its own, the GUI thread
    // watched throughout (kernels in PoCL's cache from earlier runs; with
    // --open-only the OpenCL device first opens as the study loads, as in
    // a fresh application; the study's flow in this run's own, empty,
    // motion cache):
    //   1. the intensity design: to the loaded study and its first frame;
    //      the chain is on, so the flow of the whole cycle starts in the
    //      background as the study opens;
    //   2. on in the same viewer: to the end of that flow;
    //   3. opened again, the flow now cached, `mu*I`, playing: to the first
    //      frame composed from the full history.
    // A new viewer shown (its first paints: what its window costs before
    // any study), then the GUI thread watched afresh.
    struct Shown {
      double longest;
      std::string what;
    };
    auto fresh = [&](StudyViewer& v, const char* preset) {
      stalls.reset();
      app.longest(0);
      v.show();
      v.resize(viewer.size());
      pause(300);
      v.setPreset(preset);
      pause(50);
      const Shown shown{at(stalls.gaps, 1.0), app.longest(2)};
      stalls.reset();
      return shown;
    };
    auto ms = [](const QElapsedTimer& t) { return double(t.nsecsElapsed()) * 1e-6; };
    if (demo) waitFor([&] { return viewer.cycleComplete(0); }, 120000);  // the demo's viewer idle first
    const double residentBefore = residentMb();
    double residentHolding = 0;
    QElapsedTimer t;
    {
      StudyViewer other;
      const Shown shown = fresh(other, "fig3a-intensity");
      QSignalSpy otherLoaded(&other, &StudyViewer::studyLoaded), otherFrames(&other, &StudyViewer::frameRendered);
      t.start();
      other.openStudy(QString::fromStdString(study));
      if (!waitFor([&] { return otherLoaded.count() > 0; }, 120000)) {
        std::printf("\nopen the study: not loaded within 2 minutes\n");
        return 1;
      }
      const double loadedMs = ms(t);
      if (!waitFor([&] { return otherFrames.count() > 0; }, 120000)) return 1;
      const double firstMs = ms(t);
      const double firstStall = at(stalls.gaps, 1.0);
      const std::string firstWhat = app.longest(2);
      stalls.reset();  // the flow's row: from the first frame on
      if (!waitFor([&] { return other.hasMotion(); }, 300000)) {
        std::printf("\nopen the study: its flow did not finish within 5 minutes\n");
        return 1;
      }
      const double motionMs = ms(t);
      pause(1000);  // the cycle's frames on the new motion
      residentHolding = residentMb();
      std::printf("\n| opening the study | ms from the call | GUI thread meanwhile: longest block ms | 99th percentile gap ms | the longest events |\n|---|---|---|---|---|\n");
      std::printf("| a new viewer shown, before the call | | %.1f | | %s |\n", shown.longest, shown.what.c_str());
      std::printf("| `fig3a-intensity`: study loaded | %.0f | | | |\n", loadedMs);
      std::printf("| `fig3a-intensity`: first frame | %.0f | %.1f | | %s |\n", firstMs, firstStall, firstWhat.c_str());
      std::printf("| the flow of the whole cycle (not cached) in the background, to its end (GUI thread: from the first frame on) | %.0f | %.1f | %.1f | %s |\n", motionMs, at(stalls.gaps, 1.0),
                  at(stalls.gaps, 0.99), app.longest(2).c_str());
      std::fflush(stdout);
    }  // that viewer closes: the next one has the cores to itself

    StudyViewer beat;
    const Shown beatShown = fresh(beat, "fig8c-motion-times-intensity");
    QSignalSpy beatLoaded(&beat, &StudyViewer::studyLoaded), beatFrames(&beat, &StudyViewer::frameRendered);
    t.restart();
    beat.openStudy(QString::fromStdString(study));
    if (!waitFor([&] { return beatLoaded.count() > 0; }, 120000)) return 1;
    const double beatLoadedMs = ms(t);
    beat.play();
    if (!waitFor([&] { return beatFrames.count() > 0; }, 120000)) return 1;
    const double beatFirstMs = ms(t);
    if (!waitFor([&] {
          const auto f = beat.shownFrame(0);
          return f.fullHistory > 1 && f.history == f.fullHistory;
        }, 120000)) {
      std::printf("\nopen the study again: no frame composed from the full history within 2 minutes\n");
      return 1;
    }
    const double fullMs = ms(t);
    const int n = beat.shownFrame(0).fullHistory;
    std::printf("| a new viewer shown, before the call | | %.1f | | %s |\n", beatShown.longest, beatShown.what.c_str());
    std::printf("| `mu*I`, flow cached, playing: study loaded | %.0f | | | |\n", beatLoadedMs);
    std::printf("| `mu*I`, flow cached, playing: first frame | %.0f | | | |\n", beatFirstMs);
    std::printf("| `mu*I`, flow cached, playing: first frame composed from the full history (n = %d) | %.0f | %.1f | %.1f | %s |\n", n, fullMs,
                at(stalls.gaps, 1.0), at(stalls.gaps, 0.99), app.longest(2).c_str());
    beat.pause();
    std::printf("\nresident memory: %.0f MB before the study opened (%s), %.0f MB with its viewer holding it and its whole-cycle flow, 1 s after the flow ended\n",
                residentBefore, demo ? "the demo's viewer with its study and motion" : "an empty viewer", residentHolding);
  }
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  std::printf("\npeak resident memory of this process (%s%s): %.0f MB\n", demo ? "the viewer with the demo study and its motion" : "an empty viewer",
              study.empty() ? "" : ", then the study opened twice, one viewer at a time", double(ru.ru_maxrss) / 1024.0);
  return 0;
}
