// Interaction: the time from a TF edit to the updated frame on screen, in
// the real StudyViewer widget, viewport 512 x 512, on the demo's study (the
// distractors phantom). Run under xvfb-run (VTK shows the frame through Mesa).
//   viewer_latency [--edits N]
#include "StudyViewer.h"

#include <QApplication>
#include <QElapsedTimer>
#include <QSignalSpy>
#include <QSurfaceFormat>
#include <QVTKOpenGLNativeWidget.h>
#include <QtTest/QtTest>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <vector>

using motiontf::gui::StudyViewer;

namespace {

bool waitFor(const std::function<bool()>& done, int ms) {
  QElapsedTimer t;
  t.start();
  while (!done()) {
    if (t.elapsed() > ms) return false;
    QCoreApplication::processEvents(QEventLoop::AllEvents, 5);
  }
  return true;
}

} // namespace

int main(int argc, char** argv) {
  int edits = 20;
  for (int i = 1; i < argc; ++i)
    if (!std::strcmp(argv[i], "--edits") && i + 1 < argc) edits = std::atoi(argv[++i]);
  QSurfaceFormat::setDefaultFormat(QVTKOpenGLNativeWidget::defaultFormat());
  QApplication app(argc, argv);
  StudyViewer viewer;
  viewer.show();
  auto* view = viewer.findChild<QVTKOpenGLNativeWidget*>("viewport0");
  // Size the window so that the viewport is 512 x 512 device pixels.
  viewer.resize(900, 560);
  waitFor([] { return false; }, 200);
  viewer.resize(viewer.width() + (512 - view->width()), viewer.height() + (512 - view->height()));
  waitFor([] { return false; }, 200);
  std::printf("viewport %d x %d\n", view->width(), view->height());
  QSignalSpy loaded(&viewer, &StudyViewer::studyLoaded);
  viewer.openStudy("distractors");
  if (!waitFor([&] { return loaded.count() > 0; }, 120000)) return 1;
  viewer.setPreset("fig8c-motion-times-intensity");
  if (!waitFor([&] { return viewer.hasMotion(); }, 300000)) return 1;  // the chain asks for it as the study opens
  viewer.setPhase(4);
  waitFor([] { return false; }, 500);
  std::printf("| edit | design | kernel | median ms | 90th percentile ms | n |\n|---|---|---|---|---|---|\n");
  struct Case {
    const char* what;
    const char* preset;
    std::vector<const char*> opacities;
  };
  const std::vector<Case> cases = {{"opacity expression", "fig3a-intensity", {"I*0.9", "I", "I*0.8", "pow(I, 1.2)"}},
                                   {"opacity expression", "fig8c-motion-times-intensity", {"mu*I*0.9", "mu*I", "mu*I*0.8", "min(mu, I)"}}};
  for (const Case& c : cases) {
    viewer.setPreset(c.preset);
    waitFor([] { return false; }, 300);
    std::vector<double> ms, firstUse;
    QSignalSpy frames(&viewer, &StudyViewer::frameRendered);
    for (int k = 0; k < edits; ++k) {
      const int before = frames.count();
      QElapsedTimer t;
      t.start();
      viewer.setOpacityExpression(c.opacities[size_t(k) % c.opacities.size()]);
      if (!waitFor([&] { return frames.count() > before; }, 30000)) return 1;
      // The first use of an expression builds its kernel (the program cache keeps it).
      (size_t(k) < c.opacities.size() ? firstUse : ms).push_back(double(t.nsecsElapsed()) * 1e-6);
    }
    std::sort(ms.begin(), ms.end());
    std::sort(firstUse.begin(), firstUse.end());
    std::printf("| %s | %s (`%s` ...) | already built | %.1f | %.1f | %zu |\n", c.what, c.preset, c.opacities[0], ms[ms.size() / 2],
                ms[size_t(0.9 * double(ms.size() - 1))], ms.size());
    std::printf("| %s | %s (`%s` ...) | built on first use | %.1f | %.1f | %zu |\n", c.what, c.preset, c.opacities[0], firstUse[firstUse.size() / 2],
                firstUse[size_t(0.9 * double(firstUse.size() - 1))], firstUse.size());
    std::fflush(stdout);
  }
  return 0;
}
