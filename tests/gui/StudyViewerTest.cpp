// The study viewer driven as a person would, embedded in a bare QMainWindow
// the way a host workstation embeds it, under Xvfb: open a study, wait for
// the load, press play and see the phase change, edit the opacity expression
// and see the pixels change, type an invalid one and see the error while the
// image stays, open a folder with no cine and get one clear sentence.
#include "ExportDialog.h"
#include "LoopExport.h"
#include "OpacityCurveEditor.h"
#include "CineSeriesWriter.h"
#include "FramePipeline.h"
#include "HeartModel.h"
#include "PhantomSimulator.h"
#include "SessionFile.h"
#include "EmbeddedResources.h"
#include "Anonymiser.h"
#include "StudyViewer.h"
#include "WindowGrab.h"
#include "SyntheticSeries.h"
#include "QtTestMain.h"
#include "TestData.h"

#include <nlohmann/json.hpp>

#include <QApplication>
#include <QDateTime>
#include <QElapsedTimer>
#include <QLabel>
#include <QMouseEvent>
#include <QLineEdit>
#include <QMainWindow>
#include <QPushButton>
#include <QTimer>
#include <QProgressBar>
#include <QSignalSpy>
#include <QSurfaceFormat>
#include <QTableView>
#include <QVTKOpenGLStereoWidget.h>
#include <vtkGenericOpenGLRenderWindow.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkWindowToImageFilter.h>
#include <QtTest/QtTest>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <cstdio>
#include <iterator>
#include <set>

using motiontf::gui::StudyViewer;

class StudyViewerTest : public QObject {
  Q_OBJECT
  QMainWindow host;
  StudyViewer* viewer = nullptr;

  void screenshot(const QString& name) {
    const QString dir = qEnvironmentVariable("MOTIONTF_SCREENSHOTS");
    if (!dir.isEmpty()) motiontf::gui::grabWindow(host).save(dir + "/" + name + ".png");
  }

private slots:
  void initTestCase() {
    viewer = new StudyViewer;
    host.setCentralWidget(viewer);
    host.resize(1000, 600);
    host.show();
    QVERIFY(QTest::qWaitForWindowExposed(&host));
  }

