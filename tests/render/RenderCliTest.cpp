// motiontf render end to end: a scene in, a PNG out, read back by OpenCV
// (a reader no one here wrote); the motion buffer as MetaImage; bad input
// refused in one sentence with exit status 2 and no file left behind.
#include "FramePipeline.h"
#include "HeartModel.h"
#include "MotionCache.h"
#include "OpenCLContext.h"
#include "PhantomSimulator.h"
#include "Scene.h"
#include "TestData.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cstdlib>
#include <cstring>
#include <fstream>

using namespace motiontf::test;

namespace {

// The command's scene, in this process: its study and its motion (from the
// same cache the command filled: the same field), for the frame pipeline to
// render what the command should have written.
struct InProcess {
  std::shared_ptr<const motiontf::phantom::PhantomResult> ph;
  std::shared_ptr<motiontf::render::StudyInputs> study;
};
InProcess inProcess(const std::string& sceneJson, const std::filesystem::path& cache) {
  ::setenv("MOTIONTF_CACHE_DIR", cache.c_str(), 1);
  InProcess r;
  r.ph = std::make_shared<const motiontf::phantom::PhantomResult>(motiontf::phantom::simulatePhantom(motiontf::phantom::parseScene(sceneJson, "small.json")));
  r.study = std::make_shared<motiontf::render::StudyInputs>(r.ph->image, r.ph);
  auto motion = std::make_shared<motiontf::flow::MotionResult>(motiontf::flow::cachedMotion(r.ph->image, motiontf::flow::FlowParams{}));
  r.study->setMotion(std::shared_ptr<const motiontf::MotionField4D>(motion, &motion->field));
  auto ph = r.ph;
  r.study->setLabels([ph](std::size_t t) { return ph->labelsOf(t); }, motiontf::phantom::Myocardium);
  return r;
}

} // namespace

TEST(RenderCli, WritesAPngOfADesignAndItsMotionBuffer) {
  ScratchDir dir;
  const auto scene = dir.path / "small.json";
  const std::string sceneJson = R"({"version":1,"grid":{"size":[96,96,10],"spacingMm":[2.8,2.8,8],"phases":5},"anatomy":{"leftVentricle":{}}})";
  std::ofstream(scene) << sceneJson;
  const std::string env = "MOTIONTF_CACHE_DIR=" + shellQuote((dir.path / "cache").string()) + " ";
  const auto png = dir.path / "frame.png", mha = dir.path / "motion.mha";
  auto [rc, out] = runCommand(env + shellQuote(MOTIONTF_BINARY) + " render " + shellQuote(scene.string()) + " --phase 1 --size 200 120 --out " +
                              shellQuote(png.string()) + " --motion-out " + shellQuote(mha.string()) + " 2>/dev/null");
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("opacity mu*I"), std::string::npos) << out;
  EXPECT_NE(out.find("heart visibility"), std::string::npos) << out;
  const cv::Mat img = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.cols, 200);
  EXPECT_EQ(img.rows, 120);
  EXPECT_GT(cv::countNonZero(img.reshape(1)), 100) << "the heart must be drawn";
  std::ifstream m(mha, std::ios::binary);
  std::string header((std::istreambuf_iterator<char>(m)), {});
  EXPECT_NE(header.find("DimSize = 200 120"), std::string::npos);
  EXPECT_NE(header.find("ElementNumberOfChannels = 2"), std::string::npos);
  const auto body = header.size() - header.find("ElementDataFile = LOCAL\n") - std::string("ElementDataFile = LOCAL\n").size();
  ASSERT_EQ(body, 200u * 120u * 2u * 4u);

  // What the frame pipeline renders of the same view, here: the PNG is its
  // colour (to the rounding of 8 bits), the motion buffer its motion, and
  // the visibility printed its label pass's share.
  const InProcess here = inProcess(sceneJson, dir.path / "cache");
  motiontf::render::FramePipeline pipeline(here.study);
  motiontf::render::RenderSettings settings;
  settings.stepFraction = 0.5;
  const motiontf::render::View view{motiontf::tf::preset("fig8c-motion-times-intensity"), motiontf::render::orbitCamera(here.study->grid(), 200, 120, 30, 25, true),
                                    settings};
  const motiontf::render::FrameBuffers fb = pipeline.raycast(view, 1);
  int worst = 0;
  double lit = 0;
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 200; ++x)
      for (int c = 0; c < 3; ++c) {
        const float v = fb.colour[4 * std::size_t((119 - y) * 200 + x) + std::size_t(c)];  // the buffer's rows run bottom-up
        const int expected = int(std::lround(255.0f * std::clamp(v, 0.0f, 1.0f)));
        worst = std::max(worst, std::abs(int(img.at<cv::Vec3b>(y, x)[2 - c]) - expected));
        lit += c == 1 && expected > 40;
      }
  EXPECT_LE(worst, 1) << "the PNG is not the pipeline's frame";
  EXPECT_GT(lit, 300) << "the pipeline's frame shows almost nothing";
  std::vector<float> motion(200 * 120 * 2);
  std::memcpy(motion.data(), header.data() + header.size() - body, body);
  ASSERT_EQ(motion.size(), fb.motion.size());
  double worstMotion = 0, moving = 0;
  for (std::size_t i = 0; i < motion.size(); ++i) {
    ASSERT_TRUE(std::isfinite(motion[i])) << "motion buffer value " << i;
    worstMotion = std::max(worstMotion, double(std::fabs(motion[i] - fb.motion[i])));
    moving += std::fabs(fb.motion[i]) > 0.05f;
  }
  EXPECT_LE(worstMotion, 1e-4) << "the motion buffer is not the pipeline's";
  EXPECT_GT(moving, 100) << "the pipeline's motion buffer is still everywhere";
  double total = 0, heart = 0;
  for (std::size_t i = 0; i < fb.opacity.size(); ++i) total += fb.opacity[i], heart += fb.labelOpacity[i];
  char share[64];
  std::snprintf(share, sizeof share, "heart visibility: %.1f%%", 100 * heart / total);
  EXPECT_NE(out.find(share), std::string::npos) << out << " (expected '" << share << "')";

  // Bad input: one sentence, exit status 2, nothing written.
  const auto bad = dir.path / "bad.png";
  auto [rc2, out2] = runCommand(env + shellQuote(MOTIONTF_BINARY) + " render " + shellQuote(scene.string()) + " --design 'no-such' --out " +
                                shellQuote(bad.string()) + " 2>&1");
  EXPECT_EQ(rc2, 2);
  EXPECT_NE(out2.find("neither a design file nor a preset"), std::string::npos) << out2;
  const auto design = dir.path / "d.json";
  std::ofstream(design) << R"({"version":1,"opacity":"I / mu"})";
  auto [rc3, out3] = runCommand(env + shellQuote(MOTIONTF_BINARY) + " render " + shellQuote(scene.string()) + " --design " + shellQuote(design.string()) +
                                " --out " + shellQuote(bad.string()) + " 2>&1");
  EXPECT_EQ(rc3, 2);
  EXPECT_NE(out3.find("character 5: division by a value that can be 0"), std::string::npos) << out3;
  EXPECT_FALSE(std::filesystem::exists(bad));
}

