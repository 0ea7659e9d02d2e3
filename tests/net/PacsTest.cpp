// DICOM networking against a real Orthanc started for these tests on
// loopback: the shared real series stored with DCMTK's storescu, found and
// retrieved by us (the library and `motiontf pacs get`), loaded with the
// voxels of the original folder; a Secondary Capture from `motiontf export`
// pushed back with `motiontf pacs store` and seen in Orthanc's own listing; a wrong AE
// title, an absent node, a server killed mid-retrieve and a cancel, each one
// sentence with nothing half-stored; a cancel while the node is silent, and
// the hidden folder of a retrieval that was killed, removed by the next.
#include "CineLoader.h"
#include "PacsDialog.h"
#include "PacsNodes.h"
#include "OrthancServer.h"
#include "PacsClient.h"
#include "StudyLabel.h"
#include "TestData.h"

#include <QApplication>
#include <QElapsedTimer>
#include <QSignalSpy>

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dcdeftag.h>
#include <dcmtk/dcmdata/dcfilefo.h>
#include <dcmtk/dcmdata/dcuid.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstring>
#include <fstream>
#include <thread>

using namespace motiontf;
using namespace motiontf::test;
namespace fs = std::filesystem;
namespace net = motiontf::dicom::net;

namespace {

// The study UID of a shared series, read with dcmdump (a peer).
std::string studyUidOf(const fs::path& file) {
  auto [rc, out] = runCommand("dcmdump -q +P 0020,000d " + shellQuote(file.string()));
  const auto a = out.find('['), b = out.find(']');
  return rc == 0 && a != std::string::npos && b != std::string::npos ? out.substr(a + 1, b - a - 1) : std::string();
}

bool oneSentence(const std::string& s) {
  return !s.empty() && s.find('\n') == std::string::npos && (s.back() == '.' || s.back() == ')');
}

std::size_t filesBelow(const fs::path& p) {
  std::size_t n = 0;
  std::error_code ec;
  if (!fs::exists(p, ec)) return 0;
  for (auto it = fs::recursive_directory_iterator(p, ec); !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) n += it->is_regular_file(ec);
  return n;
}

// A loopback port that accepts TCP connections (into the kernel's backlog)
// and never says a word: a node that stopped answering.
struct SilentPort {
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  int number = 0;
  SilentPort() {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof a;
    if (fd >= 0 && bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 && listen(fd, 4) == 0 &&
        getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0)
      number = ntohs(a.sin_port);
  }
  ~SilentPort() { close(fd); }
  SilentPort(const SilentPort&) = delete;
  SilentPort& operator=(const SilentPort&) = delete;
};

class Pacs : public ::testing::Test {
protected:
  static void SetUpTestSuite() {
    server_ = new OrthancServer();
    if (!fs::exists(sunnybrook("SCD0000101")) || !fs::exists(sunnybrook("SCD0000301"))) return;  // those tests skip
    // Stored by a peer, so that what we find and retrieve is not of our making.
    for (const char* id : {"SCD0000101", "SCD0000301"}) {
      auto [rc, out] = runCommand("storescu -aec ORTHANC +sd +r 127.0.0.1 " + std::to_string(server_->dicomPort()) + " " +
                                  shellQuote(sunnybrook(id).string()) + " 2>&1");
      ASSERT_EQ(rc, 0) << out;
    }
    // One instance of a study whose descriptions repeat its patient's name and ID.
    DcmFileFormat ff;
    ASSERT_TRUE(ff.loadFile((sunnybrook("SCD0000301") / "1.dcm").c_str()).good());
    DcmDataset& ds = *ff.getDataset();
    char uid[3][100];
    ds.putAndInsertString(DCM_StudyInstanceUID, dcmGenerateUniqueIdentifier(uid[0], SITE_STUDY_UID_ROOT));
    ds.putAndInsertString(DCM_SeriesInstanceUID, dcmGenerateUniqueIdentifier(uid[1], SITE_SERIES_UID_ROOT));
    ds.putAndInsertString(DCM_SOPInstanceUID, dcmGenerateUniqueIdentifier(uid[2], SITE_INSTANCE_UID_ROOT));
    ds.putAndInsertString(DCM_PatientName, "DOE^JANE");
    ds.putAndInsertString(DCM_PatientID, "MRN-7781");
    ds.putAndInsertString(DCM_StudyDescription, "heart of MRN-7781");
    ds.putAndInsertString(DCM_SeriesDescription, "cine DOE^JANE");
    identified_ = new ScratchDir();
    ASSERT_TRUE(ff.saveFile((identified_->path / "one.dcm").c_str(), ds.getOriginalXfer()).good());
    // Beside it in that study, a series of one object the workstation does not take (a text report).
    DcmFileFormat sr;
    DcmDataset& r = *sr.getDataset();
    char srUid[2][100];
    r.putAndInsertString(DCM_SOPClassUID, UID_BasicTextSRStorage);
    r.putAndInsertString(DCM_SOPInstanceUID, dcmGenerateUniqueIdentifier(srUid[0], SITE_INSTANCE_UID_ROOT));
    r.putAndInsertString(DCM_StudyInstanceUID, uid[0]);
    r.putAndInsertString(DCM_SeriesInstanceUID, dcmGenerateUniqueIdentifier(srUid[1], SITE_SERIES_UID_ROOT));
    r.putAndInsertString(DCM_Modality, "SR");
    r.putAndInsertString(DCM_SeriesNumber, "99");
    r.putAndInsertString(DCM_InstanceNumber, "1");
    r.putAndInsertString(DCM_PatientName, "DOE^JANE");
    r.putAndInsertString(DCM_PatientID, "MRN-7781");
    r.putAndInsertString(DCM_ValueType, "CONTAINER");
    ASSERT_TRUE(sr.saveFile((identified_->path / "report.dcm").c_str(), EXS_LittleEndianExplicit, EET_UndefinedLength, EGL_withoutGL,
                            EPD_noChange, 0, 0, EWM_createNewMeta).good());
    identifiedStudy_ = uid[0];
    for (const char* f : {"one.dcm", "report.dcm"}) {
      auto [rc, out] = runCommand("storescu -aec ORTHANC 127.0.0.1 " + std::to_string(server_->dicomPort()) + " " +
                                  shellQuote((identified_->path / f).string()) + " 2>&1");
      ASSERT_EQ(rc, 0) << out;
    }
  }
  static void TearDownTestSuite() {
    delete identified_;
    identified_ = nullptr;
    delete server_;
    server_ = nullptr;
  }
  void SetUp() override { ASSERT_NE(server_, nullptr); }
  net::Node node() const {
    net::Node n;
    n.aeTitle = OrthancServer::kAeTitle;
    n.port = server_->dicomPort();
    return n;
  }
  net::LocalEntity local() const {
    net::LocalEntity l;
    l.timeoutSeconds = 10;
    return l;
  }
  static OrthancServer* server_;
  static ScratchDir* identified_;
  static std::string identifiedStudy_;
};
OrthancServer* Pacs::server_ = nullptr;
ScratchDir* Pacs::identified_ = nullptr;
std::string Pacs::identifiedStudy_;

} // namespace

