// Exported loops, opened by tools no one here wrote: ffprobe (codec, frame
// count, size, rate), dciodvfy and dcmdump (the DICOM secondary capture),
// OpenCV (PNG frames equal the frame pipeline's, byte for byte), and the
// animated PNG's own chunks (frame count, delays, endless loop). A real
// series whose headers carry a patient name, ID and birth date leaves none
// of them in any exported byte. SIGKILL mid-export leaves the previous file
// intact; Ctrl-C leaves nothing behind.
#include "FramePipeline.h"
#include "MotionCache.h"
#include "SecondaryCapture.h"
#include "StudyInput.h"
#include "TestData.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <QGuiApplication>

#include <chrono>
#include <fstream>
#include <sstream>
#include <thread>

namespace fs = std::filesystem;
using namespace motiontf;
using test::runCommand;
using test::shellQuote;

namespace {

const std::string kBin = MOTIONTF_BINARY;

std::string exportCmd(const std::string& args) { return shellQuote(kBin) + " export " + args + " 2>&1"; }

std::string probe(const fs::path& f, const std::string& entries) {
  return runCommand("ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=" + entries + " -of default=nw=1 " + shellQuote(f.string())).second;
}

std::string bytesOf(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::uint32_t be32(const std::string& s, std::size_t at) {
  return (std::uint32_t(std::uint8_t(s[at])) << 24) | (std::uint32_t(std::uint8_t(s[at + 1])) << 16) | (std::uint32_t(std::uint8_t(s[at + 2])) << 8) |
         std::uint32_t(std::uint8_t(s[at + 3]));
}

} // namespace

TEST(Export, VideoFilesAreWhatFfprobeSays) {
  test::ScratchDir dir;
  const auto mp4 = dir.path / "loop.mp4", webm = dir.path / "loop.webm";
  auto [rc, out] = runCommand(exportCmd("clean --design fig8c-motion-times-intensity --design fig3a-intensity --out " + shellQuote(mp4.string()) +
                                        " --size 640 360 --beats 2 --fps 12.5"));
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("Exported 50 frames"), std::string::npos) << out;
  const std::string p = probe(mp4, "codec_name,width,height,pix_fmt,r_frame_rate,nb_read_frames");
  EXPECT_NE(p.find("codec_name=h264"), std::string::npos) << p;
  EXPECT_NE(p.find("width=640"), std::string::npos) << p;
  EXPECT_NE(p.find("height=360"), std::string::npos) << p;
  EXPECT_NE(p.find("pix_fmt=yuv420p"), std::string::npos) << p;
  EXPECT_NE(p.find("r_frame_rate=25/2"), std::string::npos) << p;
  EXPECT_NE(p.find("nb_read_frames=50"), std::string::npos) << p;
  // Odd sizes are padded to what yuv420p takes, never cropped; real time from the R-R interval.
  std::tie(rc, out) = runCommand(exportCmd("clean --design fig3a-intensity --out " + shellQuote(webm.string()) + " --size 321 241 --no-chain"));
  ASSERT_EQ(rc, 0) << out;
  const std::string w = probe(webm, "codec_name,width,height,pix_fmt,r_frame_rate,nb_read_frames");
  EXPECT_NE(w.find("codec_name=vp9"), std::string::npos) << w;
  EXPECT_NE(w.find("width=322"), std::string::npos) << w;
  EXPECT_NE(w.find("height=242"), std::string::npos) << w;
  EXPECT_NE(w.find("pix_fmt=yuv420p"), std::string::npos) << w;
  EXPECT_NE(w.find("r_frame_rate=125/4"), std::string::npos) << w << " (25 phases over the 800 ms R-R interval)";
  EXPECT_NE(w.find("nb_read_frames=25"), std::string::npos) << w;
}