TEST(RenderCli, WritesTheComposedCycle) {
  ScratchDir dir;
  const auto scene = dir.path / "small.json";
  const std::string sceneJson =
      R"({"version":1,"grid":{"size":[96,96,10],"spacingMm":[2.8,2.8,8],"phases":5},"anatomy":{"leftVentricle":{}},"effects":[{"type":"ricianNoise","snr":20}]})";
  std::ofstream(scene) << sceneJson;
  const std::string env = "MOTIONTF_CACHE_DIR=" + shellQuote((dir.path / "cache").string()) + " ";
  const std::string base = env + shellQuote(MOTIONTF_BINARY) + " render " + shellQuote(scene.string()) + " --design fig3a-intensity --size 80 64 ";
  auto [rc, out] = runCommand(base + "--cine " + shellQuote((dir.path / "chain").string()) + " 2>/dev/null");
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("chain of flow on, history 4"), std::string::npos) << out;
  auto [rc2, out2] = runCommand(base + "--no-chain --cine " + shellQuote((dir.path / "raw").string()) + " 2>/dev/null");
  ASSERT_EQ(rc2, 0) << out2;
  double differ = 0;
  for (int t = 0; t < 5; ++t) {
    char name[32];
    std::snprintf(name, sizeof name, "phase_%03d.png", t);
    const cv::Mat a = cv::imread((dir.path / "chain" / name).string()), b = cv::imread((dir.path / "raw" / name).string());
    ASSERT_FALSE(a.empty()) << name;
    ASSERT_FALSE(b.empty()) << name;
    ASSERT_EQ(a.cols, 80);
    ASSERT_EQ(a.rows, 64);
    differ += cv::norm(a, b, cv::NORM_L1);
  }
  EXPECT_GT(differ, 0.0) << "the composed cycle must differ from the raw colour buffers on a noisy study";
  // Each phase written is the pipeline's composed frame of that phase, byte for byte.
  const InProcess here = inProcess(sceneJson, dir.path / "cache");
  motiontf::render::FramePipeline pipeline(here.study);
  motiontf::render::RenderSettings settings;
  settings.stepFraction = 0.5;
  const motiontf::render::View view{motiontf::tf::preset("fig3a-intensity"), motiontf::render::orbitCamera(here.study->grid(), 80, 64, 30, 25, true), settings};
  for (int t = 0; t < 5; ++t) {
    char name[32];
    std::snprintf(name, sizeof name, "phase_%03d.png", t);
    const cv::Mat a = cv::imread((dir.path / "chain" / name).string());
    const motiontf::render::ComposedFrame f = pipeline.frame(view, std::size_t(t));
    ASSERT_EQ(f.rgb.size(), std::size_t(80 * 64 * 3));
    std::size_t wrong = 0;
    double lit = 0;
    for (int y = 0; y < 64; ++y)
      for (int x = 0; x < 80; ++x)
        for (int c = 0; c < 3; ++c) {
          const int expected = f.rgb[3 * std::size_t(y * 80 + x) + std::size_t(c)];
          wrong += a.at<cv::Vec3b>(y, x)[2 - c] != expected;
          lit += expected > 40;
        }
    EXPECT_EQ(wrong, 0u) << name << " is not the pipeline's composed frame";
    EXPECT_GT(lit, 100) << name;
  }
  auto [rcMha, outMha] = runCommand(base + "--out " + shellQuote((dir.path / "z.png").string()) + " --motion-out " + shellQuote((dir.path / "motion.raw").string()) + " 2>&1");
  EXPECT_EQ(rcMha, 2) << outMha;
  EXPECT_NE(outMha.find("name it *.mha"), std::string::npos) << outMha;
  auto [rc3, out3] = runCommand(base + "--cine " + shellQuote((dir.path / "x").string()) + " --out " + shellQuote((dir.path / "y.png").string()) + " 2>&1");
  EXPECT_EQ(rc3, 2);
  EXPECT_NE(out3.find("either --out"), std::string::npos) << out3;
}

