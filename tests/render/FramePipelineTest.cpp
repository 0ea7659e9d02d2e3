// The one frame pipeline: a cycle composes each phase from its full history
// exactly as the queue does when fed the phases in order; the viewer's way
// (cast what is missing, fill in the background) and the command line's
// (cast the history first) give the same frames; no motion, no chain.
#include "FramePipeline.h"
#include "HeartModel.h"
#include "MotionEstimation.h"
#include "PhantomSimulator.h"
#include "Scene.h"

#include <gtest/gtest.h>

#include <memory>

using namespace motiontf;
using namespace motiontf::render;

namespace {

const char* kScene = R"({"version":1,"name":"pipeline","seed":3,
  "grid":{"size":[64,64,6],"spacingMm":[2.5,2.5,8],"phases":8,"rrIntervalMs":800},
  "anatomy":{"leftVentricle":{"ejectionFraction":0.55}},
  "effects":[{"type":"ricianNoise","snr":25}]})";

struct Fixture {
  std::shared_ptr<const phantom::PhantomResult> ph;
  std::shared_ptr<StudyInputs> study;
};

Fixture phantomStudy(bool withMotion) {
  Fixture f;
  f.ph = std::make_shared<const phantom::PhantomResult>(phantom::simulatePhantom(phantom::parseScene(kScene, "pipeline.json")));
  f.study = std::make_shared<StudyInputs>(f.ph->image, f.ph);
  if (withMotion) f.study->setMotion(std::shared_ptr<const MotionField4D>(f.ph, &f.ph->displacement));
  return f;
}

View viewOf(const StudyInputs& s, const char* preset) { return {tf::preset(preset), orbitCamera(s.grid(), 96, 96, 30, 25), {}}; }

} // namespace

TEST(FramePipeline, ACycleComposesEachPhaseAsTheQueueDoes) {
  auto f = phantomStudy(true);
  FramePipeline pipeline(f.study, Backend::Reference);
  const View view = viewOf(*f.study, "fig8c-motion-times-intensity");
  const std::size_t T = f.study->phases();
  ComposeSettings queueSettings;
  queueSettings.kdeRadiusPx = pipeline.kdeRadius(view.camera);
  Composer queue(queueSettings, Backend::Reference);
  std::vector<std::vector<float>> fromQueue(T);
  for (std::size_t k = 0; k < 2 * T; ++k) {  // the second round has the full history everywhere
    const std::size_t t = k % T;
    fromQueue[t] = queue.push(pipeline.raycast(view, t), {"s", "d", "c", t, T});
  }
  for (std::size_t t = 0; t < T; ++t) {
    int history = 0;
    const std::vector<float> c = pipeline.composedRgba(view, t, &history);
    EXPECT_EQ(history, 4);
    ASSERT_EQ(c, fromQueue[t]) << "phase " << t;
  }
}

TEST(FramePipeline, FillingInTheBackgroundGivesTheCommandLinesFrames) {
  auto f = phantomStudy(true);
  const View view = viewOf(*f.study, "fig3a-intensity");
  FramePipeline viewer(f.study, Backend::Reference), command(f.study, Backend::Reference);
  // The viewer: a still frame first (only what the cycle holds), then the cycle filled from that phase on.
  const ComposedFrame still = viewer.frame(view, 5, false);
  EXPECT_EQ(still.history, 1);
  EXPECT_EQ(viewer.cycle().nextToRender(5), std::size_t(2)) << "the history of phase 5 first";
  int steps = 0;
  while (viewer.fillCycle(view, 5)) ++steps;
  EXPECT_EQ(steps, int(f.study->phases()) - 1);
  EXPECT_TRUE(viewer.cycle().complete());
  for (std::size_t t = 0; t < f.study->phases(); ++t) EXPECT_FALSE(viewer.cycle().hasBuffers(t)) << "a complete cycle keeps only its images";
  for (std::size_t t = 0; t < f.study->phases(); ++t) {
    const ComposedFrame a = viewer.frame(view, t), b = command.frame(view, t);
    EXPECT_TRUE(a.fromCache);
    EXPECT_EQ(a.history, 4);
    EXPECT_EQ(b.history, 4);
    ASSERT_EQ(a.rgb, b.rgb) << "phase " << t;
  }
  // A different camera is a different cycle.
  View turned = view;
  turned.camera = orbitCamera(f.study->grid(), 96, 96, 60, 25);
  EXPECT_EQ(viewer.frame(turned, 0, false).history, 1);
  EXPECT_FALSE(viewer.cycle().complete());
}

TEST(FramePipeline, WithoutMotionTheChainIsOffAndTheKdeWindowIsTheFlowWindow) {
  auto f = phantomStudy(false);
  FramePipeline pipeline(f.study, Backend::Reference);
  const View view = viewOf(*f.study, "fig3a-intensity");
  const ComposedFrame c = pipeline.frame(view, 3);
  EXPECT_EQ(c.history, 1) << "a chain without motion would blend in place";
  EXPECT_EQ(c.rgb, toRgb8(pipeline.raycast(view, 3).colour, 96, 96));
  EXPECT_EQ(pipeline.kdeRadius(view.camera), kdeRadiusForFlowWindow(view.camera, f.study->grid(), flow::FlowParams{}.windowVoxelsFor(f.study->grid().spacingMm)));
  EXPECT_THROW(pipeline.frame(viewOf(*f.study, "fig3c-motion"), 0), std::invalid_argument) << "mu without motion is refused in one sentence";
}
