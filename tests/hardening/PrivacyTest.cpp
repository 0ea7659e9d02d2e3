// The privacy sweep: every command runs on a study whose headers carry a known
// patient name, ID and birth date (in the patient module, and repeated in the
// descriptions), with its home, settings, cache and logs in a scratch folder.
// Afterwards every byte written there - outputs, the motion cache, the
// window's settings and recent list, the saved session, each command's
// stdout and stderr - is read, and none of those strings may appear.
#include "ImportError.h"
#include "StudyInput.h"
#include "StudyReference.h"
#include "SyntheticSeries.h"
#include "TestData.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dctk.h>
#include <gtest/gtest.h>

#include <tuple>

#include <fstream>

namespace fs = std::filesystem;
using namespace motiontf;
using motiontf::test::runCommand;
using motiontf::test::ScratchDir;

namespace {

const char* kSecrets[] = {"QXNAME", "SECRETT", "QXID7731", "19230405", "1923-04-05"};

std::string quoted(const fs::path& p) { return "'" + p.string() + "'"; }

std::string bytesOf(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

} // namespace

TEST(Privacy, NoCommandWritesTheNameIdOrBirthDateAnywhere) {
  ScratchDir dir;
  const fs::path study = dir.path / "input" / "study";
  const auto written = dicom::writeCineSeries(test::makeSyntheticCine(), study);
  for (const auto& f : written.files)
    test::editDicomFile(f, [](DcmDataset& d) {
      d.putAndInsertString(DCM_PatientName, "QXNAME^SECRETT");
      d.putAndInsertString(DCM_PatientID, "QXID7731");
      d.putAndInsertString(DCM_PatientBirthDate, "19230405");
      d.putAndInsertString(DCM_SeriesDescription, "cine QXNAME SECRETT");
      d.putAndInsertString(DCM_StudyDescription, "QXID7731 follow-up");
      d.putAndInsertString(DCM_PatientComments, "born 1923-04-05");
    });

  // The search below finds what is there: every string is in the study's own files.
  for (const char* secret : kSecrets) EXPECT_NE(bytesOf(written.files[0]).find(secret), std::string::npos) << secret;

  // Where everything the program keeps goes: a home of its own.
  const fs::path home = dir.path / "home", out = dir.path / "out", logs = dir.path / "logs";
  fs::create_directories(home / "run");
  fs::permissions(home / "run", fs::perms::owner_all);
  fs::create_directories(out);
  fs::create_directories(logs);
  const std::string env = "HOME=" + quoted(home) + " XDG_CONFIG_HOME=" + quoted(home / ".config") + " XDG_CACHE_HOME=" +
                          quoted(home / ".cache") + " XDG_DATA_HOME=" + quoted(home / ".local/share") + " XDG_RUNTIME_DIR=" +
                          quoted(home / "run") + " POCL_CACHE_DIR=" + quoted(dir.path / "pocl") + " env -u MOTIONTF_CACHE_DIR ";
  // A copy named by the patient ID, as research folders often are: the
  // cohort commands must withhold that name too.
  const fs::path namedById = dir.path / "input" / "QXID7731-cine";
  fs::copy(study, namedById, fs::copy_options::recursive);
  const std::string bin = std::string(MOTIONTF_BINARY), in = quoted(study);
  const std::vector<std::pair<std::string, std::string>> commands = {
      {"info", bin + " info " + in},
      {"info-json", bin + " info --json --load " + in},
      {"flow", bin + " flow " + in + " --out " + quoted(out / "flow")},
      {"render", bin + " render " + in + " --phase 2 --design fig8c-motion-times-intensity --size 96 96 --out " + quoted(out / "frame.png") +
                     " --motion-out " + quoted(out / "motion.mha")},
      {"cine", bin + " render " + in + " --design fig3a-intensity --size 96 96 --cine " + quoted(out / "cine")},
      {"export-mp4", bin + " export " + in + " --design fig3a-intensity --size 96 96 --out " + quoted(out / "loop.mp4")},
      {"export-apng", bin + " export " + in + " --design fig3c-motion --design fig3a-intensity --size 96 96 --out " + quoted(out / "loop.apng")},
      {"export-dcm", bin + " export " + in + " --design fig3a-intensity --size 96 96 --out " + quoted(out / "loop.dcm")},
      {"export-frames", bin + " export " + in + " --design fig3a-intensity --size 96 96 --note 'for the group' --out " + quoted(out / "frames")},
      {"process", bin + " process " + quoted(namedById) + " --design fig3a-intensity --size 96 96 --out " + quoted(out / "process")},
      {"batch", bin + " batch " + quoted(dir.path / "input") + " --design fig3a-intensity --size 96 96 --out " + quoted(out / "cohort")},
      // The window: it opens the study (adding it to the recent list in its
      // settings), saves a session and a screenshot once everything is shown.
      {"window", std::string(MOTIONTF_XVFB_RUN) + " -a -s '-screen 0 1280x1024x24' " + bin + " " + in +
                     " --quit-when-ready --quit-after-ms 240000 --save-session " + quoted(out / "study.session.json") +
                     " --screenshot " + quoted(out / "window.png")},
  };
  for (const auto& [name, command] : commands) {
    const fs::path log = logs / (name + ".log");
    const auto [rc, output] = runCommand(env + command + " > " + quoted(log) + " 2>&1; echo $?");
    EXPECT_EQ(output, "0\n") << name << " failed:\n" << bytesOf(log);
  }
  // A study that fails, in a folder of files whose own folder is named by the
  // patient ID (one file missing): the reason in its summary names the files
  // it refused, which must not carry the ID.
  const fs::path broken = dir.path / "input-broken" / "study" / "QXID7731";
  fs::create_directories(broken);
  for (std::size_t i = 0; i < written.files.size(); ++i)
    if (i != 3) fs::copy_file(written.files[i], broken / ("QXID7731_" + written.files[i].filename().string()));
  // And one file cut short, which the scan refuses by name.
  const fs::path cut = broken / ("QXID7731_" + written.files[5].filename().string());
  fs::resize_file(cut, fs::file_size(cut) / 2);
  const std::string brokenIn = quoted(broken.parent_path());
  // A study whose every file is cut short, in a folder named by the ID: no
  // series is left to tell whose it is but the damaged files themselves,
  // past a note that is refused first and tells nothing.
  const fs::path allCut = dir.path / "input-cut" / "QXID7731";
  fs::create_directories(allCut);
  std::ofstream(allCut / "00README.txt") << "scanned on the old scanner\n";
  for (std::size_t i = 0; i < 3; ++i) {
    const fs::path f = allCut / written.files[i].filename();
    fs::copy_file(written.files[i], f);
    fs::resize_file(f, fs::file_size(f) / 2);
  }
  for (const auto& [name, command, expected] : std::vector<std::tuple<std::string, std::string, std::string>>{
           {"process-broken", bin + " process " + quoted(broken.parent_path()) + " --design fig3a-intensity --size 96 96 --out " + quoted(out / "broken"), "2\n"},
           {"batch-broken", bin + " batch " + quoted(dir.path / "input-broken") + " --design fig3a-intensity --size 96 96 --out " + quoted(out / "cohort-broken"),
            "1\n"},
           // Each command that says why the study was refused names those files.
           {"info-broken", bin + " info " + brokenIn, "0\n"},
           {"info-json-broken", bin + " info --json " + brokenIn, "0\n"},
           {"info-load-broken", bin + " info --load " + brokenIn, "2\n"},
           {"render-broken", bin + " render " + brokenIn + " --size 96 96 --out " + quoted(out / "broken.png"), "2\n"},
           {"flow-broken", bin + " flow " + brokenIn + " --out " + quoted(out / "broken-flow"), "2\n"},
           {"export-broken", bin + " export " + brokenIn + " --design fig3a-intensity --size 96 96 --out " + quoted(out / "broken.mp4"), "2\n"},
           {"render-cut", bin + " render " + quoted(allCut) + " --size 96 96 --out " + quoted(out / "cut.png"), "2\n"},
           {"process-cut", bin + " process " + quoted(allCut) + " --design fig3a-intensity --size 96 96 --out " + quoted(out / "cut"), "2\n"}}) {
    const fs::path log = logs / (name + ".log");
    const auto [rc, output] = runCommand(env + command + " > " + quoted(log) + " 2>&1; echo $?");
    EXPECT_EQ(output, expected) << name << ":\n" << bytesOf(log);
  }
  for (const char* name : {"info-broken", "info-json-broken", "info-load-broken", "render-broken", "flow-broken", "export-broken"})
    EXPECT_NE(bytesOf(logs / (std::string(name) + ".log")).find("(withheld)/(withheld)"), std::string::npos)
        << name << " does not name the refused files:\n" << bytesOf(logs / (std::string(name) + ".log"));
  EXPECT_NE(bytesOf(logs / "render-cut.log").find("input-cut/(withheld)/"), std::string::npos) << bytesOf(logs / "render-cut.log");
  ASSERT_TRUE(fs::exists(out / "broken" / "summary.json"));
  EXPECT_NE(bytesOf(out / "broken" / "summary.json").find("(withheld)"), std::string::npos) << bytesOf(out / "broken" / "summary.json");

  // The window did write its recent list, and the session names the study.
  bool sawSettings = false;
  for (const auto& e : fs::recursive_directory_iterator(home / ".config"))
    sawSettings = sawSettings || (e.is_regular_file() && bytesOf(e.path()).find("recent") != std::string::npos);
  EXPECT_TRUE(sawSettings) << "the window's settings (recent studies) were not written under " << home / ".config";
  ASSERT_TRUE(fs::exists(out / "study.session.json"));
  EXPECT_NE(bytesOf(out / "study.session.json").find("study"), std::string::npos);
  ASSERT_TRUE(fs::exists(home / ".cache" / "motiontf" / "motion")) << "the motion cache was not under the scratch home";

  std::size_t files = 0, bytes = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir.path)) {
    if (!e.is_regular_file()) continue;
    const auto rel = e.path().lexically_relative(dir.path);
    if (*rel.begin() == "input" || *rel.begin() == "input-broken" || *rel.begin() == "input-cut" || *rel.begin() == "pocl") continue;  // the studies themselves, and PoCL's kernel binaries
    const std::string content = bytesOf(e.path());
    ++files, bytes += content.size();
    for (const char* secret : kSecrets) {
      EXPECT_EQ(content.find(secret), std::string::npos) << rel << " holds " << secret;
      EXPECT_EQ(rel.string().find(secret), std::string::npos) << "a file is named with " << secret << ": " << rel;
    }
  }
  EXPECT_GT(files, 40u);
  std::printf("swept %zu files, %zu bytes\n", files, bytes);
}