TEST_F(Pacs, EchoAnswers) { EXPECT_NO_THROW(net::echo(node(), local())); }

TEST_F(Pacs, FindListsTheStoredSeriesUnderTheirLabelsAndNoIdentity) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000101"));
  const auto studies = net::findStudies(node(), local(), {});
  ASSERT_EQ(studies.size(), 3u);
  for (const char* id : {"SCD0000101", "SCD0000301"}) {
    const std::string uid = studyUidOf(sunnybrook(id) / "1.dcm");
    ASSERT_FALSE(uid.empty());
    const auto series = net::findSeries(node(), local(), uid);
    ASSERT_EQ(series.size(), 1u) << id;
    EXPECT_EQ(series[0].label, dicom::studyLabelFromUid(uid));
    EXPECT_EQ(series[0].modality, "MR");
    EXPECT_EQ(series[0].instances, std::string(id) == "SCD0000101" ? 240 : 200);
  }
  // Only MR here: a CT query matches nothing.
  net::StudyQuery ct;
  ct.modality = "CT";
  EXPECT_TRUE(net::findStudies(node(), local(), ct).empty());
  // The command as a user types it: the patient names (the study codes) appear nowhere.
  auto [rc, out] = runCommand(shellQuote(MOTIONTF_BINARY) + " pacs find --json --called-aet ORTHANC --port " + std::to_string(server_->dicomPort()) + " 2>&1");
  ASSERT_EQ(rc, 0) << out;
  const auto j = nlohmann::json::parse(out);
  ASSERT_EQ(j.size(), 4u);  // the report's series too
  for (const char* identity : {"SCD0000101", "SCD0000301", "DOE", "JANE", "MRN-7781"}) EXPECT_EQ(out.find(identity), std::string::npos) << identity;
  EXPECT_NE(out.find("(withheld)"), std::string::npos) << out;
  auto [rc2, table] = runCommand(shellQuote(MOTIONTF_BINARY) + " pacs find --called-aet ORTHANC --port " + std::to_string(server_->dicomPort()) + " 2>&1");
  ASSERT_EQ(rc2, 0) << table;
  EXPECT_NE(table.find(dicom::studyLabelFromUid(studyUidOf(sunnybrook("SCD0000301") / "1.dcm"))), std::string::npos) << table;
  EXPECT_EQ(table.find("SCD0000"), std::string::npos) << table;
}