  void opensAStudyInTheBackground() {
    QSignalSpy loaded(viewer, &StudyViewer::studyLoaded);
    viewer->openStudy("clean");  // the built-in phantom scene
    QVERIFY(viewer->isBusy());
    QTRY_VERIFY_WITH_TIMEOUT(loaded.count() == 1, 60000 * motiontf::test::kSlowdown);
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->currentFrame().isNull(), 30000 * motiontf::test::kSlowdown);
    QCOMPARE(viewer->phaseCount(), 25);
    // The volume is on screen: the viewport's own pixels (not our buffer) are lit.
    QTest::qWait(300);
    auto* view = viewer->findChild<QVTKOpenGLStereoWidget*>();
    QVERIFY(view);
    const QImage shown = view->grabFramebuffer(), ours = viewer->currentFrame();
    QCOMPARE(shown.size(), ours.size());
    int lit = 0, litShown = 0;
    for (int y = 0; y < ours.height(); ++y)
      for (int x = 0; x < ours.width(); ++x)
        if (qGray(ours.pixel(x, y)) > 20) ++lit, litShown += qGray(shown.pixel(x, y)) > 10;
    QVERIFY2(lit > 500, qPrintable(QString("our frame has only %1 lit pixels").arg(lit)));
    QVERIFY2(litShown > 0.9 * lit, qPrintable(QString("%1 of %2 lit pixels reach the screen").arg(litShown).arg(lit)));
    // A frame of the viewport's size reaches it texel on pixel: unresampled,
    // unshifted, with its own colours, wherever no annotation lies over it.
    int exact = 0;
    for (int y = 0; y < ours.height(); ++y)
      for (int x = 0; x < ours.width(); ++x)
        if (qGray(ours.pixel(x, y)) > 20) exact += (shown.pixel(x, y) & 0xffffff) == (ours.pixel(x, y) & 0xffffff);
    qInfo("%d of %d lit pixels on screen exactly as in the frame", exact, lit);
    QVERIFY2(exact > 0.9 * lit, qPrintable(QString("only %1 of %2 lit pixels reach the screen unchanged").arg(exact).arg(lit)));
    // And what is lit is the heart: the phantom's own labels of this phase,
    // projected with the viewer's camera, land on lit pixels, and pixels
    // away from every projected tissue voxel stay dark.
    const auto truth = motiontf::phantom::simulatePhantom(motiontf::phantom::loadScene("clean"));
    const auto cam = viewer->renderCamera(0);
    QCOMPARE(cam.width, ours.width());
    const auto& g = truth.image.geometry();
    const std::uint8_t* lab = truth.labelsOf(std::size_t(viewer->phase()));
    std::array<double, 16> pv{};
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c)
        for (int k = 0; k < 4; ++k) pv[size_t(4 * r + c)] += cam.projection[size_t(4 * r + k)] * cam.view[size_t(4 * k + c)];
    std::vector<std::uint8_t> tissue(size_t(ours.width() * ours.height()), 0);
    int onLit = 0, projected = 0;
    for (std::size_t z = 0; z < g.size[2]; ++z)
      for (std::size_t y = 0; y < g.size[1]; ++y)
        for (std::size_t x = 0; x < g.size[0]; ++x) {
          const auto l = lab[(z * g.size[1] + y) * g.size[0] + x];
          if (l != motiontf::phantom::Myocardium && l != motiontf::phantom::BloodPool) continue;
          const double idx[3] = {double(x) * g.spacingMm[0], double(y) * g.spacingMm[1], double(z) * g.spacingMm[2]};
          double w[4] = {0, 0, 0, 1};
          for (int a = 0; a < 3; ++a) w[a] = g.originMm[size_t(a)] + g.direction[size_t(3 * a)] * idx[0] + g.direction[size_t(3 * a + 1)] * idx[1] + g.direction[size_t(3 * a + 2)] * idx[2];
          double clip[4] = {0, 0, 0, 0};
          for (int r = 0; r < 4; ++r)
            for (int k = 0; k < 4; ++k) clip[r] += pv[size_t(4 * r + k)] * w[k];
          if (!(clip[3] > 0)) continue;
          const int px = int((clip[0] / clip[3] + 1) / 2 * cam.width), py = int((1 - clip[1] / clip[3]) / 2 * cam.height);
          if (px < 0 || py < 0 || px >= cam.width || py >= cam.height) continue;
          ++projected;
          tissue[size_t(py * cam.width + px)] = 1;
          onLit += qGray(ours.pixel(px, py)) > 20;
        }
    QVERIFY2(projected > 1000, qPrintable(QString("only %1 heart voxels project into the view").arg(projected)));
    QVERIFY2(onLit > 0.9 * projected, qPrintable(QString("%1 of %2 projected heart voxels land on lit pixels").arg(onLit).arg(projected)));
    int far = 0, farLit = 0;
    const int r = 6;  // the soft edge of the phantom's tissue, beyond its labels
    for (int y = 0; y < ours.height(); ++y)
      for (int x = 0; x < ours.width(); ++x) {
        bool near = false;
        for (int dy = -r; dy <= r && !near; ++dy)
          for (int dx = -r; dx <= r && !near; ++dx) {
            const int qx = x + dx, qy = y + dy;
            near = qx >= 0 && qy >= 0 && qx < ours.width() && qy < ours.height() && tissue[size_t(qy * ours.width() + qx)];
          }
        if (near) continue;
        ++far;
        farLit += qGray(ours.pixel(x, y)) > 20;
      }
    qInfo("heart: %d of %d projected voxels on lit pixels; away from it %d of %d pixels lit", onLit, projected, farLit, far);
    QVERIFY2(farLit < 0.01 * far, qPrintable(QString("%1 of %2 pixels away from the heart are lit").arg(farLit).arg(far)));
    screenshot("viewer-phantom-intensity");
  }

  void playAdvancesThePhase() {
    auto* play = viewer->findChild<QPushButton*>("play");
    QVERIFY(play);
    const int before = viewer->phase();
    QTest::mouseClick(play, Qt::LeftButton);
    QVERIFY(viewer->isPlaying());
    QTRY_VERIFY_WITH_TIMEOUT(viewer->phase() != before, 10000 * motiontf::test::kSlowdown);
    QTest::mouseClick(play, Qt::LeftButton);
    QVERIFY(!viewer->isPlaying());
  }

  void editingTheOpacityChangesThePixels() {
    auto* edit = viewer->findChild<QLineEdit*>("opacityExpression");
    QVERIFY(edit);
    QTRY_VERIFY(!viewer->currentFrame().isNull());
    QTest::qWait(200);
    const QImage before = viewer->currentFrame();
    edit->setFocus();
    QTest::keyClicks(edit, " * 0.3");
    QCOMPARE(edit->text(), QString("I * 0.3"));
    QTRY_VERIFY_WITH_TIMEOUT(viewer->currentFrame() != before, 10000 * motiontf::test::kSlowdown);
    QVERIFY(viewer->designError().isEmpty());
    // The last edit's frame, at full size, once the edits have settled: what
    // "I * 0.3" gives when set at once, not the black of the "I * 0" typed on
    // the way, nor an earlier frame.
    auto settled = [&] {
      QTest::qWait(200);
      [&] { QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering() && viewer->currentFrame().size() == before.size(), 10000 * motiontf::test::kSlowdown); }();
      return viewer->currentFrame();
    };
    const QImage typed = settled();
    int lit = 0;
    for (int y = 0; y < typed.height(); ++y)
      for (int x = 0; x < typed.width(); ++x) lit += qGray(typed.pixel(x, y)) > 40;
    QVERIFY2(lit > 500, qPrintable(QString("the frame of I * 0.3 lights only %1 pixels").arg(lit)));
    QCOMPARE(viewer->setOpacityExpression("I"), QString());
    QVERIFY(settled() != typed);
    QCOMPARE(viewer->setOpacityExpression("I * 0.3"), QString());
    // The same picture, to the rounding of 8 bits: the first may come from
    // the interpreted caster and the second from the design's own kernel
    // (built meanwhile), which agree to 80 dB and more.
    const QImage again = settled();
    QCOMPARE(again.size(), typed.size());
    int worst = 0;
    for (int y = 0; y < typed.height(); ++y)
      for (int x = 0; x < typed.width(); ++x) {
        const QRgb p = typed.pixel(x, y), q = again.pixel(x, y);
        worst = std::max({worst, std::abs(qRed(p) - qRed(q)), std::abs(qGreen(p) - qGreen(q)), std::abs(qBlue(p) - qBlue(q))});
      }
    QVERIFY2(worst <= 1, qPrintable(QString("the typed edit's last frame is not the frame of I * 0.3 (a pixel differs by %1)").arg(worst)));
    QCOMPARE(edit->text(), QString("I * 0.3"));
  }

  void anEditShowsAHalfSizePreviewThenTheFullFrameAndNeverAStaleOne() {
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering(), 10000 * motiontf::test::kSlowdown);
    const int fullW = viewer->renderCamera(0).width;
    const double budget = viewer->editBudgetMs();
    viewer->setEditBudgetMs(0);  // the drag's first edit previews too, however fast this machine's full frames
    std::vector<StudyViewer::ShownFrame> frames;
    auto c = connect(viewer, &StudyViewer::frameRendered, viewer, [&] { frames.push_back(viewer->shownFrame(0)); });
    // A drag: curve edits faster than frames land. Each edit's curve has a
    // distinct middle point; its position in the drag is its order.
    std::vector<std::vector<std::pair<double, double>>> curves;
    for (int k = 0; k < 6; ++k) curves.push_back({{0, 0}, {0.2 + 0.02 * k, 0}, {1, 0.5 + 0.05 * k}});
    for (const auto& cv : curves) {
      viewer->setOpacityCurve(cv);
      QTest::qWait(15);
    }
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering(), 20000 * motiontf::test::kSlowdown);
    disconnect(c);
    QVERIFY(frames.size() >= 2);
    std::uint64_t lastSerial = 0;
    std::vector<std::string> keys;
    for (const auto& f : frames) {
      QVERIFY2(f.serial > lastSerial, "frames land in the order they were asked for");
      lastSerial = f.serial;
      if (keys.empty() || keys.back() != f.designKey) {
        QVERIFY2(std::find(keys.begin(), keys.end(), f.designKey) == keys.end(), "a design shown again after a newer one: a stale frame");
        keys.push_back(f.designKey);
      }
    }
    // The first answer to an edit is a preview: half the size, or a quarter
    // when the next edit came within 100 ms before it was cast (a slow run).
    QVERIFY2(frames.front().width == fullW / 2 || frames.front().width == fullW / 4, "the first frame after an edit is a preview");
    QCOMPARE(frames.back().width, fullW);       // and the last is the full frame of the last edit
    QVERIFY(viewer->opacityCurve() == curves.back());
    QCOMPARE(frames.back().designKey, viewer->designKey(0));
    QVERIFY2(keys.size() <= curves.size(), "at most one design per edit");
    viewer->setEditBudgetMs(budget);
  }

  void aSingleEditGoesStraightToTheFullFrameWhenThatIsFastEnough() {
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering(), 10000 * motiontf::test::kSlowdown);
    const int fullW = viewer->renderCamera(0).width;
    QVERIFY2(std::isfinite(viewer->lastFullFrameMs(0)) && viewer->lastFullFrameMs(0) > 0, "the last full frame's time was measured");
    const double budget = viewer->editBudgetMs();
    const auto before = viewer->opacityCurve();
    auto editOnce = [&](double budgetMs, double middle) {
      viewer->setEditBudgetMs(budgetMs);
      QTest::qWait(150);  // longer than a drag's pause: a single edit
      std::vector<StudyViewer::ShownFrame> frames;
      auto c = connect(viewer, &StudyViewer::frameRendered, viewer, [&] { frames.push_back(viewer->shownFrame(0)); });
      viewer->setOpacityCurve({{0, 0}, {middle, 0}, {1, 0.6}});
      [&] { QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering(), 20000 * motiontf::test::kSlowdown); }();
      disconnect(c);
      return frames;
    };
    // Any full frame within the budget: no preview, the one frame is the full one.
    const auto direct = editOnce(1e9, 0.21);
    QCOMPARE(direct.size(), std::size_t(1));
    QCOMPARE(direct.front().width, fullW);
    // No full frame within it: the half-size preview first, then the full frame.
    const auto previewed = editOnce(0, 0.23);
    QVERIFY(previewed.size() >= 2);
    QCOMPARE(previewed.front().width, fullW / 2);
    QCOMPARE(previewed.back().width, fullW);
    QCOMPARE(previewed.back().designKey, viewer->designKey(0));
    viewer->setEditBudgetMs(budget);
    viewer->setOpacityCurve(before);
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering(), 20000 * motiontf::test::kSlowdown);
  }

  void anInvalidExpressionShowsTheErrorAndTheImageStays() {
    auto* edit = viewer->findChild<QLineEdit*>("opacityExpression");
    auto* error = viewer->findChild<QLabel*>("designError");
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering(), 10000 * motiontf::test::kSlowdown);  // the last valid design's frame has landed
    const QImage before = viewer->currentFrame();
    QTest::keyClicks(edit, " / mu");  // "I * 0.3 / mu": a divisor that can be 0
    QVERIFY(error->text().contains("division by a value that can be 0"));
    QVERIFY(error->text().contains("character"));
    // (The first key, a space, left a valid "I * 0.3 " that renders the same picture.)
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering(), 10000 * motiontf::test::kSlowdown);
    QCOMPARE(viewer->currentFrame(), before);
    QTest::keyClicks(edit, "foo");  // still invalid: unknown name
    QVERIFY(error->text().contains("unknown name 'mufoo'"));
    QCOMPARE(viewer->currentFrame(), before);
  }

  void twoByTwoComparesDesignsAndCamerasFollow() {
    viewer->setViewportCount(4);
    QCOMPARE(viewer->viewportCount(), 4);
    const char* presets[4] = {"fig3a-intensity", "fig3b-intensity-gradient", "fig3c-motion", "fig8c-motion-times-intensity"};
    for (int i = 0; i < 4; ++i) QVERIFY(viewer->setViewportPreset(i, presets[i]));
    QTRY_VERIFY_WITH_TIMEOUT(viewer->hasMotion(), 120000 * motiontf::test::kSlowdown);  // mu (and the chain) need the flow: computed in the background
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->currentFrame(3).isNull(), 30000 * motiontf::test::kSlowdown);
    QTest::qWait(300);
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering(), 20000 * motiontf::test::kSlowdown);
    QImage before[4];
    for (int i = 0; i < 4; ++i) {
      before[i] = viewer->currentFrame(i);
      QVERIFY(!before[i].isNull());
    }
    QVERIFY(before[0] != before[3]);  // different designs, different pictures
    screenshot("viewer-phantom-2x2");
    viewer->rotateViewport(1, 40);
    QTRY_VERIFY_WITH_TIMEOUT(viewer->currentFrame(0) != before[0], 10000 * motiontf::test::kSlowdown);
    // While the camera moves the frame is rendered at half resolution, then refined.
    QTRY_COMPARE_WITH_TIMEOUT(viewer->currentFrame(0).size(), before[0].size(), 10000 * motiontf::test::kSlowdown);
    for (int i = 0; i < 4; ++i) {
      const auto a = viewer->cameraPosition(1), b = viewer->cameraPosition(i);
      for (int k = 0; k < 3; ++k) QVERIFY(std::abs(a[size_t(k)] - b[size_t(k)]) < 1e-6);  // linked: all follow
    }
    QTRY_VERIFY_WITH_TIMEOUT(viewer->currentFrame(2) != before[2], 10000 * motiontf::test::kSlowdown);
    viewer->setCamerasLinked(false);
    const auto still = viewer->cameraPosition(0);
    viewer->rotateViewport(3, 30);
    const auto now = viewer->cameraPosition(0);
    for (int k = 0; k < 3; ++k) QVERIFY(std::abs(still[size_t(k)] - now[size_t(k)]) < 1e-9);  // unlinked: the others stay
    viewer->setCamerasLinked(true);
    screenshot("viewer-phantom-2x2-rotated");
  }

  void standardDvrShowsVtksOwnVolumeRendering() {
    viewer->setViewportCount(1);
    QVERIFY(viewer->setViewportPreset(0, "fig10-standard-dvr"));
    QTest::qWait(500);
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering(), 10000 * motiontf::test::kSlowdown);
    auto* view = viewer->findChild<QVTKOpenGLStereoWidget*>("viewport0");
    const QImage ours = view->grabFramebuffer();
    const QImage ownFrame = viewer->currentFrame(0);  // our caster's picture of the same design and camera, no overlays
    QVERIFY(!ownFrame.isNull());
    viewer->setStandardDvr(0, true);
    struct Back {  // the later tests need our frames again, also when this one fails
      StudyViewer* v;
      ~Back() { v->setStandardDvr(0, false); }
    } back{viewer};
    // The viewport's window draws in its own paint: wait for VTK's picture.
    QImage vtk;
    QTRY_VERIFY_WITH_TIMEOUT((vtk = view->grabFramebuffer()) != ours, 10000 * motiontf::test::kSlowdown);
    // The overlays (outline, colour bar, cube, text) light samples of their
    // own: VTK's volume is counted only where our frame shows the volume.
    int volume = 0, lit = 0;
    for (int y = 0; y < vtk.height(); y += 2)
      for (int x = 0; x < vtk.width(); x += 2) {
        if (qGray(ownFrame.pixel(x * ownFrame.width() / vtk.width(), y * ownFrame.height() / vtk.height())) <= 40) continue;
        ++volume;
        lit += qGray(vtk.pixel(x, y)) > 40;
      }
    QVERIFY2(volume > 300, qPrintable(QString("our frame lit only %1 samples").arg(volume)));
    std::printf("standard DVR: VTK lit %d of the %d samples where our frame shows the volume\n", lit, volume);
    QVERIFY2(lit > volume / 2, qPrintable(QString("VTK's rendering lit %1 of the %2 samples where ours shows the volume").arg(lit).arg(volume)));
    screenshot("viewer-phantom-standard-dvr");
    viewer->setStandardDvr(0, false);
    QVERIFY(!viewer->standardDvr(0));
  }

  void curveEditorColourMapUndoAndDesignFiles() {
    viewer->setViewportCount(1);
    viewer->setActiveViewport(0);
    QVERIFY(viewer->setViewportPreset(0, "fig3a-intensity"));
    QTest::qWait(300);
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering(), 10000 * motiontf::test::kSlowdown);
    const QImage start = viewer->currentFrame(0);
    auto* curve = viewer->findChild<motiontf::gui::OpacityCurveEditor*>("opacityCurve");
    QVERIFY(curve && curve->isVisible());
    const size_t n = curve->curve().size();
    // Click adds a point at (0.6, 0.9): the ramp gets a bump, more opacity, other pixels.
    QTest::mouseClick(curve, Qt::LeftButton, {}, curve->toWidget(0.6, 0.9).toPoint());
    QCOMPARE(curve->curve().size(), n + 1);
    QCOMPARE(viewer->opacityCurve().size(), n + 1);
    QTRY_VERIFY_WITH_TIMEOUT(viewer->currentFrame(0) != start, 10000 * motiontf::test::kSlowdown);
    // Drag it down, then delete it with a right click.
    const QPoint at = curve->toWidget(0.6, 0.9).toPoint(), to = curve->toWidget(0.6, 0.2).toPoint();
    QTest::mousePress(curve, Qt::LeftButton, {}, at);
    QMouseEvent move(QEvent::MouseMove, to, Qt::LeftButton, Qt::LeftButton, Qt::NoModifier);
    QApplication::sendEvent(curve, &move);
    QTest::mouseRelease(curve, Qt::LeftButton, {}, to);
    bool found = false;
    for (const auto& p : viewer->opacityCurve()) found = found || (std::abs(p.first - 0.6) < 0.02 && std::abs(p.second - 0.2) < 0.03);
    QVERIFY(found);
    // A drag is one undo step however many moves it makes.
    auto pointAt = [&](double a) {
      for (const auto& p : viewer->opacityCurve())
        if (std::abs(p.first - 0.6) < 0.02 && std::abs(p.second - a) < 0.03) return true;
      return false;
    };
    QTest::mousePress(curve, Qt::LeftButton, {}, to);
    for (int k = 1; k <= 8; ++k) {
      QMouseEvent step(QEvent::MouseMove, curve->toWidget(0.6, 0.2 + 0.05 * k), Qt::LeftButton, Qt::LeftButton, Qt::NoModifier);
      QApplication::sendEvent(curve, &step);
    }
    QTest::mouseRelease(curve, Qt::LeftButton, {}, curve->toWidget(0.6, 0.6).toPoint());
    QVERIFY(pointAt(0.6));
    viewer->undo();
    QVERIFY2(pointAt(0.2), "one undo did not take back the whole drag");
    viewer->redo();
    QVERIFY(pointAt(0.6));
    viewer->undo();
    QVERIFY(pointAt(0.2));
    QTest::mouseClick(curve, Qt::RightButton, {}, curve->toWidget(0.6, 0.2).toPoint());
    QCOMPARE(viewer->opacityCurve().size(), n);
    // A word typed into the opacity field is one undo step, not one per key.
    auto* opacityField = viewer->findChild<QLineEdit*>("opacityExpression");
    QVERIFY(opacityField);
    const QString typedBefore = opacityField->text();
    opacityField->setFocus();
    opacityField->end(false);
    QTest::keyClicks(opacityField, " * 0.9");
    QCOMPARE(opacityField->text(), typedBefore + " * 0.9");
    QVERIFY(viewer->designKey(0).find("* 0.9") != std::string::npos);
    viewer->undo();
    QCOMPARE(opacityField->text(), typedBefore);  // the editor shows the design undone to
    // A colour map changes the pixels; undo walks back to the very first image.
    QVERIFY(viewer->setColourMap("viridis"));
    QTRY_VERIFY_WITH_TIMEOUT(viewer->currentFrame(0) != start, 10000 * motiontf::test::kSlowdown);
    while (viewer->canUndo() && viewer->designName() != "fig3a-intensity") viewer->undo();
    QTest::qWait(300);
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering(), 10000 * motiontf::test::kSlowdown);
    QTRY_VERIFY_WITH_TIMEOUT(viewer->currentFrame(0) == start, 10000 * motiontf::test::kSlowdown);
    QVERIFY(viewer->canRedo());
    viewer->redo();
    QVERIFY(viewer->opacityCurve().size() == n + 1);
    // Save and load a design file; a broken one is refused in one sentence.
    motiontf::test::ScratchDir dir;
    const QString file = QString::fromStdString((dir.path / "mine.json").string());
    QVERIFY(viewer->saveDesign(file).isEmpty());
    QVERIFY(viewer->setViewportPreset(0, "fig10-standard-dvr"));
    QVERIFY(viewer->loadDesign(file).isEmpty());
    QCOMPARE(viewer->opacityCurve().size(), n + 1);
    std::ofstream(dir.path / "bad.json") << R"({"version":1,"opacity":"I / gI"})";
    const QString bad = viewer->loadDesign(QString::fromStdString((dir.path / "bad.json").string()));
    QVERIFY2(bad.contains("division by a value that can be 0"), qPrintable(bad));
    screenshot("viewer-curve-editor");
  }

  void theHistogramFollowsTheOpacityExpression() {
    QVERIFY(viewer->setViewportPreset(0, "fig3a-intensity"));
    auto* curve = viewer->findChild<motiontf::gui::OpacityCurveEditor*>("opacityCurve");
    QVERIFY(curve);
    // The histogram under the curve (computed off the GUI thread) counts every
    // third voxel of the phase, by the opacity expression's value.
    const double voxels = double(viewer->studyInputs()->grid().count());
    auto histogramTotal = [&] {
      double t = 0;
      for (double b : curve->histogram()) t += b;
      return t;
    };
    auto upperHalf = [&] {
      double t = 0;
      for (std::size_t b = 32; b < curve->histogram().size(); ++b) t += curve->histogram()[b];
      return t;
    };
    // I reaches past 0.5 on this phantom; min(I, 0.4) never does.
    QTRY_VERIFY_WITH_TIMEOUT(upperHalf() > 0 && std::abs(histogramTotal() - std::ceil(voxels / 3)) < 1, 10000 * motiontf::test::kSlowdown);
    viewer->setOpacityExpression("min(I, 0.4)");
    QTRY_VERIFY_WITH_TIMEOUT(upperHalf() == 0 && std::abs(histogramTotal() - std::ceil(voxels / 3)) < 1, 10000 * motiontf::test::kSlowdown);
    viewer->setOpacityExpression("I");
    QTRY_VERIFY_WITH_TIMEOUT(upperHalf() > 0, 10000 * motiontf::test::kSlowdown);
    QTRY_VERIFY_WITH_TIMEOUT(!viewer->isRendering(), 10000 * motiontf::test::kSlowdown);
  }

  void standardViewsAndSessions() {
    viewer->setViewportCount(2);
    viewer->setCamerasLinked(true);
    viewer->setActiveViewport(0);
    viewer->setStandardView(StudyViewer::View::ShortAxis);  // the phantom's slices are axial: normal = +z
    auto d0 = viewer->viewDirection(0), d1 = viewer->viewDirection(1);
    QVERIFY(std::abs(d0[2]) > 0.999);
    QVERIFY(std::abs(d1[2]) > 0.999);  // linked
    viewer->setStandardView(StudyViewer::View::LongAxis);
    QVERIFY(std::abs(viewer->viewDirection(0)[0]) > 0.999);
    // A session restores study, layout, designs, cameras and phase.
    QVERIFY(viewer->setViewportPreset(0, "fig3a-intensity"));
    QVERIFY(viewer->setViewportPreset(1, "fig8c-motion-times-intensity"));
    viewer->rotateViewport(0, 25);
    viewer->setPhase(3);
    const auto pos = viewer->cameraPosition(1);
    motiontf::test::ScratchDir dir;
    const QString file = QString::fromStdString((dir.path / "session.json").string());
    QVERIFY(viewer->saveSession(file).isEmpty());
    viewer->setViewportCount(1);
    QVERIFY(viewer->setViewportPreset(0, "fig10-standard-dvr"));
    viewer->setPhase(0);
    viewer->setStandardView(StudyViewer::View::Reset);
    QSignalSpy loaded(viewer, &StudyViewer::studyLoaded);
    QVERIFY(viewer->restoreSession(file).isEmpty());
    QTRY_VERIFY_WITH_TIMEOUT(loaded.count() == 1, 60000 * motiontf::test::kSlowdown);
    QCOMPARE(viewer->viewportCount(), 2);
    QCOMPARE(viewer->viewportDesignName(0), QString("fig3a-intensity"));
    QCOMPARE(viewer->viewportDesignName(1), QString("fig8c-motion-times-intensity"));
    QCOMPARE(viewer->phase(), 3);
    const auto back = viewer->cameraPosition(1);
    for (int k = 0; k < 3; ++k) QVERIFY(std::abs(back[size_t(k)] - pos[size_t(k)]) < 1e-6);
    // Phases unlinked: stepping moves only the active viewport.
    viewer->setPhasesLinked(false);
    viewer->setActiveViewport(1);
    for (int k = 0; k < 3; ++k) QTest::keyClick(viewer, Qt::Key_Right);
    QCOMPARE(viewer->viewportPhase(0), 3);
    QCOMPARE(viewer->viewportPhase(1), 6);
    QTRY_VERIFY_WITH_TIMEOUT(viewer->currentFrame(1).isNull() == false, 10000 * motiontf::test::kSlowdown);
    viewer->setPhasesLinked(true);
    QCOMPARE(viewer->viewportPhase(1), 3);
    std::ofstream(dir.path / "broken.json") << R"({"version":1,"study":"clean","views":[{"design":{"version":1,"opacity":"I / mu"}}]})";
    const QString bad = viewer->restoreSession(QString::fromStdString((dir.path / "broken.json").string()));
    QVERIFY2(bad.contains("division by a value that can be 0"), qPrintable(bad));
    QCOMPARE(viewer->viewportCount(), 2);  // refused before anything changed
    // Every other field is checked up front too: each of these is refused in
    // one sentence naming the field, with no load started and nothing changed.
    using nlohmann::json;
    auto camera = [](json position, json focal, json up, double angle) {
      return json{{"position", position}, {"focalPoint", focal}, {"viewUp", up}, {"viewAngle", angle}};
    };
    const json good = camera({0, 0, 500}, {0, 0, 0}, {0, 1, 0}, 30);
    auto view = [](const json& cam, int offset = 0) { return json{{"design", {{"version", 1}, {"opacity", "I"}}}, {"phaseOffset", offset}, {"camera", cam}}; };
    auto session = [](int viewports, int phase, json views) {
      return json{{"version", 1}, {"study", "clean"}, {"viewports", viewports}, {"phase", phase}, {"views", views}}.dump();
    };
    std::vector<std::pair<std::string, std::string>> broken = {
        {session(3, 0, json::array({view(good), view(good), view(good)})), "viewports must be 1, 2 or 4"},
        {session(2, 0, json::array({view(good)})), "one entry per viewport"},
        {session(1, 0, json::array({view(camera({1, 2, 3}, {1, 2, 3}, {0, 1, 0}, 30))})), "the focal point is the position"},
        {session(1, 0, json::array({view(camera({0, 0, 500}, {0, 0, 0}, {0, 0, 2}, 30))})), "viewUp lies along the view direction"},
        {session(1, 0, json::array({view(camera({0, 0, 500}, {0, 0, 0}, {0, 1, 0}, 0))})), "viewAngle must be in (0, 180)"},
        {session(1, -1, json::array({view(good)})), "phase must be 0.."},
        {session(1, 0, json::array({view(good, -2)})), "phaseOffset must be 0.."},
    };
    // Fields of the wrong kind name the field, not the JSON library's type codes.
    auto edited = [&](const std::function<void(json&)>& edit) {
      json j = json::parse(session(1, 0, json::array({view(good)})));
      edit(j);
      return j.dump();
    };
    broken.insert(broken.end(), {
        {edited([](json& j) { j["camerasLinked"] = "yes"; }), "camerasLinked must be true or false"},
        {edited([](json& j) { j["views"][0]["standardDvr"] = 1; }), "views[0].standardDvr must be true or false"},
        {edited([](json& j) { j["study"] = ""; }), "study must name the study's folder or scene"},
        {edited([](json& j) { j["views"][0]["camera"]["position"] = {1, 2}; }), "views[0].camera.position must be three numbers"},
        {edited([](json& j) { j["views"][0].erase("camera"); }), "views[0].camera is missing"},
        {session(1, 0, json::array({view(good)})).substr(0, 40), "not valid JSON"},
    });
    const QString labelBefore = viewer->studyLabel();
    for (const auto& [json, expected] : broken) {
      std::ofstream(dir.path / "broken.json") << json;
      const QString why = viewer->restoreSession(QString::fromStdString((dir.path / "broken.json").string()));
      QVERIFY2(why.contains(QString::fromStdString(expected)), qPrintable(why + " (expected: " + QString::fromStdString(expected) + ")"));
      QVERIFY2(why.startsWith(QString::fromStdString((dir.path / "broken.json").string())), qPrintable(why));  // names the file
      QVERIFY(!viewer->isBusy());
      QCOMPARE(viewer->viewportCount(), 2);
      QCOMPARE(viewer->studyLabel(), labelBefore);
    }
  }

  void phaseLinksAndOffsetsRoundTripThroughASession() {
    QCOMPARE(viewer->viewportCount(), 2);
    viewer->setPhasesLinked(false);
    viewer->setActiveViewport(1);
    for (int k = 0; k < 2; ++k) QTest::keyClick(viewer, Qt::Key_Right);
    const int p0 = viewer->viewportPhase(0), p1 = viewer->viewportPhase(1);
    QVERIFY(p1 != p0);
    motiontf::test::ScratchDir dir;
    const QString file = QString::fromStdString((dir.path / "offsets.json").string());
    QVERIFY(viewer->saveSession(file).isEmpty());
    viewer->setPhasesLinked(true);
    QCOMPARE(viewer->viewportPhase(1), p0);
    QSignalSpy loaded(viewer, &StudyViewer::studyLoaded);
    QVERIFY(viewer->restoreSession(file).isEmpty());
    QTRY_VERIFY_WITH_TIMEOUT(loaded.count() == 1, 60000 * motiontf::test::kSlowdown);
    QCOMPARE(viewer->viewportPhase(0), p0);
    QCOMPARE(viewer->viewportPhase(1), p1);  // unlinked, with the offset it had
    viewer->setPhasesLinked(true);
  }

  void aSessionWhoseStudyFailsToLoadIsNotAppliedToTheNextStudy() {
    QCOMPARE(viewer->viewportCount(), 2);
    motiontf::test::ScratchDir dir;
    const auto file = dir.path / "elsewhere.json";
    const nlohmann::json view = {{"design", {{"version", 1}, {"opacity", "I"}}},
                                 {"camera", {{"position", {0, 0, 1}}, {"focalPoint", {0, 0, 0}}, {"viewUp", {0, 1, 0}}, {"viewAngle", 30}}}};
    const std::string json =
        nlohmann::json{{"version", 1}, {"study", (dir.path / "no-such-study").string()}, {"viewports", 4}, {"phase", 7}, {"views", nlohmann::json::array({view, view, view, view})}}.dump();
    std::ofstream(file) << json;
    QSignalSpy failed(viewer, &StudyViewer::loadFailed);
    QVERIFY(viewer->restoreSession(QString::fromStdString(file.string())).isEmpty());
    QTRY_VERIFY_WITH_TIMEOUT(failed.count() == 1, 30000 * motiontf::test::kSlowdown);
    QSignalSpy loaded(viewer, &StudyViewer::studyLoaded);
    viewer->openStudy("clean");
    QTRY_VERIFY_WITH_TIMEOUT(loaded.count() == 1, 60000 * motiontf::test::kSlowdown);
    QCOMPARE(viewer->viewportCount(), 2);  // the failed session's layout and phase stay out
    QCOMPARE(viewer->phase(), 0);
    // A session restored, and another study opened before the session's had
    // loaded: the session is not applied to that one.
    const std::string later = nlohmann::json{{"version", 1}, {"study", "hard"}, {"viewports", 4}, {"phase", 7}, {"views", nlohmann::json::array({view, view, view, view})}}.dump();
    std::ofstream(dir.path / "later.json") << later;
    QSignalSpy loadedNext(viewer, &StudyViewer::studyLoaded);
    QVERIFY(viewer->restoreSession(QString::fromStdString((dir.path / "later.json").string())).isEmpty());
    viewer->openStudy("clean");
    QTRY_VERIFY_WITH_TIMEOUT(loadedNext.count() == 1, 60000 * motiontf::test::kSlowdown);
    QTest::qWait(200);
    QCOMPARE(loadedNext.count(), 1);
    QCOMPARE(viewer->viewportCount(), 2);
    QCOMPARE(viewer->phase(), 0);
    // A scene too large to simulate at once: Cancel stops it within a moment,
    // and the status says so.
    auto big = nlohmann::json::parse(motiontf::resources::find("scenes/clean.json").value());
    big["grid"]["size"] = {256, 256, 24};
    big["grid"]["phases"] = 30;
    std::ofstream(dir.path / "big.json") << big.dump();
    QSignalSpy cancelled(viewer, &StudyViewer::loadCancelled), loadedBig(viewer, &StudyViewer::studyLoaded);
    viewer->openStudy(QString::fromStdString((dir.path / "big.json").string()));
    QTest::qWait(300);
    QVERIFY(viewer->isBusy());
    QElapsedTimer sinceCancel;
    sinceCancel.start();
    viewer->cancelWork();
    QTRY_VERIFY_WITH_TIMEOUT(cancelled.count() == 1, 20000 * motiontf::test::kSlowdown);
    qInfo("the scene's load stopped %lld ms after Cancel", static_cast<long long>(sinceCancel.elapsed()));
    QCOMPARE(loadedBig.count(), 0);  // stopped, not finished and then dropped
    QVERIFY(!viewer->isBusy());
    // Opening another study while the scene is simulated: the GUI thread
    // does not wait for the scene's load to wind down.
    viewer->openStudy(QString::fromStdString((dir.path / "big.json").string()));
    QTest::qWait(300);
    QSignalSpy loadedAgain(viewer, &StudyViewer::studyLoaded);
    QElapsedTimer opening;
    opening.start();
    viewer->openStudy("clean");  // the study the next tests expect
    QVERIFY2(opening.elapsed() < 100 * motiontf::test::kSlowdown, qPrintable(QString("openStudy blocked the GUI thread for %1 ms").arg(opening.elapsed())));
    QTRY_VERIFY_WITH_TIMEOUT(loadedAgain.count() == 1, 60000 * motiontf::test::kSlowdown);
    QCOMPARE(viewer->phaseCount(), 25);
  }

  void exportsWhatTheViewportsShowWithProgressAndCancel() {
    // The two viewports left by the session test: fig3a beside fig8c, phases unlinked then linked again.
    QCOMPARE(viewer->viewportCount(), 2);
    QTRY_VERIFY_WITH_TIMEOUT(viewer->hasMotion(), 120000 * motiontf::test::kSlowdown);
    motiontf::test::ScratchDir dir;
    const QString mp4 = QString::fromStdString((dir.path / "loop.mp4").string());
    motiontf::gui::ExportDialog dialog(viewer);
    dialog.show();
    dialog.setOutput(mp4);
    dialog.setSize(320, 160);
    QSignalSpy done(&dialog, &motiontf::gui::ExportDialog::finished);
    // Its progress bar, sampled while it runs, rises through the loop.
    auto* bar = dialog.findChild<QProgressBar*>();
    QVERIFY(bar);
    std::vector<int> progress;
    QTimer sample;
    connect(&sample, &QTimer::timeout, [&] { progress.push_back(bar->value()); });
    sample.start(10);
    QVERIFY2(dialog.start(), qPrintable(dialog.message()));
    QVERIFY(dialog.running());
    QTRY_VERIFY_WITH_TIMEOUT(done.count() == 1, 300000 * motiontf::test::kSlowdown);
    sample.stop();
    QVERIFY2(done.at(0).at(0).toBool(), qPrintable(done.at(0).at(1).toString()));
    std::set<int> between;
    for (std::size_t i = 0; i < progress.size(); ++i) {
      if (i && progress[i - 1] > bar->minimum()) QVERIFY2(progress[i] >= progress[i - 1], "the progress went back");
      if (progress[i] > bar->minimum() && progress[i] < bar->maximum()) between.insert(progress[i]);
    }
    QVERIFY2(!between.empty(), "the progress bar showed nothing between its ends");
    const std::string p = motiontf::test::runCommand("ffprobe -v error -count_frames -show_entries stream=codec_name,width,height,nb_read_frames -of default=nw=1 " +
                                                     motiontf::test::shellQuote(mp4.toStdString()))
                              .second;
    QVERIFY2(p.find("codec_name=h264") != std::string::npos && p.find("width=320") != std::string::npos && p.find("height=160") != std::string::npos &&
                 p.find("nb_read_frames=25") != std::string::npos,
             p.c_str());
    // What it exports is what the viewports show: each tile, away from its
    // annotations, is the frame pipeline's frame of that viewport's design,
    // from its camera (at the tile's size), at its phase.
    const QString apng = QString::fromStdString((dir.path / "loop.apng").string());
    dialog.setOutput(apng);
    QVERIFY2(dialog.start(), qPrintable(dialog.message()));
    QTRY_VERIFY_WITH_TIMEOUT(done.count() == 2, 300000 * motiontf::test::kSlowdown);
    QVERIFY2(done.at(1).at(0).toBool(), qPrintable(done.at(1).at(1).toString()));
    const auto firstPng = dir.path / "first.png";  // frame 4, in systole: the heart moves, so mu*I shows it
    QCOMPARE(motiontf::test::runCommand("ffmpeg -v error -i " + motiontf::test::shellQuote(apng.toStdString()) + " -vf 'select=eq(n\\,4)' -frames:v 1 " +
                                        motiontf::test::shellQuote(firstPng.string()))
                 .first,
             0);
    const QImage sheet = QImage(QString::fromStdString(firstPng.string())).convertToFormat(QImage::Format_RGB888);
    QCOMPARE(sheet.size(), QSize(320, 160));
    const auto tiles = viewer->exportTiles();
    QCOMPARE(int(tiles.size()), 2);
    motiontf::render::FramePipeline pipeline(viewer->studyInputs());
    for (int i = 0; i < 2; ++i) {
      QCOMPARE(tiles[size_t(i)].design.key(), viewer->designKey(i));
      QVERIFY(tiles[size_t(i)].camera);
      const auto cam = viewer->renderCamera(i);
      QVERIFY(tiles[size_t(i)].camera->view == cam.view);
      const int T = viewer->phaseCount(), phase = ((4 + tiles[size_t(i)].phaseOffset) % T + T) % T;
      const auto f = pipeline.frame({tiles[size_t(i)].design, motiontf::render::resizedCamera(cam, 160, 160), {}}, std::size_t(phase));
      QCOMPARE(int(f.width), 160);
      const QImage expected(f.rgb.data(), 160, 160, 3 * 160, QImage::Format_RGB888);
      int same = 0, lit = 0;
      for (int y = 44; y < 100; ++y)  // below the design's lines, above the ruler's label (the footer takes two lines at this width)
        for (int x = 16; x < 136; ++x) {
          const QRgb a = sheet.pixel(160 * i + x, y), b = expected.pixel(x, y);
          lit += qGray(b) > 10;
          same += a == b;
        }
      QVERIFY2(lit > 100, qPrintable(QString("viewport %1's frame is dark there").arg(i)));
      QVERIFY2(same == 120 * 56, qPrintable(QString("tile %1: %2 of %3 pixels as the pipeline makes them").arg(i).arg(same).arg(120 * 56)));
    }
    // Cancel: nothing under that name, nothing left beside it.
    const QString big = QString::fromStdString((dir.path / "long.webm").string());
    dialog.setOutput(big);
    dialog.setSize(960, 480);
    dialog.setBeats(20);
    QVERIFY(dialog.start());
    QTest::qWait(1500);
    dialog.cancel();
    QTRY_VERIFY_WITH_TIMEOUT(done.count() == 3, 120000 * motiontf::test::kSlowdown);
    QVERIFY(!done.at(2).at(0).toBool());
    QVERIFY2(done.at(2).at(1).toString().contains("cancelled"), qPrintable(done.at(2).at(1).toString()));
    QVERIFY(!std::filesystem::exists(dir.path / "long.webm"));
    int entries = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir.path))
      entries += e.path().filename() != "loop.mp4" && e.path().filename() != "loop.apng" && e.path().filename() != "first.png";
    QCOMPARE(entries, 0);
  }

  void switchingStudiesAToBToAShowsEachWhole() {
    // One viewer: the phantom scene A, a small DICOM cine B (6 phases, a
    // series table), then A again. Each time the label, the series table,
    // the phase count, the motion and the image are the study's own.
    motiontf::test::ScratchDir dir;
    const auto b = dir.path / "b";
    motiontf::dicom::writeCineSeries(motiontf::test::makeSyntheticCine(), b);
    StudyViewer v;
    v.resize(800, 500);
    v.show();
    QVERIFY(QTest::qWaitForWindowExposed(&v));
    // Before any study is shown there is no session to save, and no file is written.
    const auto early = dir.path / "early.session.json";
    QVERIFY(!v.saveSession(QString::fromStdString(early.string())).isEmpty());
    QVERIFY(!std::filesystem::exists(early));
    auto* table = v.findChild<QTableView*>("series");
    QVERIFY(table);
    auto open = [&](const QString& what) {
      QSignalSpy loaded(&v, &StudyViewer::studyLoaded);
      v.openStudy(what);
      QTRY_VERIFY_WITH_TIMEOUT(loaded.count() == 1, 60000 * motiontf::test::kSlowdown);
    };
    auto settled = [&] {
      QTRY_VERIFY_WITH_TIMEOUT(v.hasMotion(), 120000 * motiontf::test::kSlowdown);
      QTRY_VERIFY_WITH_TIMEOUT(!v.currentFrame().isNull(), 30000 * motiontf::test::kSlowdown);
      QTRY_VERIFY_WITH_TIMEOUT(!v.isRendering() && !v.isBusy(), 30000 * motiontf::test::kSlowdown);
    };
    open("clean");
    QCOMPARE(v.phaseCount(), 25);
    QVERIFY(!table->isVisible());  // a scene has no series to list
    settled();
    const QString labelA = v.studyLabel();
    const QImage frameA = v.currentFrame();
    QCOMPARE(v.studyInputs()->cine().geometry().size[3], std::size_t(25));

    // The moment B has loaded, before any frame of it: nothing of A's frame
    // is on screen (the viewport is blank under its message).
    auto* view = v.findChild<QVTKOpenGLStereoWidget*>();
    QVERIFY(view);
    QImage atLoad;
    const auto grabAtLoad = connect(&v, &StudyViewer::studyLoaded, &v, [&] {
      // What the viewport's scene draws now (rendered again and read back:
      // Qt's copy of the framebuffer follows only at its next paint).
      vtkNew<vtkWindowToImageFilter> drawn;
      drawn->SetInput(view->renderWindow());
      drawn->ReadFrontBufferOff();
      drawn->ShouldRerenderOn();
      drawn->SetInputBufferTypeToRGB();
      drawn->Update();
      vtkImageData* img = drawn->GetOutput();
      const int* dims = img->GetDimensions();
      atLoad = QImage(dims[0], dims[1], QImage::Format_RGB888);
      const auto* px = static_cast<const unsigned char*>(img->GetScalarPointer());
      for (int y = 0; y < dims[1]; ++y) std::memcpy(atLoad.scanLine(dims[1] - 1 - y), px + 3 * std::size_t(y) * dims[0], 3 * std::size_t(dims[0]));
    });
    open(QString::fromStdString(b.string()));
    disconnect(grabAtLoad);
    QVERIFY(!atLoad.isNull());
    int litA = 0, stillA = 0;
    for (int y = 0; y < std::min(frameA.height(), atLoad.height()); ++y)
      for (int x = 0; x < std::min(frameA.width(), atLoad.width()); ++x)
        if (qGray(frameA.pixel(x, y)) > 20) ++litA, stillA += (atLoad.pixel(x, y) & 0xffffff) == (frameA.pixel(x, y) & 0xffffff);
    QVERIFY(litA > 500);
    QVERIFY2(stillA < litA / 20, qPrintable(QString("%1 of A's %2 lit pixels are still on screen once B has loaded").arg(stillA).arg(litA)));
    QVERIFY(!v.hasMotion());  // not A's motion: B's is computed anew
    QCOMPARE(v.phaseCount(), 6);
    QCOMPARE(v.phase(), 0);
    QVERIFY(v.studyLabel() != labelA);
    QVERIFY(table->isVisible());
    QCOMPARE(table->model()->rowCount(), 1);
    const auto gb = v.studyInputs()->cine().geometry();
    QCOMPARE(gb.size[0], std::size_t(24));
    QCOMPARE(gb.size[3], std::size_t(6));
    settled();
    QVERIFY(v.currentFrame() != frameA);

    open("clean");
    QVERIFY(!v.hasMotion());
    QCOMPARE(v.phaseCount(), 25);
    QCOMPARE(v.studyLabel(), labelA);
    QVERIFY(!table->isVisible());
    settled();
    // The same study, camera and design as the first time: the same picture.
    QCOMPARE(v.currentFrame(), frameA);
  }

  void aCancelledMotionStaysCancelledUntilAskedFor() {
    // A scene of its own each run (a new seed), so that its motion is
    // computed, not read from the cache, and the cancel lands while it runs.
    motiontf::test::ScratchDir dir;
    auto scene = nlohmann::json::parse(motiontf::resources::find("scenes/clean.json").value());
    scene["seed"] = int(QDateTime::currentMSecsSinceEpoch() % 1000000);
    scene["grid"]["size"] = {128, 128, 8};
    scene["grid"]["phases"] = 12;
    std::ofstream(dir.path / "scene.json") << scene.dump();
    StudyViewer v;
    v.resize(600, 400);
    v.show();
    QVERIFY(QTest::qWaitForWindowExposed(&v));
    v.setPreset("fig3c-motion");
    QSignalSpy loaded(&v, &StudyViewer::studyLoaded), ready(&v, &StudyViewer::motionReady);
    connect(&v, &StudyViewer::studyLoaded, &v, [&v] { v.cancelWork(); });  // the motion has just started
    v.openStudy(QString::fromStdString((dir.path / "scene.json").string()));
    QTRY_VERIFY_WITH_TIMEOUT(loaded.count() == 1, 60000 * motiontf::test::kSlowdown);
    QTRY_VERIFY_WITH_TIMEOUT(!v.isBusy(), 30000 * motiontf::test::kSlowdown);
    QVERIFY(!v.hasMotion());
    auto* again = v.findChild<QPushButton*>("computeMotion");
    QVERIFY(again);
    QVERIFY(again->isVisible());
    // Edits do not start it again behind the user's back.
    QVERIFY(v.setOpacityExpression("mu * 0.9").isEmpty());
    v.setViewportCount(2);
    QTest::qWait(500);
    QVERIFY(!v.isBusy());
    QCOMPARE(ready.count(), 0);
    // Compute motion does.
    QTest::mouseClick(again, Qt::LeftButton);
    QVERIFY(v.isBusy());
    QVERIFY(!again->isVisible());
    QTRY_VERIFY_WITH_TIMEOUT(ready.count() == 1, 120000 * motiontf::test::kSlowdown);
    QVERIFY(v.hasMotion());
  }

  void whatTheLoaderNoticedIsShown() {
    // A cine without trigger times: the loader orders its phases by instance
    // number and says so; the viewer shows that, also once motion is ready.
    motiontf::test::ScratchDir dir;
    motiontf::dicom::SeriesWriteOptions opt;
    opt.writeTriggerTime = false;
    motiontf::dicom::writeCineSeries(motiontf::test::makeSyntheticCine(), dir.path / "study", opt);
    StudyViewer v;
    v.resize(600, 400);
    v.show();
    QVERIFY(QTest::qWaitForWindowExposed(&v));
    QSignalSpy loaded(&v, &StudyViewer::studyLoaded);
    v.openStudy(QString::fromStdString((dir.path / "study").string()));
    QTRY_VERIFY_WITH_TIMEOUT(loaded.count() == 1, 60000 * motiontf::test::kSlowdown);
    auto* status = v.findChild<QLabel*>("status");
    QVERIFY(status);
    QVERIFY2(status->toolTip().contains("Trigger Time (0018,1060) is absent"), qPrintable(status->toolTip()));
    QTRY_VERIFY_WITH_TIMEOUT(v.hasMotion(), 120000 * motiontf::test::kSlowdown);
    QVERIFY2(status->text().contains("Motion ready") && status->text().contains("Trigger Time (0018,1060) is absent"), qPrintable(status->text()));
  }

  void aSessionBesideItsStudyOpensAfterTheFolderMoves() {
    // A project folder with the study and a session saved next to it, moved
    // (or sent to a colleague) as a whole: the session stores the study
    // relative to itself, so it still opens the study.
    motiontf::test::ScratchDir dir;
    const auto project = dir.path / "project", moved = dir.path / "moved";
    motiontf::dicom::writeCineSeries(motiontf::test::makeSyntheticCine(), project / "study");
    StudyViewer v;
    v.resize(600, 400);
    v.show();
    QVERIFY(QTest::qWaitForWindowExposed(&v));
    QSignalSpy loaded(&v, &StudyViewer::studyLoaded);
    v.openStudy(QString::fromStdString((project / "study").string()));
    QTRY_VERIFY_WITH_TIMEOUT(loaded.count() == 1, 60000 * motiontf::test::kSlowdown);
    v.setPhase(3);
    const QString session = QString::fromStdString((project / "session.json").string());
    QVERIFY(v.saveSession(session).isEmpty());
    std::ifstream text(project / "session.json");
    const std::string json((std::istreambuf_iterator<char>(text)), std::istreambuf_iterator<char>());
    QVERIFY2(json.find("\"study\": \"study\"") != std::string::npos, json.c_str());  // relative, not the absolute path
    std::filesystem::rename(project, moved);
    StudyViewer other;
    other.resize(600, 400);
    other.show();
    QVERIFY(QTest::qWaitForWindowExposed(&other));
    QSignalSpy reopened(&other, &StudyViewer::studyLoaded), failed(&other, &StudyViewer::loadFailed);
    QVERIFY(other.restoreSession(QString::fromStdString((moved / "session.json").string())).isEmpty());
    QTRY_VERIFY_WITH_TIMEOUT(reopened.count() + failed.count() == 1, 60000 * motiontf::test::kSlowdown);
    QCOMPARE(failed.count(), 0);
    QCOMPARE(other.phaseCount(), 6);
    QCOMPARE(other.phase(), 3);
    // A scene name is no path and stays one.
    QCOMPARE(QString::fromStdString(motiontf::gui::studyForSessionFile("clean", (moved / "session.json").string())), QString("clean"));
    QCOMPARE(QString::fromStdString(motiontf::gui::studyFromSessionFile("clean", (moved / "session.json").string())), QString("clean"));
  }

  void opensARealSeriesWithItsTableAndNoIdentity() {
    const auto dir = motiontf::test::sunnybrook("SCD0000101");
    if (!std::filesystem::exists(dir)) QSKIP("real data not found under ../shared/data");
    StudyViewer real;
    real.resize(1000, 600);
    real.show();
    QVERIFY(QTest::qWaitForWindowExposed(&real));
    QSignalSpy loaded(&real, &StudyViewer::studyLoaded);
    real.openStudy(QString::fromStdString(dir.string()));
    QTRY_VERIFY_WITH_TIMEOUT(loaded.count() == 1, 60000 * motiontf::test::kSlowdown);
    QCOMPARE(real.phaseCount(), 20);
    QTRY_VERIFY_WITH_TIMEOUT(!real.currentFrame().isNull(), 30000 * motiontf::test::kSlowdown);
    auto* table = real.findChild<QTableView*>("series");
    QVERIFY(table && table->isVisible());
    QVERIFY(table->model()->rowCount() >= 1);
    // The folder name is the patient ID: it must not appear anywhere on screen.
    QStringList shown;
    for (auto* l : real.findChildren<QLabel*>()) shown << l->text();
    for (int r = 0; r < table->model()->rowCount(); ++r)
      for (int c = 0; c < table->model()->columnCount(); ++c) shown << table->model()->index(r, c).data().toString();
    for (const QString& t : shown) QVERIFY2(!t.contains("SCD0000101"), qPrintable(t));
    QVERIFY(shown.join(" ").contains("bpm"));  // the real heart rate from the trigger times
    // The files still carry a patient name and ID: said in one sentence, naming neither.
    const QString identity = real.identityWarning();
    QVERIFY2(identity.contains("still carries a patient name or ID"), qPrintable(identity));
    QVERIFY(!identity.contains("SCD0000101"));
    // Nor is it kept to reopen the study (the recent list, a session): the
    // folder is remembered as its series below the nearest folder that does
    // not repeat the identity, and found there again.
    const QString remembered = real.rememberedSource();
    QVERIFY2(!remembered.contains("SCD0000101") && remembered.startsWith("motiontf-study:series="), qPrintable(remembered));
    {
      motiontf::test::ScratchDir sessions;
      const QString file = QString::fromStdString((sessions.path / "real.json").string());
      QVERIFY(real.saveSession(file).isEmpty());
      std::ifstream in(file.toStdString());
      const std::string text((std::istreambuf_iterator<char>(in)), {});
      QVERIFY2(text.find("SCD0000101") == std::string::npos, text.c_str());
      StudyViewer again;
      QSignalSpy againLoaded(&again, &StudyViewer::studyLoaded);
      QVERIFY(again.restoreSession(file).isEmpty());
      QTRY_VERIFY_WITH_TIMEOUT(againLoaded.count() == 1, 60000 * motiontf::test::kSlowdown);
      QCOMPARE(again.studyLabel(), real.studyLabel());
      QVERIFY2(std::filesystem::equivalent(again.studySource().toStdString(), dir), qPrintable(again.studySource()));
    }
    QTest::keyClick(&real, Qt::Key_Right);
    QCOMPARE(real.phase(), 1);
    QTest::keyClick(&real, Qt::Key_Left);
    QTest::keyClick(&real, Qt::Key_Left);
    QCOMPARE(real.phase(), 19);  // wraps
    if (!qEnvironmentVariable("MOTIONTF_SCREENSHOTS").isEmpty()) motiontf::gui::grabWindow(real).save(qEnvironmentVariable("MOTIONTF_SCREENSHOTS") + "/viewer-real-SCD0000101.png");
    // Beside the plain intensity DVR, the motion-moderated design on the same beat.
    real.resize(1300, 600);
    real.setViewportCount(2);
    QVERIFY(real.setViewportPreset(0, "fig3a-intensity"));
    QVERIFY(real.setViewportPreset(1, "fig8c-motion-times-intensity"));
    QTRY_VERIFY_WITH_TIMEOUT(real.hasMotion(), 180000 * motiontf::test::kSlowdown);
    real.setPhase(6);
    QTRY_VERIFY_WITH_TIMEOUT(!real.currentFrame(1).isNull(), 30000 * motiontf::test::kSlowdown);
    QTest::qWait(500);
    QVERIFY(real.currentFrame(0) != real.currentFrame(1));
    if (!qEnvironmentVariable("MOTIONTF_SCREENSHOTS").isEmpty()) motiontf::gui::grabWindow(real).save(qEnvironmentVariable("MOTIONTF_SCREENSHOTS") + "/viewer-real-SCD0000101-I-vs-muI.png");
    // Its anonymised copy opens without the note.
    motiontf::test::ScratchDir copy;
    motiontf::dicom::Anonymiser().anonymiseFolder(dir, copy.path / "anonymised");
    real.openStudy(QString::fromStdString((copy.path / "anonymised").string()));
    QTRY_VERIFY_WITH_TIMEOUT(loaded.count() == 2, 60000 * motiontf::test::kSlowdown);
    QVERIFY2(real.identityWarning().isEmpty(), qPrintable(real.identityWarning()));
  }

  void aFolderWithNoCineIsRefusedInOneSentence() {
    motiontf::test::ScratchDir dir;
    std::ofstream(dir.path / "notes.txt") << "not DICOM";
    StudyViewer other;
    other.resize(400, 300);
    other.show();
    QSignalSpy failed(&other, &StudyViewer::loadFailed);
    other.openStudy(QString::fromStdString(dir.path.string()));
    QTRY_VERIFY_WITH_TIMEOUT(failed.count() == 1, 30000 * motiontf::test::kSlowdown);
    const QString sentence = failed.at(0).at(0).toString();
    QVERIFY2(sentence.contains("no DICOM") || sentence.contains("No DICOM") || sentence.contains("cine"), qPrintable(sentence));
    QVERIFY(!other.hasStudy());
  }
};

int main(int argc, char** argv) {
  QSurfaceFormat::setDefaultFormat(QVTKOpenGLStereoWidget::defaultFormat());
  QApplication app(argc, argv);
  StudyViewerTest t;
  return motiontf::test::runQtTests(t, argc, argv);
}

#include "StudyViewerTest.moc"
