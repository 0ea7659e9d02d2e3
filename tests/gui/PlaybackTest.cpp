// Playback keeps the chain of flow, through the viewer's own path, under
// Xvfb: on a phantom at the default speed, once the viewport's cycle is
// composed, every frame shown went through the full history (n = 4), the
// phases advance one by one, and the frames shown are byte for byte the
// frame pipeline's (so the compose benchmark's flicker, measured on the
// same FrameCycle, is the viewer's). How many a second reach the screen is
// bench/viewer_latency's to measure.
#include "FramePipeline.h"
#include "MotionCache.h"
#include "StudyInput.h"
#include "StudyViewer.h"
#include "TestData.h"

#include <QApplication>
#include <QElapsedTimer>
#include <QSignalSpy>
#include <QSurfaceFormat>
#include <QVTKOpenGLStereoWidget.h>
#include <QtTest/QtTest>

using motiontf::gui::StudyViewer;
namespace render = motiontf::render;

class PlaybackTest : public QObject {
  Q_OBJECT

private slots:
  void playsComposedFramesInOrderFromTheCycle() {
    StudyViewer viewer;
    viewer.resize(900, 560);
    viewer.show();
    QVERIFY(QTest::qWaitForWindowExposed(&viewer));
    QSignalSpy loaded(&viewer, &StudyViewer::studyLoaded);
    viewer.openStudy("clean");
    QTRY_VERIFY_WITH_TIMEOUT(loaded.count() == 1, 60000 * motiontf::test::kSlowdown);
    QVERIFY(viewer.setViewportPreset(0, "fig8c-motion-times-intensity"));
    QTRY_VERIFY_WITH_TIMEOUT(viewer.hasMotion(), 180000 * motiontf::test::kSlowdown);  // the chain needs it, whatever the design
    // Size the viewport to 512 x 512.
    for (int k = 0; k < 4; ++k) {
      QTRY_VERIFY_WITH_TIMEOUT(!viewer.currentFrame(0).isNull() && !viewer.isRendering(), 30000 * motiontf::test::kSlowdown);
      const QSize s = viewer.currentFrame(0).size();
      if (s == QSize(512, 512)) break;
      viewer.resize(viewer.width() + 512 - s.width(), viewer.height() + 512 - s.height());
      QTRY_VERIFY_WITH_TIMEOUT(viewer.currentFrame(0).size() != s, 10000 * motiontf::test::kSlowdown);
    }
    QTRY_COMPARE_WITH_TIMEOUT(viewer.currentFrame(0).size(), QSize(512, 512), 30000 * motiontf::test::kSlowdown);
    QTRY_VERIFY_WITH_TIMEOUT(viewer.cycleComplete(0), 180000 * motiontf::test::kSlowdown);  // filled in the background once the camera rests
    const int T = viewer.phaseCount();

    struct Shown {
      StudyViewer::ShownFrame f;
      qint64 ms;
      QImage image;
    };
    std::vector<Shown> shown;
    QElapsedTimer clock;
    clock.start();
    connect(&viewer, &StudyViewer::frameRendered, this, [&] { shown.push_back({viewer.shownFrame(0), clock.elapsed(), viewer.currentFrame(0)}); });
    viewer.play();
    QTest::qWait(3000);
    viewer.pause();
    QTest::qWait(200);
    disconnect(&viewer, &StudyViewer::frameRendered, this, nullptr);

    QVERIFY2(shown.size() >= 3, qPrintable(QString("only %1 frames shown in 3 s").arg(shown.size())));
    for (std::size_t i = 0; i < shown.size(); ++i) {
      const auto& f = shown[i].f;
      QCOMPARE(f.fullHistory, 4);
      QVERIFY2(f.history == 4, qPrintable(QString("frame %1 (phase %2) went through %3 frames").arg(i).arg(f.phase).arg(f.history)));
      QVERIFY(f.fromCycle);
      if (i) QCOMPARE(f.phase, (shown[i - 1].f.phase + 1) % T);  // in order, none skipped
    }
    qInfo("playback at the default %.1f frames/s: %zu frames shown in 3 s", viewer.framesPerSecond(), shown.size());

    // The same frames from the pipeline, headless, with the viewer's camera.
    auto in = std::make_shared<motiontf::gui::LoadedInput>(motiontf::gui::loadStudyOrScene("clean"));
    auto study = std::make_shared<render::StudyInputs>(in->cine, in);
    auto motion = std::make_shared<motiontf::flow::MotionResult>(motiontf::flow::cachedMotion(in->cine, motiontf::flow::FlowParams{}));
    study->setMotion(std::shared_ptr<const motiontf::MotionField4D>(motion, &motion->field));
    render::FramePipeline pipeline(study);
    const render::View view{motiontf::tf::preset("fig8c-motion-times-intensity"), viewer.renderCamera(0), {}};
    for (std::size_t i = 0; i < std::min<std::size_t>(shown.size(), 6); ++i) {
      const render::ComposedFrame c = pipeline.frame(view, std::size_t(shown[i].f.phase));
      const QImage expected(c.rgb.data(), c.width, c.height, 3 * c.width, QImage::Format_RGB888);
      QVERIFY2(expected == shown[i].image.convertToFormat(QImage::Format_RGB888), qPrintable(QString("phase %1 differs from the pipeline's").arg(shown[i].f.phase)));
    }
  }
};

int main(int argc, char** argv) {
  QSurfaceFormat::setDefaultFormat(QVTKOpenGLStereoWidget::defaultFormat());
  QApplication app(argc, argv);
  PlaybackTest t;
  return QTest::qExec(&t, argc, argv);
}

#include "PlaybackTest.moc"