TEST_F(Pacs, GetRetrievesAStudyThatLoadsWithTheOriginalVoxels) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000101"));
  ScratchDir store;
  const std::string uid = studyUidOf(sunnybrook("SCD0000301") / "1.dcm");
  double last = -1;
  bool increasing = true;
  Progress progress([&](double f, const std::string&) {
    increasing = increasing && f >= last;
    last = f;
  });
  const auto r = net::retrieve(node(), local(), uid, store.path, progress);
  EXPECT_TRUE(increasing);
  EXPECT_EQ(last, 1.0);
  EXPECT_EQ(r.instances, 200u);
  EXPECT_EQ(r.folder, store.path / dicom::studyLabelFromUid(uid));
  EXPECT_EQ(filesBelow(r.folder), 200u);
  const Cine4D original = dicom::loadCineFromPath(sunnybrook("SCD0000301"));
  const Cine4D retrieved = dicom::loadCineFromPath(r.folder);
  const auto& a = original.geometry();
  const auto& b = retrieved.geometry();
  EXPECT_EQ(a.size, b.size);
  EXPECT_EQ(a.spacingMm, b.spacingMm);
  EXPECT_EQ(a.originMm, b.originMm);
  EXPECT_EQ(a.direction, b.direction);
  const std::size_t n = a.voxelsPerPhase() * a.size[3];
  ASSERT_EQ(n, b.voxelsPerPhase() * b.size[3]);
  EXPECT_EQ(std::memcmp(original.voxels(), retrieved.voxels(), n * sizeof(float)), 0);
  // Nothing left behind in the store but the study.
  std::size_t entries = 0;
  for (auto it = fs::directory_iterator(store.path); it != fs::directory_iterator(); ++it) ++entries;
  EXPECT_EQ(entries, 1u);

  // By series UID, anonymised on the way in: under the label of its new study UID.
  const auto series = net::findSeries(node(), local(), uid);
  ASSERT_EQ(series.size(), 1u);
  // This one as a user types it: `motiontf pacs get SERIES_UID --anonymise`.
  auto [grc, gout] = runCommand(shellQuote(MOTIONTF_BINARY) + " pacs get " + series[0].seriesUid + " --anonymise --called-aet ORTHANC --port " +
                                std::to_string(server_->dicomPort()) + " --out " + shellQuote(store.path.string()) + " 2>/dev/null");
  ASSERT_EQ(grc, 0) << gout;
  ASSERT_NE(gout.find("Retrieved 200 instances of "), std::string::npos) << gout;
  net::RetrieveResult s;
  s.label = gout.substr(gout.find("Retrieved 200 instances of ") + 27, 12);
  s.folder = store.path / s.label;
  EXPECT_NE(s.label, r.label);
  EXPECT_EQ(filesBelow(s.folder), 200u);
  const Cine4D anonymised = dicom::loadCineFromPath(s.folder);
  ASSERT_EQ(anonymised.geometry().size, a.size);
  EXPECT_EQ(std::memcmp(original.voxels(), anonymised.voxels(), n * sizeof(float)), 0);
  auto [rc, dump] = runCommand("dcmdump -q +sd +r +P 0010,0010 +P 0012,0062 +P 0020,000d " + shellQuote((s.folder).string()) + " 2>&1 | sort -u");
  EXPECT_NE(dump.find("ANON-"), std::string::npos) << dump;
  EXPECT_EQ(dump.find("SCD0000301"), std::string::npos) << dump;
  EXPECT_EQ(dump.find(uid), std::string::npos) << dump;
  EXPECT_NE(dump.find("[YES]"), std::string::npos) << dump;
}