// The videos show the frames the PNG export writes (which are the
// pipeline's, below): a frame decoded by ffmpeg, against the same frame as
// PNG, within what the codec's loss allows (36 dB here; the phases beside it
// give 27-31 dB); the padding of an odd size is
// black, the picture neither cropped nor scaled.
TEST(Export, VideoFramesShowThePipelinesFrames) {
  test::ScratchDir dir;
  const std::string loop = "clean --design fig8c-motion-times-intensity --design fig3a-intensity --size 321 241 --no-chain --out ";
  auto [rc, out] = runCommand(exportCmd(loop + shellQuote((dir.path / "frames").string())));
  ASSERT_EQ(rc, 0) << out;
  const cv::Mat png = cv::imread((dir.path / "frames" / "frame_0004.png").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(png.empty());
  ASSERT_EQ(png.cols, 321);
  ASSERT_EQ(png.rows, 241);
  double lit = 0;
  for (int y = 0; y < png.rows; ++y)
    for (int x = 0; x < png.cols; ++x) lit += png.at<cv::Vec3b>(y, x)[1] > 40;
  ASSERT_GT(lit, 2000) << "the PNG frame shows almost nothing";
  for (const auto& [ext, bar] : {std::pair{std::string(".mp4"), 34.0}, std::pair{std::string(".webm"), 34.0}}) {
    const fs::path video = dir.path / ("loop" + ext), still = dir.path / ("frame4" + ext + ".png");
    std::tie(rc, out) = runCommand(exportCmd(loop + shellQuote(video.string())));
    ASSERT_EQ(rc, 0) << out;
    std::tie(rc, out) = runCommand("ffmpeg -v error -i " + shellQuote(video.string()) + " -vf \"select=eq(n\\,4)\" -vsync 0 -frames:v 1 " +
                                   shellQuote(still.string()) + " 2>&1");
    ASSERT_EQ(rc, 0) << out;
    const cv::Mat decoded = cv::imread(still.string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(decoded.empty()) << ext;
    ASSERT_EQ(decoded.cols, 322) << ext;
    ASSERT_EQ(decoded.rows, 242) << ext;
    double se = 0, padding = 0;
    for (int y = 0; y < 241; ++y)
      for (int x = 0; x < 321; ++x)
        for (int c = 0; c < 3; ++c) {
          const double d = double(decoded.at<cv::Vec3b>(y, x)[c]) - double(png.at<cv::Vec3b>(y, x)[c]);
          se += d * d;
        }
    for (int y = 0; y < 242; ++y) padding = std::max(padding, double(decoded.at<cv::Vec3b>(y, 321)[1]));
    const double psnr = 10 * std::log10(255.0 * 255.0 * 3 * 321 * 241 / std::max(se, 1e-9));
    std::printf("%s frame 4 against the PNG frame: %.1f dB; brightest green of the padding column %.0f\n", ext.c_str(), psnr, padding);
    EXPECT_GE(psnr, bar) << ext;
    EXPECT_LT(padding, 40) << ext << ": the padding column is not black";
  }
}

TEST(Export, TheBrowserLoopHasItsFramesDelaysAndLoopsForEver) {
  test::ScratchDir dir;
  const auto apng = dir.path / "loop.apng";
  auto [rc, out] = runCommand(exportCmd("clean --design fig3a-intensity --out " + shellQuote(apng.string()) + " --size 200 150 --slowdown 2"));
  ASSERT_EQ(rc, 0) << out;
  const std::string s = bytesOf(apng);
  ASSERT_EQ(s.substr(1, 3), "PNG");
  std::size_t frames = 0, delays = 0;
  std::uint32_t numFrames = 0, plays = 99;
  for (std::size_t at = 8; at + 12 <= s.size();) {
    const std::uint32_t len = be32(s, at);
    const std::string type = s.substr(at + 4, 4);
    if (type == "acTL") numFrames = be32(s, at + 8), plays = be32(s, at + 12);
    if (type == "fcTL") {
      ++frames;
      const int num = (std::uint8_t(s[at + 28]) << 8) | std::uint8_t(s[at + 29]), den = (std::uint8_t(s[at + 30]) << 8) | std::uint8_t(s[at + 31]);
      // Real time slowed down twice: 25 phases over 800 ms -> 64 ms a frame.
      if (den > 0 && std::abs(double(num) / den - 0.064) < 1e-3) ++delays;
    }
    at += 12 + len;
  }
  EXPECT_EQ(numFrames, 25u);
  EXPECT_EQ(frames, 25u);
  EXPECT_EQ(delays, 25u);
  EXPECT_EQ(plays, 0u) << "0: the loop plays for ever";
}

TEST(Export, PngFramesAreThePipelinesFramesByteForByte) {
  test::ScratchDir dir;
  const auto folder = dir.path / "frames";
  auto [rc, out] = runCommand(exportCmd("clean --design fig8c-motion-times-intensity --out " + shellQuote(folder.string()) + " --size 160 120 --hide all"));
  ASSERT_EQ(rc, 0) << out;
  // The same frames from the pipeline, here.
  auto in = std::make_shared<gui::LoadedInput>(gui::loadStudyOrScene("clean"));
  auto study = std::make_shared<render::StudyInputs>(in->cine, in);
  auto motion = std::make_shared<flow::MotionResult>(flow::cachedMotion(in->cine, flow::FlowParams{}));
  study->setMotion(std::shared_ptr<const MotionField4D>(motion, &motion->field));
  render::FramePipeline pipeline(study);
  const render::View view{tf::preset("fig8c-motion-times-intensity"), render::orbitCamera(study->grid(), 160, 120, 30, 25), {}};
  for (std::size_t t = 0; t < 25; t += 6) {
    char name[32];
    std::snprintf(name, sizeof name, "frame_%04zu.png", t);
    const cv::Mat img = cv::imread((folder / name).string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(img.empty()) << name;
    ASSERT_EQ(img.cols, 160);
    ASSERT_EQ(img.rows, 120);
    const render::ComposedFrame f = pipeline.frame(view, t);
    EXPECT_EQ(f.history, 4);
    std::size_t differ = 0;
    for (int y = 0; y < 120; ++y)
      for (int x = 0; x < 160; ++x)
        for (int c = 0; c < 3; ++c) differ += img.at<cv::Vec3b>(y, x)[2 - c] != f.rgb[3 * (std::size_t(y) * 160 + std::size_t(x)) + std::size_t(c)];
    EXPECT_EQ(differ, 0u) << name;
  }
  EXPECT_FALSE(fs::exists(dir.path / "frames" / "frame_0025.png"));
}

TEST(Export, TheDicomSecondaryCapturePassesDciodvfyAndCarriesNoIdentity) {
  test::ScratchDir dir;
  const auto dcm = dir.path / "loop.dcm";
  auto [rc, out] = runCommand(exportCmd("clean --design fig3a-intensity --out " + shellQuote(dcm.string()) + " --size 256 192 --note 'for the talk'"));
  ASSERT_EQ(rc, 0) << out;
  const auto [vrc, v] = runCommand("dciodvfy " + shellQuote(dcm.string()) + " 2>&1");
  EXPECT_EQ(v.find("Error"), std::string::npos) << v;
  EXPECT_NE(v.find("MultiframeTrueColorSCImage"), std::string::npos) << v;
  const std::string d = runCommand(std::string(MOTIONTF_DCMDUMP) + " +P 0008,0016 +P 0012,0062 +P 0028,0008 +P 0028,0009 +P 0018,1063 +P 0008,0064 +P 0028,0301 +P 0028,0004 " +
                                   shellQuote(dcm.string()) + " 2>&1")
                            .second;
  EXPECT_NE(d.find("=MultiframeTrueColorSecondaryCaptureImageStorage"), std::string::npos) << d << " (1.2.840.10008.5.1.4.1.1.7.4)";
  EXPECT_NE(d.find("[YES]"), std::string::npos) << d;
  EXPECT_NE(d.find("[25]"), std::string::npos) << d << " (frames)";
  EXPECT_NE(d.find("(0028,0009) AT (0018,1063)"), std::string::npos) << d << " (the increment pointer names Frame Time)";
  EXPECT_NE(d.find("[WSD]"), std::string::npos) << d;
  EXPECT_NE(d.find("[RGB]"), std::string::npos) << d;
  const std::string all = runCommand(std::string(MOTIONTF_DCMDUMP) + " " + shellQuote(dcm.string()) + " 2>&1").second;
  for (const char* gone : {"(0010,0030) DA [", "(0008,0020) DA [", "(0008,0050) SH [", "(0008,0080)", "(0008,0090) PN ["}) EXPECT_EQ(all.find(gone), std::string::npos) << gone;
  // The de-identification method whole: an LO holds 64 characters, and DCMTK cuts what is longer.
  EXPECT_NE(all.find("[" + dicom::SecondaryCaptureInfo{}.deidentificationMethod + "]"), std::string::npos) << all;
}

TEST(Export, ARealSeriesIdentityLeavesNoByteInAnyFormat) {
  const auto src = test::sunnybrook("SCD0000101");
  if (!fs::exists(src)) GTEST_SKIP() << "real data not found under ../shared/data";
  test::ScratchDir dir;
  const auto copy = dir.path / "study";
  fs::copy(src, copy, fs::copy_options::recursive);
  // Headers that name the patient: unique strings to look for afterwards.
  const auto [mrc, m] = runCommand("find " + shellQuote(copy.string()) +
                                   " -type f -exec dcmodify -nb -i '(0010,0010)=QXNAME^SECRET' -i '(0010,0020)=QXID7731' -i '(0010,0030)=19230405' {} + 2>&1");
  ASSERT_EQ(mrc, 0) << m;
  ASSERT_NE(runCommand(std::string(MOTIONTF_DCMDUMP) + " +P 0010,0020 " + shellQuote((copy / "1.dcm").string()) + " 2>&1").second.find("QXID7731"), std::string::npos);
  for (const char* name : {"loop.mp4", "loop.webm", "loop.apng", "loop.dcm", "frames"}) {
    const auto target = dir.path / name;
    const auto [rc, out] = runCommand(exportCmd(shellQuote(copy.string()) + " --design fig8c-motion-times-intensity --out " + shellQuote(target.string()) +
                                                " --size 160 160 --note 'identity check'"));
    ASSERT_EQ(rc, 0) << name << ": " << out;
    for (const char* secret : {"QXNAME", "SECRET", "QXID7731", "19230405", "SCD0000101"}) EXPECT_EQ(out.find(secret), std::string::npos) << "printed: " << secret;
    std::vector<fs::path> files;
    if (fs::is_directory(target))
      for (const auto& e : fs::directory_iterator(target)) files.push_back(e.path());
    else
      files.push_back(target);
    for (const auto& f : files) {
      const std::string bytes = bytesOf(f);
      for (const char* secret : {"QXNAME", "SECRET", "QXID7731", "19230405", "SCD0000101"}) EXPECT_EQ(bytes.find(secret), std::string::npos) << f << " holds " << secret;
    }
  }
}

// Waits (up to a minute) for an export's partial loop.webm in `dir`.
bool waitForPartial(const fs::path& dir) {
  for (int i = 0; i < 1200; ++i) {
    for (const auto& e : fs::directory_iterator(dir))
      if (e.path().filename().string().find(".loop.webm.partial-") == 0) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

// A background export that a failed assertion would leave running: killed
// (with its children) when the scope ends, unless it was reaped already.
struct KilledOnExit {
  std::string pid;
  ~KilledOnExit() {
    if (!pid.empty()) runCommand("pkill -KILL -P " + pid + " 2>/dev/null; kill -9 " + pid + " 2>/dev/null");
  }
};

TEST(Export, AKilledExportLeavesThePreviousFileAndCancelLeavesNothing) {
  test::ScratchDir dir, logDir;  // the log beside, not among what the export leaves
  const auto target = dir.path / "loop.webm";
  std::ofstream(target) << "the previous loop";
  // Long enough to be killed in the middle: four beats at 640 x 640.
  const std::string run = exportCmd("clean --design fig3a-intensity --out " + shellQuote(target.string()) + " --size 640 640 --beats 4");
  const std::string bare = run.substr(0, run.size() - 5);  // without " 2>&1": the background job must not hold our pipe
  // Killed (SIGKILL) at three points of its writing: each time the previous loop stays.
  for (int delayMs : {0, 300, 1000}) {
    SCOPED_TRACE("killed " + std::to_string(delayMs) + " ms after it began writing");
    const auto [prc, pid] = runCommand(bare + " > /dev/null 2>&1 & echo $!");
    ASSERT_EQ(prc, 0);
    KilledOnExit guard{pid};
    ASSERT_TRUE(waitForPartial(dir.path)) << "the export never began writing";
    std::this_thread::sleep_for(std::chrono::milliseconds(delayMs));
    guard.pid.clear();
    if (runCommand("kill -9 " + pid + " 2>/dev/null").first != 0) {
      // A machine fast enough to finish first: the new loop replaced the old whole, never a part.
      EXPECT_EQ(runCommand("ffprobe -v error " + shellQuote(target.string()) + " > /dev/null 2>&1").first, 0);
      std::ofstream(target) << "the previous loop";
      continue;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    EXPECT_EQ(bytesOf(target), "the previous loop");
    for (const auto& e : fs::directory_iterator(dir.path))
      if (e.path() != target) fs::remove_all(e.path());
  }
  // Ctrl-C (SIGINT): the export stops, says so, and removes what it had written.
  // The interrupt comes once the export has begun writing, however fast the machine is.
  const fs::path log = logDir.path / "interrupted.log";
  const auto [irc, ipid] = runCommand("(" + bare + " > " + shellQuote(log.string()) + " 2>&1; echo rc=$? >> " + shellQuote(log.string()) +
                                      ") > /dev/null 2>&1 & echo $!");
  ASSERT_EQ(irc, 0);
  KilledOnExit guard{ipid};
  ASSERT_TRUE(waitForPartial(dir.path)) << "the second export never began writing";
  runCommand("pkill -INT -P " + ipid);  // the export, child of the subshell
  std::string out;
  for (int i = 0; i < 600 && out.find("rc=") == std::string::npos; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    out = bytesOf(log);
  }
  fs::remove(log);
  if (out.find("rc=") != std::string::npos) guard.pid.clear();  // it ended: nothing to kill
  EXPECT_NE(out.find("rc=130"), std::string::npos) << out;
  EXPECT_NE(out.find("cancelled"), std::string::npos) << out;
  EXPECT_EQ(bytesOf(target), "the previous loop");
  std::size_t left = 0;
  for (const auto& e : fs::directory_iterator(dir.path)) left += e.path() != target;
  EXPECT_EQ(left, 0u) << "a cancelled export leaves nothing behind";
}

TEST(Export, BadRequestsAreRefusedInOneSentence) {
  test::ScratchDir dir;
  auto [rc, out] = runCommand(exportCmd("clean --design fig3a-intensity --out " + shellQuote((dir.path / "loop.avi").string())));
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("unknown format '.avi'"), std::string::npos) << out;
  std::tie(rc, out) = runCommand(exportCmd("clean --design fig3a-intensity --design fig3c-motion --design fig3a-intensity --out " + shellQuote((dir.path / "l.mp4").string())));
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("give 1, 2 or 4 designs"), std::string::npos) << out;
  // Refused before any work, also for root: a folder that is a file, and one that is missing.
  { std::ofstream(dir.path / "afile") << "x"; }
  std::tie(rc, out) = runCommand(exportCmd("clean --design fig3a-intensity --no-chain --out " + shellQuote((dir.path / "afile" / "l.mp4").string())));
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("afile is a file, not a folder"), std::string::npos) << out;
  EXPECT_EQ(out.find("phantom"), std::string::npos) << out << " (refused only after the study was made)";
  std::tie(rc, out) = runCommand(exportCmd("clean --design fig3a-intensity --no-chain --out " + shellQuote((dir.path / "nowhere" / "l.mp4").string())));
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("nowhere does not exist"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(dir.path / "nowhere"));
  fs::create_directories(dir.path / "ro");
  fs::permissions(dir.path / "ro", fs::perms::owner_read | fs::perms::owner_exec);
  if (runCommand("touch " + shellQuote((dir.path / "ro" / "probe").string()) + " 2>/dev/null").first != 0) {  // not root
    std::tie(rc, out) = runCommand(exportCmd("clean --design fig3a-intensity --no-chain --out " + shellQuote((dir.path / "ro" / "l.mp4").string())));
    EXPECT_EQ(rc, 2) << out;
    EXPECT_NE(out.find("not writable"), std::string::npos) << out;
  }
  fs::permissions(dir.path / "ro", fs::perms::owner_all);
  // Frame rates: 0.1 to 240, or real time; none for DICOM, whose frame times are the acquisition's.
  for (const char* fps : {"0.0001", "-2", "241"}) {
    std::tie(rc, out) = runCommand(exportCmd(std::string("clean --design fig3a-intensity --no-chain --fps ") + fps + " --out " + shellQuote((dir.path / "r.mp4").string())));
    EXPECT_EQ(rc, 2) << fps << ": " << out;
    EXPECT_NE(out.find("the frame rate must be 0.1 to 240 frames per second"), std::string::npos) << fps << ": " << out;
  }
  std::tie(rc, out) = runCommand(exportCmd("clean --design fig3a-intensity --no-chain --fps 2 --out " + shellQuote((dir.path / "r.dcm").string())));
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("keeps the acquisition's own frame times"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(dir.path / "r.dcm"));
}

int main(int argc, char** argv) {
  qputenv("QT_QPA_PLATFORM", "offscreen");
  QGuiApplication app(argc, argv);
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}

// A loop that cannot be made here is refused before any motion or frame, in
// one sentence naming the file: frames past the memory a study may take
// (the limit set small), and a DICOM loop past one object's 4 GiB.
TEST(Export, ALoopThatCannotFitIsRefusedBeforeAnyWork) {
  motiontf::test::ScratchDir dir;
  const fs::path mp4 = dir.path / "big.mp4", dcm = dir.path / "long.dcm";
  auto [rc, out] = runCommand("MOTIONTF_MEMORY_LIMIT_MB=300 " + exportCmd("clean --design fig8c-motion-times-intensity --out " + shellQuote(mp4.string()) + " --size 1920 1080"));
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find(mp4.string() + ": a 1920 x 1080 loop of 25 phases needs about 3.2 GiB for its frames, more than the 0.3 GiB a study may take here"), std::string::npos) << out;
  EXPECT_EQ(out.find("motion:"), std::string::npos) << "refused only after the motion: " << out;
  EXPECT_EQ(out.find("frame 1 of"), std::string::npos) << out;
  std::tie(rc, out) = runCommand(exportCmd("clean --design fig3a-intensity --out " + shellQuote(dcm.string()) + " --size 1920 1080 --beats 30 --no-chain"));
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("750 frames of 1920 x 1080 are 4.3 GiB, too large for one DICOM object (4 GiB)"), std::string::npos) << out;
  EXPECT_EQ(out.find("frame 1 of"), std::string::npos) << out;
  EXPECT_TRUE(fs::is_empty(dir.path));  // no file, no temporary
}