// A device forced small (MOTIONTF_OPENCL_MEMORY_MB) or unable to build kernels
// (MOTIONTF_OPENCL_BUILD_OPTIONS makes every build fail in the compiler):
// motion, frames and loops fall back to the CPU reference and say why.
// Never a crash.
TEST(RenderCli, OpenCLAllocationAndBuildFailuresFallBackToTheReference) {
  if (!motiontf::ocl::Context::shared()) GTEST_SKIP() << "no OpenCL device";
  ScratchDir dir;
  const auto scene = dir.path / "small.json";
  std::ofstream(scene) << R"({"version":1,"grid":{"size":[48,48,4],"spacingMm":[3,3,8],"phases":4},"anatomy":{"leftVentricle":{}}})";
  const std::string bin = shellQuote(MOTIONTF_BINARY), in = shellQuote(scene.string());
  const std::string small = "MOTIONTF_OPENCL_MEMORY_MB=0.05 ", broken = "MOTIONTF_OPENCL_BUILD_OPTIONS=-Dfloat=no_such_type ";
  for (const std::string& env : {small, broken}) {
    SCOPED_TRACE(env);
    const auto flowOut = dir.path / ("flow-" + std::to_string(env.size()));
    const auto [rc, out] = runCommand(env + bin + " flow " + in + " --no-cache --out " + shellQuote(flowOut.string()) + " 2>/dev/null");
    EXPECT_EQ(rc, 0) << out;
    EXPECT_NE(out.find("CPU reference (the OpenCL device failed)"), std::string::npos) << out;
    EXPECT_NE(out.find(env == small ? "is out of memory" : "could not be built"), std::string::npos) << out;
    EXPECT_NE(out.find("The CPU reference computed the motion instead."), std::string::npos) << out;
    EXPECT_TRUE(std::filesystem::exists(flowOut / "displacement_t03.mha"));

    const auto png = dir.path / "frame.png";
    const auto [rrc, rout] = runCommand("MOTIONTF_CACHE_DIR=" + shellQuote((dir.path / "cache").string()) + " " + env + bin + " render " + in +
                                        " --size 64 64 --out " + shellQuote(png.string()) + " 2>&1");
    // The frame is made all the same, by the CPU reference, and the reason is said.
    EXPECT_EQ(rrc, 0) << rout;
    EXPECT_NE(rout.find(env == small ? "the OpenCL device" : "could not be built"), std::string::npos) << rout;
    EXPECT_NE(rout.find("; the CPU reference made the frames instead."), std::string::npos) << rout;
    EXPECT_NE(rout.find("(double-precision reference)"), std::string::npos) << rout;
    EXPECT_TRUE(std::filesystem::exists(png));
    const auto loop = dir.path / ("loop-" + std::to_string(env.size()) + ".mp4");
    const auto [erc, eout] = runCommand("MOTIONTF_CACHE_DIR=" + shellQuote((dir.path / "cache").string()) + " " + env + bin + " export " + in +
                                        " --design fig3a-intensity --size 64 64 --out " + shellQuote(loop.string()) + " 2>&1");
    EXPECT_EQ(erc, 0) << eout;
    EXPECT_NE(eout.find("; the CPU reference made the frames instead."), std::string::npos) << eout;
    EXPECT_TRUE(std::filesystem::exists(loop));
  }
}