TEST_F(Pacs, ASeriesOfObjectsWeDoNotTakeIsLeftOutOfTheStudy) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000101"));
  ScratchDir store;
  ASSERT_EQ(net::findSeries(node(), local(), identifiedStudy_).size(), 2u);
  const auto r = net::retrieve(node(), local(), identifiedStudy_, store.path);
  EXPECT_EQ(r.instances, 1u);
  EXPECT_EQ(r.skippedSeries, 1u);
  EXPECT_EQ(filesBelow(r.folder), 1u);
}

TEST_F(Pacs, MoveRetrievesThroughOurOwnStorageScp) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000101"));
  ScratchDir store;
  const std::string uid = studyUidOf(sunnybrook("SCD0000301") / "1.dcm");
  net::LocalEntity l = local();
  l.port = server_->movePort();
  net::RetrieveOptions move;
  move.method = net::RetrieveOptions::Method::Move;
  const auto r = net::retrieve(node(), l, uid, store.path, Progress::none(), move);
  EXPECT_EQ(r.instances, 200u);
  EXPECT_EQ(filesBelow(r.folder), 200u);
  const Cine4D original = dicom::loadCineFromPath(sunnybrook("SCD0000301"));
  const Cine4D moved = dicom::loadCineFromPath(r.folder);
  const std::size_t n = original.geometry().voxelsPerPhase() * original.geometry().size[3];
  ASSERT_EQ(moved.geometry().size, original.geometry().size);
  EXPECT_EQ(std::memcmp(original.voxels(), moved.voxels(), n * sizeof(float)), 0);
  // A destination the node does not know: one sentence, nothing kept.
  ScratchDir other;
  l.aeTitle = "STRANGER";
  try {
    net::retrieve(node(), l, uid, other.path, Progress::none(), move);
    FAIL() << "the node moved to an AE title it does not know";
  } catch (const net::PacsError& e) {
    EXPECT_TRUE(oneSentence(e.what())) << e.what();
    EXPECT_NE(std::string(e.what()).find("STRANGER"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(fs::is_empty(other.path));
}

TEST_F(Pacs, AnExportedSecondaryCaptureIsStoredAndListedByOrthanc) {
  ScratchDir dir;
  // Exported as a user does it, one beat of the built-in phantom.
  const fs::path sc = dir.path / "loop.dcm";
  auto [erc, eout] = runCommand(shellQuote(MOTIONTF_BINARY) + " export clean --design fig3a-intensity --size 128 96 --beats 1 --out " +
                                shellQuote(sc.string()) + " 2>&1");
  ASSERT_EQ(erc, 0) << eout;
  auto [frc, framesDump] = runCommand("dcmdump -q +P 0028,0008 " + shellQuote(sc.string()));
  const std::string frames = framesDump.substr(framesDump.find('[') + 1, framesDump.find(']') - framesDump.find('[') - 1);
  ASSERT_FALSE(frames.empty()) << framesDump;
  const std::size_t before = server_->rest("/statistics").at("CountInstances").get<std::size_t>();
  auto [src, sout] = runCommand(shellQuote(MOTIONTF_BINARY) + " pacs store " + shellQuote(sc.string()) + " --called-aet ORTHANC --port " +
                                std::to_string(server_->dicomPort()) + " 2>&1");
  EXPECT_EQ(src, 0) << sout;
  EXPECT_NE(sout.find("Stored 1 instances"), std::string::npos) << sout;
  EXPECT_EQ(server_->rest("/statistics").at("CountInstances").get<std::size_t>(), before + 1);
  // Orthanc's own index, by the SOP Instance UID dcmdump reads from our file.
  auto [rc, out] = runCommand("dcmdump -q +P 0008,0018 " + shellQuote(sc.string()));
  const std::string sop = out.substr(out.find('[') + 1, out.find(']') - out.find('[') - 1);
  auto [rc2, found] = runCommand("curl -sf -X POST http://127.0.0.1:" + std::to_string(server_->httpPort()) +
                                 "/tools/lookup -d " + shellQuote(sop));
  ASSERT_EQ(rc2, 0);
  const auto j = nlohmann::json::parse(found);
  ASSERT_EQ(j.size(), 1u) << found;
  EXPECT_EQ(j[0].at("Type"), "Instance");
  const auto tags = server_->rest("/instances/" + j[0].at("ID").get<std::string>() + "/simplified-tags");
  EXPECT_EQ(tags.at("SOPClassUID"), "1.2.840.10008.5.1.4.1.1.7.4");
  EXPECT_EQ(tags.at("NumberOfFrames"), frames);
  // Retrieved again by its study: complete in the store, and said in one sentence not to be a cine.
  ScratchDir store;
  auto [rc3, got] = runCommand(shellQuote(MOTIONTF_BINARY) + " pacs get " + shellQuote(studyUidOf(sc)) + " --called-aet ORTHANC --port " +
                               std::to_string(server_->dicomPort()) + " --out " + shellQuote(store.path.string()) + " 2>&1 >/dev/null");
  EXPECT_EQ(rc3, 2) << got;
  EXPECT_NE(got.find("is not a cine study"), std::string::npos) << got;
  EXPECT_EQ(filesBelow(store.path), 1u);
}

TEST_F(Pacs, AWrongCalledAeTitleIsRefusedInOneSentence) {
  net::Node wrong = node();
  wrong.aeTitle = "NOTORTHANC";
  try {
    net::echo(wrong, local());
    FAIL() << "the association was accepted";
  } catch (const net::PacsError& e) {
    const std::string m = e.what();
    EXPECT_TRUE(oneSentence(m)) << m;
    EXPECT_NE(m.find("NOTORTHANC"), std::string::npos) << m;
    EXPECT_NE(m.find("refused the association"), std::string::npos) << m;
  }
  auto [rc, out] = runCommand(shellQuote(MOTIONTF_BINARY) + " pacs echo --called-aet NOTORTHANC --port " + std::to_string(server_->dicomPort()) + " 2>&1");
  EXPECT_EQ(rc, 2);
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
}

TEST_F(Pacs, NodesAreKeptByNameInTheNodeList) {
  ScratchDir config;
  const fs::path file = config.path / "motiontf" / "pacs-nodes.json";
  net::NodeConfig c;
  c.local.aeTitle = "MOTIONTF";
  net::Node n = node();
  n.name = "research";
  c.nodes.push_back(n);
  net::saveNodeConfig(c, file);
  const auto back = net::loadNodeConfig(file);
  ASSERT_NE(back.find("research"), nullptr);
  EXPECT_EQ(back.find("research")->port, server_->dicomPort());
  EXPECT_EQ(back.find("elsewhere"), nullptr);
  // The command finds it by name in $XDG_CONFIG_HOME/motiontf.
  const std::string env = "XDG_CONFIG_HOME=" + shellQuote(config.path.string()) + " ";
  auto [rc, out] = runCommand(env + shellQuote(MOTIONTF_BINARY) + " pacs echo --node research 2>&1");
  EXPECT_EQ(rc, 0) << out;
  auto [rc2, out2] = runCommand(env + shellQuote(MOTIONTF_BINARY) + " pacs echo --node elsewhere 2>&1");
  EXPECT_EQ(rc2, 2);
  EXPECT_NE(out2.find("it lists research"), std::string::npos) << out2;
  EXPECT_EQ(std::count(out2.begin(), out2.end(), '\n'), 1) << out2;
  // A list that is not JSON is named in one sentence.
  std::ofstream(file) << "{ nodes: oops";
  auto [rc3, out3] = runCommand(env + shellQuote(MOTIONTF_BINARY) + " pacs echo --node research 2>&1");
  EXPECT_EQ(rc3, 2);
  EXPECT_NE(out3.find("pacs-nodes.json is not a valid PACS node list"), std::string::npos) << out3;
}

TEST_F(Pacs, ANodeThatIsNotThereIsOneSentence) {
  net::Node absent = node();
  absent.port = freeLoopbackPort();
  try {
    net::echo(absent, local());
    FAIL() << "something answered on a free port";
  } catch (const net::PacsError& e) {
    EXPECT_TRUE(oneSentence(e.what())) << e.what();
    EXPECT_NE(std::string(e.what()).find("No DICOM node answers"), std::string::npos) << e.what();
  }
}

TEST_F(Pacs, ANodeThatNeverAnswersTimesOutInOneSentence) {
  // A port that accepts the TCP connection (the kernel's backlog) and then says nothing.
  const SilentPort port;
  ASSERT_GT(port.number, 0);
  net::Node silent = node();
  silent.port = port.number;
  net::LocalEntity quick = local();
  quick.timeoutSeconds = 2;
  const auto t0 = std::chrono::steady_clock::now();
  try {
    net::echo(silent, quick);
    FAIL() << "a silent node answered";
  } catch (const net::PacsError& e) {
    EXPECT_TRUE(oneSentence(e.what())) << e.what();
    EXPECT_NE(std::string(e.what()).find("in time"), std::string::npos) << e.what();
  }
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(10));
}

TEST_F(Pacs, ACancelledRetrieveKeepsNothing) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000101"));
  ScratchDir store;
  const std::string uid = studyUidOf(sunnybrook("SCD0000101") / "1.dcm");
  Progress* self = nullptr;
  Progress progress([&](double f, const std::string&) {
    if (f > 0.2 && self) self->cancel();
  });
  self = &progress;
  EXPECT_THROW(net::retrieve(node(), local(), uid, store.path, progress), Cancelled);
  EXPECT_TRUE(fs::is_empty(store.path));
  // The node is still fine for the next association.
  EXPECT_NO_THROW(net::echo(node(), local()));
}

