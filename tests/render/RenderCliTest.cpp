// motiontf render end to end: a scene in, a PNG out, read back by OpenCV
// (a reader no one here wrote); the motion buffer as MetaImage; bad input
// refused in one sentence with exit status 2 and no file left behind.
#include "OpenCLContext.h"
#include "TestData.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <fstream>

using namespace motiontf::test;

TEST(RenderCli, WritesAPngOfADesignAndItsMotionBuffer) {
  ScratchDir dir;
  const auto scene = dir.path / "small.json";
  std::ofstream(scene) << R"({"version":1,"grid":{"size":[96,96,10],"spacingMm":[2.8,2.8,8],"phases":5},"anatomy":{"leftVentricle":{}}})";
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
  EXPECT_EQ(body, 200u * 120u * 2u * 4u);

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
  std::ofstream(scene) << R"({"version":1,"grid":{"size":[96,96,10],"spacingMm":[2.8,2.8,8],"phases":5},"anatomy":{"leftVentricle":{}},"effects":[{"type":"ricianNoise","snr":20}]})";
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
  auto [rc3, out3] = runCommand(base + "--cine " + shellQuote((dir.path / "x").string()) + " --out " + shellQuote((dir.path / "y.png").string()) + " 2>&1");
  EXPECT_EQ(rc3, 2);
  EXPECT_NE(out3.find("either --out"), std::string::npos) << out3;
}

// A device forced small (MOTIONTF_OPENCL_MEMORY_MB) or unable to build kernels
// (MOTIONTF_OPENCL_BUILD_OPTIONS makes every build fail in the compiler):
// motion falls back to the CPU reference and says why; a render that needs
// the device stops with one sentence and writes nothing. Never a crash.
TEST(RenderCli, OpenCLAllocationAndBuildFailuresAreReportedNeverCrash) {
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
    EXPECT_EQ(rrc, 1) << rout;  // a failure, not a crash (that would be 128 + its signal)
    std::string last = rout.substr(0, rout.find_last_not_of('\n') + 1);
    last = last.substr(last.find_last_of('\n') + 1);
    EXPECT_EQ(last.rfind("motiontf: the OpenCL ", 0), 0u) << rout;
    EXPECT_EQ(last.back(), '.') << last;
    EXPECT_FALSE(std::filesystem::exists(png));
  }
}