// A short-axis stack stored one series per slice, its series in one folder
// or each in a folder of its own, under a folder named by the patient ID
// (SCD0000101's is), given with or without a trailing slash: it loads as one
// stack, and is remembered without the folder's name and found again as the
// whole stack, not as one slice.
TEST(Privacy, AStackOfSeriesIsRememberedWithoutThePatientsFolder) {
  const fs::path src = motiontf::test::sunnybrook("SCD0000101");
  MOTIONTF_REQUIRE_PATH(src);
  for (const bool folderPerSeries : {true, false})
    for (const bool slash : {false, true}) {
      SCOPED_TRACE(std::string(folderPerSeries ? "a folder per series" : "one folder") + (slash ? ", given with a trailing slash" : ""));
      ScratchDir tmp;
      const fs::path study = tmp.path / "SCD0000101";
      ASSERT_EQ(motiontf::test::copyAsSeriesPerSlice(src, study, folderPerSeries).size(), 12u);
      const std::string given = study.string() + (slash ? "/" : "");
      const gui::LoadedInput in = gui::loadStudyOrScene(given);
      EXPECT_EQ(in.cine.geometry().size[2], 12u);
      for (const auto& w : in.cine.warnings) EXPECT_EQ(w.find("cine series"), std::string::npos) << w;  // its members are not others
      ASSERT_TRUE(in.scan);
      const std::string remembered = gui::rememberedStudy(given, &*in.scan);
      EXPECT_EQ(remembered.find("SCD0000101"), std::string::npos) << remembered;
      EXPECT_NE(remembered.find(folderPerSeries ? ";up=1;" : ";up=0;"), std::string::npos) << remembered;
      EXPECT_EQ(gui::studyReferenceFolder(remembered), tmp.path.string());
      {
        const gui::LoadedInput again = gui::loadStudyOrScene(remembered);
        EXPECT_EQ(again.cine.geometry().size, in.cine.geometry().size);
        EXPECT_TRUE(fs::equivalent(again.source, study)) << again.source;
      }
      // Another series of the same study beside it, met first by the search
      // ("0-lax" sorts before the patient's folder): the stack is still the
      // one found.
      const fs::path lax = tmp.path / "0-lax";
      fs::create_directories(lax);
      char uid[100];
      const std::string laxSeries = dcmGenerateUniqueIdentifier(uid, SITE_SERIES_UID_ROOT);
      for (const auto& e : fs::directory_iterator(src)) {
        if (e.path().filename().string().size() > 5) continue;  // 1.dcm .. 20.dcm: one slice's phases
        const int n = std::stoi(e.path().stem().string());
        if (n < 1 || n > 20) continue;
        fs::copy_file(e.path(), lax / e.path().filename());
        motiontf::test::editDicomFile(lax / e.path().filename(), [&](DcmDataset& d) {
          char sop[100];
          d.putAndInsertString(DCM_SOPInstanceUID, dcmGenerateUniqueIdentifier(sop, SITE_INSTANCE_UID_ROOT));
          d.putAndInsertString(DCM_SeriesInstanceUID, laxSeries.c_str());
          d.putAndInsertString(DCM_SeriesNumber, "3");
        });
      }
      {
        const gui::LoadedInput again = gui::loadStudyOrScene(remembered);
        EXPECT_EQ(again.cine.geometry().size, in.cine.geometry().size);
        EXPECT_TRUE(fs::equivalent(again.source, study)) << again.source;
      }
    }
  // A reference whose count of folders is damaged is refused, not followed.
  for (const char* damaged : {"motiontf-study:study=0123456789abcdef;stack=stack-0;up=x;below=/tmp",
                              "motiontf-study:study=0123456789abcdef;stack=stack-0;up=999;below=/tmp"}) {
    try {
      gui::loadStudyOrScene(damaged);
      ADD_FAILURE() << damaged << " was followed";
    } catch (const dicom::ImportError& e) {
      EXPECT_NE(std::string(e.what()).find("is damaged"), std::string::npos) << e.what();
    }
  }
}