// File → Open from PACS…, driven as a user would: search, pick, retrieve.
TEST_F(Pacs, TheDialogFindsRetrievesAndHandsOverTheStudy) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000101"));
  static int argc = 1;
  static char name[] = "pacs_tests";
  static char* argv[] = {name, nullptr};
  qputenv("QT_QPA_PLATFORM", "offscreen");
  static QApplication app(argc, argv);
  ScratchDir store;
  gui::PacsDialog dialog;
  dialog.setNode(OrthancServer::kAeTitle, "127.0.0.1", server_->dicomPort());
  dialog.setStore(QString::fromStdString(store.path.string()));
  auto waitIdle = [&](int seconds) {
    QElapsedTimer t;
    t.start();
    while (dialog.busy() && t.elapsed() < seconds * 1000) {
      QApplication::processEvents(QEventLoop::AllEvents, 50);
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return !dialog.busy();
  };
  QSignalSpy searched(&dialog, &gui::PacsDialog::searched), retrieved(&dialog, &gui::PacsDialog::retrieved);
  dialog.search();
  ASSERT_TRUE(waitIdle(30)) << dialog.status().toStdString();
  ASSERT_EQ(searched.count(), 1);
  ASSERT_EQ(dialog.resultCount(), 3) << dialog.status().toStdString();
  const QString want = QString::fromStdString(dicom::studyLabelFromUid(studyUidOf(sunnybrook("SCD0000301") / "1.dcm")));
  int row = -1;
  for (int r = 0; r < dialog.resultCount(); ++r)
    if (dialog.label(r) == want) row = r;
  ASSERT_GE(row, 0);
  dialog.selectRow(row);
  dialog.retrieveSelected();
  ASSERT_TRUE(waitIdle(120)) << dialog.status().toStdString();
  ASSERT_EQ(retrieved.count(), 1) << dialog.status().toStdString();
  const fs::path folder = retrieved.at(0).at(0).toString().toStdString();
  EXPECT_EQ(folder, store.path / want.toStdString());
  EXPECT_EQ(filesBelow(folder), 200u);
  EXPECT_NO_THROW(dicom::loadCineFromPath(folder));

  // A retrieve cut short by closing the dialog leaves nothing.
  ScratchDir other;
  {
    gui::PacsDialog closing;
    closing.setNode(OrthancServer::kAeTitle, "127.0.0.1", server_->dicomPort());
    closing.setStore(QString::fromStdString(other.path.string()));
    closing.search();
    QElapsedTimer t;
    t.start();
    while (closing.busy() && t.elapsed() < 30000) {
      QApplication::processEvents(QEventLoop::AllEvents, 50);
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    const QString big = QString::fromStdString(dicom::studyLabelFromUid(studyUidOf(sunnybrook("SCD0000101") / "1.dcm")));
    for (int r = 0; r < closing.resultCount(); ++r)
      if (closing.label(r) == big) closing.selectRow(r);
    closing.retrieveSelected();
    // Until some instances have arrived (in the store's hidden folder), then Close.
    t.restart();
    while (filesBelow(other.path) < 10 && closing.busy() && t.elapsed() < 60000) {
      QApplication::processEvents(QEventLoop::AllEvents, 20);
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ASSERT_TRUE(closing.busy()) << "the retrieval ended before it could be closed";
    closing.reject();
  }
  QElapsedTimer t;
  t.start();
  while (filesBelow(other.path) > 0 && t.elapsed() < 20000) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(filesBelow(other.path), 0u);
}

// Last of the suite: the server is killed and started again.
TEST_F(Pacs, TheServerKilledMidRetrieveLeavesNoPartialStudyAndSaysSo) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000101"));
  ScratchDir store;
  const std::string uid = studyUidOf(sunnybrook("SCD0000101") / "1.dcm");
  bool killed = false;
  Progress progress([&](double f, const std::string&) {
    if (!killed && f > 0.25) {
      killed = true;
      server_->kill();
    }
  });
  try {
    net::retrieve(node(), local(), uid, store.path, progress);
    FAIL() << "the retrieval survived the server";
  } catch (const net::PacsError& e) {
    const std::string m = e.what();
    EXPECT_TRUE(killed);
    EXPECT_TRUE(oneSentence(m)) << m;
    EXPECT_NE(m.find("nothing was kept"), std::string::npos) << m;
    EXPECT_NE(m.find(" of 240 instances"), std::string::npos) << m;
  }
  EXPECT_TRUE(fs::is_empty(store.path));
  server_->start();
  EXPECT_NO_THROW(net::echo(node(), local()));
}

// A node that stops answering mid-retrieve (stopped, not killed: its
// sockets stay open and silent): a cancel ends the wait at once, not after
// the timeout, and is reported as the cancel.
TEST_F(Pacs, ACancelEndsAWaitOnANodeThatStoppedAnswering) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000101"));
  ScratchDir store;
  const std::string uid = studyUidOf(sunnybrook("SCD0000101") / "1.dcm");
  net::LocalEntity patient = local();
  patient.timeoutSeconds = 60;
  std::atomic<bool> paused{false};
  Progress progress([&](double f, const std::string&) {
    if (!paused && f > 0.2) {
      paused = true;
      kill(server_->pid(), SIGSTOP);
    }
  });
  std::atomic<bool> ended{false};
  std::chrono::steady_clock::time_point cancelledAt = std::chrono::steady_clock::now();
  std::thread canceller([&] {
    while (!paused && !ended) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (ended) return;  // the retrieval ended before the node was stopped: the checks below fail
    std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the retrieval now waits on the node
    cancelledAt = std::chrono::steady_clock::now();
    progress.cancel();
  });
  EXPECT_THROW(net::retrieve(node(), patient, uid, store.path, progress), Cancelled);
  const auto waited = std::chrono::steady_clock::now() - cancelledAt;
  ended = true;
  canceller.join();
  kill(server_->pid(), SIGCONT);
  EXPECT_TRUE(paused);
  EXPECT_LT(waited, std::chrono::seconds(3)) << "the cancel waited for the node's timeout";
  EXPECT_TRUE(fs::is_empty(store.path));
  EXPECT_NO_THROW(net::echo(node(), local()));
}

// `motiontf pacs get` killed outright cannot remove its hidden folder of
// instances as they came (with the patient's identity): the next retrieval
// into the store removes it, and leaves a running retrieval's alone.
TEST_F(Pacs, AKilledRetrievalsFolderIsRemovedByTheNext) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000101"));
  ScratchDir store;
  const std::string uid = studyUidOf(sunnybrook("SCD0000101") / "1.dcm");
  const std::string get = std::string(MOTIONTF_BINARY) + " pacs get " + uid + " --host 127.0.0.1 --port " + std::to_string(server_->dicomPort()) +
                          " --called-aet " + OrthancServer::kAeTitle + " --out " + shellQuote(store.path.string());
  // Killed once instances have landed.
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    execl("/bin/sh", "sh", "-c", ("exec " + get + " > /dev/null 2>&1").c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  fs::path abandoned;
  for (int k = 0; k < 600 && abandoned.empty(); ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    std::error_code ec;
    for (auto it = fs::directory_iterator(store.path, ec); !ec && it != fs::directory_iterator(); it.increment(ec))
      if (it->is_directory() && it->path().filename().string().rfind(".incoming-", 0) == 0 && filesBelow(it->path()) >= 20) abandoned = it->path();
  }
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_FALSE(abandoned.empty()) << "no instances landed in the store's hidden folder";
  ASSERT_TRUE(fs::exists(abandoned));
  // A folder whose retrieval still runs (its lock held, as a live one holds it).
  const fs::path running = store.path / ".incoming-running", runningLock = store.path / ".incoming-running.lock";
  fs::create_directories(running / "study");
  const int lockFd = open(runningLock.c_str(), O_RDWR | O_CREAT, 0600);
  ASSERT_GE(lockFd, 0);
  ASSERT_EQ(flock(lockFd, LOCK_EX | LOCK_NB), 0);
  const auto [rc, out] = runCommand(get + " 2>&1");
  EXPECT_EQ(rc, 0) << out;
  EXPECT_FALSE(fs::exists(abandoned)) << "the killed retrieval's instances are still in the store";
  EXPECT_FALSE(fs::exists(abandoned.string() + ".lock"));
  EXPECT_TRUE(fs::exists(running)) << "a running retrieval's folder was removed";
  close(lockFd);
  std::size_t hidden = 0;
  for (const auto& e : fs::directory_iterator(store.path)) hidden += e.path().filename().string().rfind(".incoming-", 0) == 0;
  EXPECT_EQ(hidden, 2u);  // the running one and its lock
}

// A query waiting on a node that accepted the connection and says nothing
// (the kernel's backlog): a cancel ends it at once, not after the timeout.
TEST_F(Pacs, ASearchOfASilentNodeIsCancelledAtOnce) {
  const SilentPort port;
  ASSERT_GT(port.number, 0);
  net::Node silent = node();
  silent.port = port.number;
  net::LocalEntity patient = local();
  patient.timeoutSeconds = 60;
  Progress progress;
  std::thread canceller([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    progress.cancel();
  });
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_THROW(net::findStudies(silent, patient, net::StudyQuery{}, progress), Cancelled);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(5)) << "the cancel waited for the node's timeout";
  canceller.join();
}

// Retrieved with --anonymise and one mapping, a study's series fetched one
// at a time land in one pseudonymous study, as does the study fetched again;
// without a mapping each retrieval is a study of its own.
TEST_F(Pacs, AnonymisedRetrievalsWithOneMappingAgree) {
  MOTIONTF_REQUIRE_PATH(sunnybrook("SCD0000101"));
  ScratchDir store, keep;
  const std::string uid = studyUidOf(sunnybrook("SCD0000101") / "1.dcm");
  const std::string get = shellQuote(MOTIONTF_BINARY) + " pacs get " + uid + " --host 127.0.0.1 --port " + std::to_string(server_->dicomPort()) +
                          " --called-aet " + OrthancServer::kAeTitle + " --anonymise --out " + shellQuote(store.path.string());
  const std::string mapping = " --mapping " + shellQuote((keep.path / "uids.json").string());
  auto studiesIn = [&] {
    std::set<std::string> s;
    for (const auto& e : fs::directory_iterator(store.path))
      if (e.is_directory() && e.path().filename().string()[0] != '.') s.insert(e.path().filename().string());
    return s;
  };
  auto [rc, out] = runCommand(get + mapping + " 2>&1");
  ASSERT_EQ(rc, 0) << out;
  std::tie(rc, out) = runCommand(get + mapping + " 2>&1");
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(studiesIn().size(), 1u) << "one study, retrieved twice with one mapping, became two";
  EXPECT_TRUE(fs::exists(keep.path / "uids.json"));
  std::tie(rc, out) = runCommand(get + " 2>&1");
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(studiesIn().size(), 2u) << "without a mapping, a retrieval is a study of its own";
  // The mapping re-identifies: never inside the store, and only with --anonymise.
  std::tie(rc, out) = runCommand(get + " --mapping " + shellQuote((store.path / "uids.json").string()) + " 2>&1");
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("outside the study store"), std::string::npos) << out;
}
