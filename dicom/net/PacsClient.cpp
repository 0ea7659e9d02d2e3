#include "PacsClient.h"

#include "Anonymiser.h"
#include "DicomFileRead.h"
#include "DicomValues.h"
#include "StudyLabel.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dcdeftag.h>
#include <dcmtk/dcmdata/dcfilefo.h>
#include <dcmtk/dcmdata/dcuid.h>
#include <dcmtk/dcmnet/diutil.h>
#include <dcmtk/dcmnet/scp.h>
#include <dcmtk/dcmnet/scu.h>
#include <dcmtk/oflog/oflog.h>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <sys/file.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <thread>
#include <cstdio>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <set>
#include <system_error>

namespace fs = std::filesystem;

namespace motiontf::dicom::net {
namespace {

// Storage classes accepted while retrieving: the MR images a cine study is
// made of, and what the workstation itself exports.
const char* const kStorageClasses[] = {
    UID_MRImageStorage,
    UID_EnhancedMRImageStorage,
    UID_LegacyConvertedEnhancedMRImageStorage,
    UID_SecondaryCaptureImageStorage,
    UID_MultiframeGrayscaleByteSecondaryCaptureImageStorage,
    UID_MultiframeGrayscaleWordSecondaryCaptureImageStorage,
    UID_MultiframeTrueColorSecondaryCaptureImageStorage,
    UID_CTImageStorage,
    UID_EnhancedCTImageStorage,
};

OFList<OFString> uncompressed() {
  OFList<OFString> ts;
  ts.push_back(UID_LittleEndianExplicitTransferSyntax);
  ts.push_back(UID_BigEndianExplicitTransferSyntax);
  ts.push_back(UID_LittleEndianImplicitTransferSyntax);
  return ts;
}

// What the loader decodes (DicomCodecs.h), offered for incoming instances.
OFList<OFString> decodable() {
  OFList<OFString> ts = uncompressed();
  ts.push_back(UID_JPEGProcess14SV1TransferSyntax);
  ts.push_back(UID_JPEGProcess14TransferSyntax);
  ts.push_back(UID_JPEGProcess1TransferSyntax);
  ts.push_back(UID_JPEGLSLosslessTransferSyntax);
  ts.push_back(UID_RLELosslessTransferSyntax);
  ts.push_back(UID_DeflatedExplicitVRLittleEndianTransferSyntax);
  return ts;
}

std::string get(DcmItem& item, const DcmTagKey& tag) { return textOf(item, tag); }

int getInt(DcmItem& item, const DcmTagKey& tag) {
  const std::string s = get(item, tag);
  if (s.empty()) return -1;
  try {
    return std::stoi(s);
  } catch (...) {
    return -1;
  }
}

// DCMTK's condition texts can span lines: ours are one sentence.
std::string oneLine(std::string s) {
  for (char& ch : s)
    if (ch == '\n' || ch == '\r') ch = ' ';
  while (!s.empty() && (s.back() == ' ' || s.back() == '.')) s.pop_back();
  return s;
}

void quietDcmtk() {
  // dcmnet logs every failure itself; ours is the sentence the caller shows.
  static const bool once = [] {
    OFLog::configure(OFLogger::FATAL_LOG_LEVEL);
    return true;
  }();
  (void)once;
}

// DCMTK waits in blocking socket calls, for up to the timeout, where a node
// is slow or silent; a cancel is seen between its messages only. While an
// exchange runs, this watches `progress` from a thread of its own and, once
// cancelled, shuts down (never closes) every socket of the process that
// was opened since it started and is connected to the node's host: the
// waiting call returns at once with a network error, which the exchange
// then reports as the cancel. Sockets that were open before (another
// exchange's, the display's) are left alone.
class CancelWatch {
public:
  CancelWatch(Progress& progress, const Node& node) : progress_(progress), host_(node.host), before_(openSockets()) {
    thread_ = std::thread([this] { watch(); });
  }
  ~CancelWatch() {
    {
      const std::lock_guard lock(mutex_);
      done_ = true;
    }
    wake_.notify_all();
    thread_.join();
  }
  CancelWatch(const CancelWatch&) = delete;
  CancelWatch& operator=(const CancelWatch&) = delete;

private:
  // An address as text; an IPv4 address mapped into IPv6 as the IPv4 one.
  static std::string addressOf(const sockaddr* a) {
    char text[INET6_ADDRSTRLEN] = {};
    if (a->sa_family == AF_INET) inet_ntop(AF_INET, &reinterpret_cast<const sockaddr_in*>(a)->sin_addr, text, sizeof text);
    else if (a->sa_family == AF_INET6) inet_ntop(AF_INET6, &reinterpret_cast<const sockaddr_in6*>(a)->sin6_addr, text, sizeof text);
    std::string t = text;
    if (t.rfind("::ffff:", 0) == 0 && t.find('.') != std::string::npos) t = t.substr(7);
    return t;
  }
  // The process's stream sockets: fd -> the socket's inode ("socket:[N]"),
  // which tells a socket apart from a later one given the same number.
  static std::map<int, std::string> openSockets() {
    std::map<int, std::string> fds;
    std::error_code ec;
    for (auto it = fs::directory_iterator("/proc/self/fd", ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
      const std::string name = it->path().filename().string();
      if (name.empty() || !std::all_of(name.begin(), name.end(), [](char c) { return c >= '0' && c <= '9'; })) continue;
      const int fd = std::stoi(name);
      int type = 0;
      socklen_t len = sizeof type;
      if (getsockopt(fd, SOL_SOCKET, SO_TYPE, &type, &len) != 0 || type != SOCK_STREAM) continue;
      std::error_code linkError;
      fds[fd] = fs::read_symlink(it->path(), linkError).string();
    }
    return fds;
  }
  void watch() {
    // Resolved here: a slow name lookup delays neither the exchange nor a cancel.
    std::vector<std::string> hosts;
    addrinfo hints{};
    hints.ai_socktype = SOCK_STREAM;
    addrinfo* found = nullptr;
    if (getaddrinfo(host_.c_str(), nullptr, &hints, &found) == 0) {
      for (addrinfo* a = found; a; a = a->ai_next) hosts.push_back(addressOf(a->ai_addr));
      freeaddrinfo(found);
    }
    std::unique_lock lock(mutex_);
    while (!done_) {
      if (progress_.cancelled()) {
        for (const auto& [fd, inode] : openSockets()) {
          if (const auto was = before_.find(fd); was != before_.end() && was->second == inode) continue;
          sockaddr_storage peer{};
          socklen_t len = sizeof peer;
          if (getpeername(fd, reinterpret_cast<sockaddr*>(&peer), &len) != 0) continue;
          if (std::find(hosts.begin(), hosts.end(), addressOf(reinterpret_cast<sockaddr*>(&peer))) != hosts.end()) ::shutdown(fd, SHUT_RDWR);
        }
      }
      wake_.wait_for(lock, std::chrono::milliseconds(100));
    }
  }

  Progress& progress_;
  const std::string host_;
  const std::map<int, std::string> before_;
  std::mutex mutex_;
  std::condition_variable wake_;
  bool done_ = false;
  std::thread thread_;
};

// A cancel ends a wait on the node at once (CancelWatch), and the network
// error that this gives is reported as the cancel it is.
template <typename F>
auto cancellable(Progress& progress, const Node& node, F exchange) {
  CancelWatch watch(progress, node);
  try {
    return exchange();
  } catch (const PacsError&) {
    if (progress.cancelled()) throw Cancelled();
    throw;
  }
}

// One association with the node, opened on construction.
class Association : public DcmSCU {
public:
  using StoreHandler = std::function<Uint16(DcmDataset&)>;  // returns the C-STORE status; throws to stop

  Association(const Node& node, const LocalEntity& local, const std::vector<std::pair<std::string, OFList<OFString>>>& contexts,
              bool storageRole = false)
      : node_(node) {
    quietDcmtk();
    if (node.port <= 0 || node.port > 65535) throw PacsError("The port of " + node.describe() + " is not a TCP port (1 to 65535).");
    if (node.aeTitle.empty() || node.aeTitle.size() > 16) throw PacsError("The AE title of " + node.describe() + " must have 1 to 16 characters.");
    if (local.aeTitle.empty() || local.aeTitle.size() > 16) throw PacsError("Our AE title '" + local.aeTitle + "' must have 1 to 16 characters.");
    setAETitle(local.aeTitle.c_str());
    setPeerHostName(node.host.c_str());
    setPeerPort(Uint16(node.port));
    setPeerAETitle(node.aeTitle.c_str());
    const int t = std::max(1, local.timeoutSeconds);
    setConnectionTimeout(Sint32(t));
    setACSETimeout(Uint32(t));
    setDIMSETimeout(Uint32(t));
    setDIMSEBlockingMode(DIMSE_NONBLOCKING);
    for (const auto& [syntax, ts] : contexts) addPresentationContext(syntax.c_str(), ts);
    if (storageRole)
      for (const char* c : kStorageClasses) addPresentationContext(c, decodable(), ASC_SC_ROLE_SCP);
    OFCondition c = initNetwork();
    if (c.bad()) throw PacsError("The DICOM network could not be set up to reach " + node.describe() + ": " + oneLine(c.text()) + ".");
    c = negotiateAssociation();
    if (c.bad()) throw PacsError(refusal(c));
  }
  ~Association() override {
    if (isConnected()) aborted_ ? abortAssociation() : releaseAssociation();
  }
  Association(const Association&) = delete;
  Association& operator=(const Association&) = delete;

  T_ASC_PresentationContextID context(const std::string& abstractSyntax, const std::string& what) {
    const T_ASC_PresentationContextID id = findAnyPresentationContextID(abstractSyntax.c_str(), "");
    if (id == 0) throw PacsError(node_.describe() + " accepted the association but not " + what + ".");
    return id;
  }
  // Ends the association with an abort (after a failure or a cancel) instead of a release.
  void markAborted() { aborted_ = true; }

  StoreHandler onStore;
  // Pending C-GET responses: the node's count of what it sends.
  std::size_t announced = 0;
  Uint16 finalStatus = 0;
  std::size_t completed = 0, failed = 0;
  std::exception_ptr storeFailure;

  std::string what(const OFCondition& c) const {
    const std::string text = oneLine(c.text());
    if (c == DUL_PEERABORTEDASSOCIATION || c == DUL_NETWORKCLOSED || c == DUL_PEERREQUESTEDRELEASE ||
        text.find("Broken pipe") != std::string::npos || text.find("reset by peer") != std::string::npos ||
        text.find("TCP I/O Error") != std::string::npos)
      return node_.describe() + " ended the connection";
    if (c == DIMSE_NODATAAVAILABLE || c == DUL_READTIMEOUT) return node_.describe() + " stopped answering (timeout)";
    return "the exchange with " + node_.describe() + " failed (" + text + ")";
  }

protected:
  OFCondition handleSTORERequest(const T_ASC_PresentationContextID, DcmDataset* incoming, OFBool& continueSession,
                                 Uint16& status) override {
    std::unique_ptr<DcmDataset> own(incoming);
    if (!incoming || !onStore) {
      status = STATUS_STORE_Refused_OutOfResources;
      return EC_IllegalCall;
    }
    try {
      status = onStore(*incoming);
      return EC_Normal;
    } catch (...) {
      // Stop the session: the C-STORE is answered as failed and the caller aborts.
      storeFailure = std::current_exception();
      status = STATUS_STORE_Refused_OutOfResources;
      continueSession = OFFalse;
      return EC_IllegalCall;
    }
  }
  OFCondition handleCGETResponse(const T_ASC_PresentationContextID presID, RetrieveResponse* r, OFBool& continueSession) override {
    record(r);
    return DcmSCU::handleCGETResponse(presID, r, continueSession);
  }
  OFCondition handleMOVEResponse(const T_ASC_PresentationContextID presID, RetrieveResponse* r, OFBool& waitForNext) override {
    record(r);
    return DcmSCU::handleMOVEResponse(presID, r, waitForNext);
  }
  // The node's counts of its sub-operations, from any response.
  void record(const RetrieveResponse* r) {
    if (!r) return;
    announced = std::max<std::size_t>(announced, std::size_t(r->m_numberOfRemainingSubops) + r->m_numberOfCompletedSubops +
                                                     r->m_numberOfFailedSubops + r->m_numberOfWarningSubops);
    finalStatus = r->m_status;
    completed = r->m_numberOfCompletedSubops, failed = r->m_numberOfFailedSubops;
  }

private:
  std::string refusal(const OFCondition& c) const {
    if (c == DUL_ASSOCIATIONREJECTED)
      return node_.describe() + " refused the association: check that it knows our AE title and that '" + node_.aeTitle +
             "' is its own.";
    const std::string text = oneLine(c.text());
    const std::string at = node_.host + ":" + std::to_string(node_.port);
    if (text.find("imeout") != std::string::npos || text.find("timed out") != std::string::npos)
      return "No DICOM node answered at " + at + " in time (timeout).";
    if (text.find("onnection refused") != std::string::npos) return "No DICOM node answers at " + at + " (connection refused).";
    if (text.find("nreachable") != std::string::npos || text.find("No route") != std::string::npos)
      return "The network does not reach " + at + " (no route to the host).";
    if (text.find("TCP Initialization") != std::string::npos || text.find("ost not found") != std::string::npos)
      return "No DICOM node could be reached at " + at + ".";
    if (c == NET_EC_NoAcceptablePresentationContexts) return node_.describe() + " accepts none of the services asked for.";
    if (text.find("Unrecognized PDU") != std::string::npos || text.find("Illegal PDU") != std::string::npos)
      return "Something answers at " + at + ", but not in DICOM: is it a web (HTTP) port rather than the node's DICOM port?";
    return "Could not open an association with " + node_.describe() + ": " + text + ".";
  }

  Node node_;
  bool aborted_ = false;
};

// Our storage SCP for C-MOVE: listens on our port while a move runs and
// hands each instance to the same handler as C-GET's.
class Receiver : public DcmSCP {
public:
  Receiver(const LocalEntity& local, std::string peerAeTitle, std::function<Uint16(DcmDataset&)> onStore)
      : peer_(std::move(peerAeTitle)), onStore_(std::move(onStore)) {
    if (local.port <= 0 || local.port > 65535)
      throw PacsError("Retrieval by C-MOVE needs our own storage port (\"port\" of \"local\" in the PACS node list).");
    setPort(Uint16(local.port));
    setAETitle(local.aeTitle.c_str());
    setConnectionBlockingMode(DUL_NOBLOCK);
    setConnectionTimeout(1);  // how often the listening loop looks at `stop`
    setDIMSEBlockingMode(DIMSE_NONBLOCKING);
    setDIMSETimeout(Uint32(std::max(1, local.timeoutSeconds)));
    addPresentationContext(UID_VerificationSOPClass, uncompressed());
    for (const char* c : kStorageClasses) addPresentationContext(c, decodable());
    const OFCondition c = openListenPort();
    if (c.bad()) throw PacsError("Our storage port " + std::to_string(local.port) + " cannot be opened for C-MOVE: " + oneLine(c.text()) + ".");
  }
  void run() { acceptAssociations(); }
  std::atomic<bool> stop{false};
  std::exception_ptr failure;

protected:
  // Only the node we asked may store to us.
  OFBool checkCallingAETitleAccepted(const OFString& callingAE) override { return oneLine(callingAE.c_str()) == peer_; }
  OFBool stopAfterConnectionTimeout() override { return stop.load(); }
  OFBool stopAfterCurrentAssociation() override { return stop.load(); }
  OFCondition handleIncomingCommand(T_DIMSE_Message* msg, const DcmPresentationContextInfo& info) override {
    if (msg->CommandField != DIMSE_C_STORE_RQ) return DcmSCP::handleIncomingCommand(msg, info);
    DcmDataset* ds = nullptr;
    const OFCondition c = receiveSTORERequest(msg->msg.CStoreRQ, info.presentationContextID, ds);
    std::unique_ptr<DcmDataset> own(ds);
    Uint16 status = STATUS_STORE_Error_CannotUnderstand;
    if (c.good() && ds && !failure) {
      try {
        status = onStore_(*ds);
      } catch (...) {
        failure = std::current_exception();
        status = STATUS_STORE_Refused_OutOfResources;
        stop = true;
      }
    }
    return sendSTOREResponse(info.presentationContextID, msg->msg.CStoreRQ, status);
  }

private:
  std::string peer_;
  std::function<Uint16(DcmDataset&)> onStore_;
};

std::vector<std::pair<std::string, OFList<OFString>>> one(const char* syntax) { return {{syntax, uncompressed()}}; }

// C-FIND at study root: the matches' identifiers.
std::vector<std::unique_ptr<DcmDataset>> find(const Node& node, const LocalEntity& local, DcmDataset& keys) {
  Association a(node, local, one(UID_FINDStudyRootQueryRetrieveInformationModel));
  const auto pc = a.context(UID_FINDStudyRootQueryRetrieveInformationModel, "study-root queries (C-FIND)");
  OFList<QRResponse*> responses;
  const OFCondition c = a.sendFINDRequest(pc, &keys, &responses);
  std::vector<std::unique_ptr<DcmDataset>> out;
  Uint16 last = 0;
  for (QRResponse* r : responses) {
    last = r->m_status;
    if (r->m_dataset && DICOM_PENDING_STATUS(r->m_status)) {
      out.emplace_back(r->m_dataset);
      r->m_dataset = nullptr;
    }
    delete r;
  }
  if (c.bad()) {
    a.markAborted();
    throw PacsError("The query failed: " + a.what(c) + ".");
  }
  if (last != STATUS_Success) {
    char code[16];
    std::snprintf(code, sizeof code, "0x%04x", unsigned(last));
    throw PacsError(node.describe() + " refused the query (status " + std::string(code) + ").");
  }
  return out;
}

// The patient's name, ID and birth date are asked for only to withhold a
// description that repeats them (StudyLabel.h); they are never kept.
void askIdentity(DcmDataset& keys) {
  keys.putAndInsertOFStringArray(DCM_PatientName, "");
  keys.putAndInsertOFStringArray(DCM_PatientID, "");
  keys.putAndInsertOFStringArray(DCM_PatientBirthDate, "");
}
std::string withheld(DcmItem& match, const std::string& text) {
  return withholdIdentity(text, get(match, DCM_PatientName), get(match, DCM_PatientID), get(match, DCM_PatientBirthDate));
}

std::string dateRange(const StudyQuery& q) {
  if (q.dateFrom.empty() && q.dateTo.empty()) return {};
  for (const auto* d : {&q.dateFrom, &q.dateTo})
    if (!d->empty() && (d->size() != 8 || !std::all_of(d->begin(), d->end(), [](char ch) { return ch >= '0' && ch <= '9'; })))
      throw PacsError("The date '" + *d + "' is not of the form YYYYMMDD.");
  return q.dateFrom == q.dateTo ? q.dateFrom : q.dateFrom + "-" + q.dateTo;
}

std::string hex8(const std::string& s) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%08llx", static_cast<unsigned long long>(fnv1a(s) & 0xffffffffull));
  return buf;
}

} // namespace

std::string Node::describe() const { return aeTitle + " at " + host + ":" + std::to_string(port); }

std::string seriesFolderName(int seriesNumber, const std::string& seriesUid) {
  return "series-" + (seriesNumber >= 0 ? std::to_string(seriesNumber) + "-" : std::string()) + hex8(seriesUid);
}

void echo(const Node& node, const LocalEntity& local) {
  Association a(node, local, one(UID_VerificationSOPClass));
  const OFCondition c = a.sendECHORequest(a.context(UID_VerificationSOPClass, "verification (C-ECHO)"));
  if (c.bad()) {
    a.markAborted();
    throw PacsError("The echo failed: " + a.what(c) + ".");
  }
}

std::vector<StudyMatch> findStudies(const Node& node, const LocalEntity& local, const StudyQuery& q) {
  DcmDataset keys;
  keys.putAndInsertOFStringArray(DCM_QueryRetrieveLevel, "STUDY");
  keys.putAndInsertOFStringArray(DCM_StudyInstanceUID, q.studyUid.c_str());
  keys.putAndInsertOFStringArray(DCM_StudyDate, dateRange(q).c_str());
  keys.putAndInsertOFStringArray(DCM_ModalitiesInStudy, q.modality.c_str());
  keys.putAndInsertOFStringArray(DCM_StudyDescription, q.description.empty() ? "" : ("*" + q.description + "*").c_str());
  keys.putAndInsertOFStringArray(DCM_NumberOfStudyRelatedSeries, "");
  keys.putAndInsertOFStringArray(DCM_NumberOfStudyRelatedInstances, "");
  askIdentity(keys);
  std::vector<StudyMatch> out;
  for (auto& d : find(node, local, keys)) {
    StudyMatch m;
    m.studyUid = get(*d, DCM_StudyInstanceUID);
    if (m.studyUid.empty()) continue;
    m.label = studyLabelFromUid(m.studyUid);
    m.date = get(*d, DCM_StudyDate);
    m.modalities = get(*d, DCM_ModalitiesInStudy);
    m.description = withheld(*d, get(*d, DCM_StudyDescription));
    m.series = getInt(*d, DCM_NumberOfStudyRelatedSeries);
    m.instances = getInt(*d, DCM_NumberOfStudyRelatedInstances);
    out.push_back(std::move(m));
  }
  std::sort(out.begin(), out.end(), [](const StudyMatch& a, const StudyMatch& b) { return std::tie(a.date, a.label) < std::tie(b.date, b.label); });
  return out;
}

std::vector<SeriesMatch> findSeries(const Node& node, const LocalEntity& local, const std::string& studyUid, const std::string& seriesUid) {
  DcmDataset keys;
  keys.putAndInsertOFStringArray(DCM_QueryRetrieveLevel, "SERIES");
  keys.putAndInsertOFStringArray(DCM_StudyInstanceUID, studyUid.c_str());
  keys.putAndInsertOFStringArray(DCM_SeriesInstanceUID, seriesUid.c_str());
  keys.putAndInsertOFStringArray(DCM_SeriesDate, "");
  keys.putAndInsertOFStringArray(DCM_StudyDate, "");
  keys.putAndInsertOFStringArray(DCM_Modality, "");
  keys.putAndInsertOFStringArray(DCM_SeriesDescription, "");
  keys.putAndInsertOFStringArray(DCM_SeriesNumber, "");
  keys.putAndInsertOFStringArray(DCM_NumberOfSeriesRelatedInstances, "");
  askIdentity(keys);
  // Patient attributes are study-level keys: a node may leave them out of
  // series matches, so the study's are asked for once to withhold with.
  std::unique_ptr<DcmDataset> studyIdentity;
  if (!studyUid.empty()) {
    DcmDataset q;
    q.putAndInsertOFStringArray(DCM_QueryRetrieveLevel, "STUDY");
    q.putAndInsertOFStringArray(DCM_StudyInstanceUID, studyUid.c_str());
    askIdentity(q);
    auto matches = find(node, local, q);
    if (!matches.empty()) studyIdentity = std::move(matches.front());
  }
  std::vector<SeriesMatch> out;
  for (auto& d : find(node, local, keys)) {
    SeriesMatch m;
    m.studyUid = get(*d, DCM_StudyInstanceUID);
    m.seriesUid = get(*d, DCM_SeriesInstanceUID);
    if (m.seriesUid.empty()) continue;
    if (m.studyUid.empty()) m.studyUid = studyUid;
    m.label = m.studyUid.empty() ? std::string() : studyLabelFromUid(m.studyUid);
    m.date = get(*d, DCM_SeriesDate);
    if (m.date.empty()) m.date = get(*d, DCM_StudyDate);
    m.modality = get(*d, DCM_Modality);
    m.description = withheld(*d, get(*d, DCM_SeriesDescription));
    if (studyIdentity) m.description = withheld(*studyIdentity, m.description);
    m.number = getInt(*d, DCM_SeriesNumber);
    m.instances = getInt(*d, DCM_NumberOfSeriesRelatedInstances);
    out.push_back(std::move(m));
  }
  std::sort(out.begin(), out.end(), [](const SeriesMatch& a, const SeriesMatch& b) { return std::tie(a.label, a.number, a.seriesUid) < std::tie(b.label, b.number, b.seriesUid); });
  return out;
}

namespace {

// A hidden folder of the store that is removed unless it was moved into
// place. A retrieval that was killed cannot remove its own, which holds
// instances as they came (with the patient's identity, unless anonymised):
// each folder has a lock file beside it, held while its retrieval runs, and
// the next retrieval into the store removes every folder whose lock is free.
class Incoming {
public:
  explicit Incoming(const fs::path& store) {
    std::error_code ec;
    fs::create_directories(store, ec);
    if (ec) throw PacsError("The study store " + store.string() + " cannot be created: " + ec.message() + ".");
    removeAbandoned(store);
    std::random_device rd;
    for (int k = 0; k < 100 && dir_.empty(); ++k) {
      char name[64];
      std::snprintf(name, sizeof name, ".incoming-%08x", unsigned(rd()));
      const fs::path lock = store / (std::string(name) + ".lock");
      // Readable by all, so that another user's retrieval into a shared store can see it is held.
      const int fd = ::open(lock.c_str(), O_RDONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
      if (fd < 0) continue;
      if (::flock(fd, LOCK_EX | LOCK_NB) != 0 || !fs::create_directory(store / name, ec)) {
        ::close(fd);
        fs::remove(lock, ec);
        continue;
      }
      dir_ = store / name, lock_ = lock, lockFd_ = fd;
    }
    if (dir_.empty()) throw PacsError("No temporary folder could be made in the study store " + store.string() + ".");
  }
  ~Incoming() {
    std::error_code ec;
    fs::remove_all(dir_, ec);
    fs::remove(lock_, ec);
    ::close(lockFd_);
  }
  Incoming(const Incoming&) = delete;
  Incoming& operator=(const Incoming&) = delete;
  const fs::path& dir() const { return dir_; }

private:
  static void removeAbandoned(const fs::path& store) {
    std::error_code ec;
    std::vector<fs::path> folders;
    for (auto it = fs::directory_iterator(store, ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
      const std::string name = it->path().filename().string();
      if (name.rfind(".incoming-", 0) == 0 && it->is_directory(ec)) folders.push_back(it->path());
    }
    for (const auto& folder : folders) {
      const fs::path lock = folder.string() + ".lock";
      const int fd = ::open(lock.c_str(), O_RDONLY | O_CLOEXEC);
      if (fd < 0 && errno != ENOENT) continue;  // a lock we may not read: not known to be abandoned
      if (fd >= 0 && ::flock(fd, LOCK_EX | LOCK_NB) != 0) {
        ::close(fd);  // its retrieval still runs
        continue;
      }
      fs::remove_all(folder, ec);
      if (fd >= 0) {
        fs::remove(lock, ec);
        ::close(fd);
      }
    }
  }

  fs::path dir_, lock_;
  int lockFd_ = -1;
};

// Moves `from` to `to`, replacing a folder already there (the old one is
// renamed aside first, then removed).
void replaceFolder(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  fs::path aside;
  if (fs::exists(to, ec)) {
    aside = to.parent_path() / ("." + to.filename().string() + ".old-" + hex8(from.string()));
    fs::remove_all(aside, ec);
    fs::rename(to, aside, ec);
    if (ec) throw PacsError("The folder " + to.string() + " is in use and could not be replaced: " + ec.message() + ".");
  }
  fs::rename(from, to, ec);
  if (ec) {
    if (!aside.empty()) fs::rename(aside, to, ec);
    throw PacsError("The retrieved series could not be moved to " + to.string() + ".");
  }
  if (!aside.empty()) fs::remove_all(aside, ec);
}

} // namespace

static RetrieveResult retrieveWithin(const Node& node, const LocalEntity& local, const std::string& uid, const fs::path& store, Progress& progress,
                                     const RetrieveOptions& options) {
  if (uid.empty()) throw PacsError("No Study or Series Instance UID was given to retrieve.");
  // Which level the UID names (asked hierarchically: a series under its
  // study), and what to expect of each series.
  std::string studyUid;
  std::vector<SeriesMatch> series;
  bool wholeStudy = false;
  if (!options.studyUid.empty()) {
    studyUid = options.studyUid;
    wholeStudy = options.studyUid == uid;
    series = findSeries(node, local, studyUid, wholeStudy ? "" : uid);
  } else {
    StudyQuery q;
    q.studyUid = uid;
    if (!findStudies(node, local, q).empty()) {
      studyUid = uid, wholeStudy = true;
      series = findSeries(node, local, uid);
    } else {
      series = findSeries(node, local, "", uid);  // a relational query: some nodes refuse it (then pass studyUid)
      if (!series.empty()) studyUid = series.front().studyUid;
    }
  }
  if (series.empty()) throw PacsError(node.describe() + " holds no study or series with UID " + uid + ".");
  std::size_t expected = 0;
  std::map<std::string, std::string> folderOf;  // series UID -> its folder's name
  for (const auto& s : series) {
    expected += std::size_t(std::max(0, s.instances));
    folderOf[s.seriesUid] = seriesFolderName(s.number, s.seriesUid);
  }

  Incoming incoming(store);
  const fs::path staged = incoming.dir() / "study";
  std::unique_ptr<Anonymiser> anonymiser;
  if (options.anonymise) anonymiser = std::make_unique<Anonymiser>(options.mapping);
  std::size_t received = 0;
  std::atomic<std::size_t> announced{0};
  std::set<std::string> seriesReceived;
  std::string newStudyUid;
  progress.report(0, "retrieving: 0 of " + std::to_string(expected) + " instances");

  std::string wantedSeries;  // the series being transferred, under `wantedMutex` (C-MOVE stores on the receiver's thread)
  std::mutex wantedMutex;
  auto onStore = [&](DcmDataset& ds) -> Uint16 {
    progress.checkCancelled();
    const std::string seriesUid = get(ds, DCM_SeriesInstanceUID), sop = get(ds, DCM_SOPInstanceUID);
    if (seriesUid.empty() || sop.empty()) return STATUS_STORE_Error_CannotUnderstand;
    // Only what was asked for: anything else sent meanwhile is refused.
    {
      const std::lock_guard lock(wantedMutex);
      if (get(ds, DCM_StudyInstanceUID) != studyUid || seriesUid != wantedSeries) return STATUS_STORE_Refused_OutOfResources;
    }
    std::string folder = folderOf.count(seriesUid) ? folderOf[seriesUid] : seriesFolderName(getInt(ds, DCM_SeriesNumber), seriesUid);
    if (anonymiser) {
      anonymiser->apply(ds);
      newStudyUid = get(ds, DCM_StudyInstanceUID);
      // The folder is named from the new UID, never the original one.
      folder = seriesFolderName(getInt(ds, DCM_SeriesNumber), get(ds, DCM_SeriesInstanceUID));
    }
    const fs::path dir = staged / folder;
    std::error_code ec;
    fs::create_directories(dir, ec);
    const fs::path file = dir / (hex8(get(ds, DCM_SOPInstanceUID)) + "-" + std::to_string(received) + ".dcm");
    DcmFileFormat ff(&ds);  // a copy: the dataset stays with DCMTK
    const E_TransferSyntax xfer = ds.getOriginalXfer() == EXS_Unknown ? EXS_LittleEndianExplicit : ds.getOriginalXfer();
    if (ff.saveFile(file.c_str(), xfer).bad()) throw PacsError("a retrieved instance could not be written into the study store");
    ++received;
    seriesReceived.insert(folder);
    const std::size_t of = std::max(expected, announced.load());
    progress.report(of ? double(received) / double(of) : 0, "retrieving: " + std::to_string(received) + " of " + std::to_string(of) + " instances");
    return STATUS_Success;
  };

  const bool move = options.method == RetrieveOptions::Method::Move;
  const char* model = move ? UID_MOVEStudyRootQueryRetrieveInformationModel : UID_GETStudyRootQueryRetrieveInformationModel;
  std::unique_ptr<Receiver> receiver;
  std::thread listening;
  if (move) {
    receiver = std::make_unique<Receiver>(local, node.aeTitle, onStore);
    listening = std::thread([&] { receiver->run(); });
  }
  auto stopListening = [&] {
    if (!receiver) return;
    receiver->stop = true;
    if (listening.joinable()) listening.join();
  };
  struct Joiner {
    std::function<void()> f;
    ~Joiner() { f(); }
  } joiner{stopListening};

  Association a(node, local, {{model, uncompressed()}}, !move);
  const auto pc = a.context(model, move ? "retrieval by C-MOVE" : "retrieval by C-GET");
  if (!move) a.onStore = onStore;
  // Series by series (one association): a series of objects the workstation
  // does not take (reports, presentation states, raw data) is left out, not a
  // failure of the study.
  std::vector<std::string> skipped;
  std::size_t before = 0, announcedBefore = 0;
  for (const auto& s : series) {
    {
      const std::lock_guard lock(wantedMutex);
      wantedSeries = s.seriesUid;
    }
    DcmDataset keys;
    keys.putAndInsertOFStringArray(DCM_QueryRetrieveLevel, "SERIES");
    keys.putAndInsertOFStringArray(DCM_StudyInstanceUID, studyUid.c_str());
    keys.putAndInsertOFStringArray(DCM_SeriesInstanceUID, s.seriesUid.c_str());
    a.announced = 0, a.failed = 0, a.completed = 0, a.finalStatus = 0;
    OFList<RetrieveResponse*> responses;
    const OFCondition c = move ? a.sendMOVERequest(pc, local.aeTitle.c_str(), &keys, &responses) : a.sendCGETRequest(pc, &keys, &responses);
    for (auto* r : responses) delete r;
    announced = announcedBefore + a.announced;
    std::exception_ptr storeFailure = move ? receiver->failure : a.storeFailure;
    if (storeFailure) {
      a.markAborted();
      try {
        std::rethrow_exception(storeFailure);
      } catch (const Cancelled&) {
        throw;
      } catch (const std::exception& e) {
        throw PacsError("The retrieval stopped: " + std::string(e.what()) + "; nothing was kept.");
      }
    }
    const std::string of = std::to_string(received) + " of " + std::to_string(std::max(expected, announced.load()));
    if (c.bad()) {
      a.markAborted();
      throw PacsError("The retrieval stopped after " + of + " instances: " + a.what(c) + "; nothing was kept.");
    }
    const std::size_t got = received - before;
    // Refused before any sub-operation (0xA801 is "move destination unknown";
    // nodes also answer with other failure codes): the usual cause is that it
    // does not know where to send.
    if (move && got == 0 && a.completed == 0 && a.failed == 0 && a.finalStatus != STATUS_Success) {
      char code[16];
      std::snprintf(code, sizeof code, "0x%04x", unsigned(a.finalStatus));
      throw PacsError(node.describe() + " refused to move to us (status " + code + "): check that it knows our AE title '" + local.aeTitle +
                      "' at port " + std::to_string(local.port) + " as a move destination; nothing was kept.");
    }
    if (got == 0 && a.failed > 0 && a.completed == 0) {
      skipped.push_back(seriesFolderName(s.number, s.seriesUid));  // nothing of it is of a kind we take
    } else if (a.failed > 0 || (a.finalStatus != STATUS_Success && (a.finalStatus & 0xf000) != 0xb000) ||
               (s.instances > 0 && got < std::size_t(s.instances))) {
      throw PacsError(node.describe() + " sent " + of + " instances" + (a.failed ? " (" + std::to_string(a.failed) + " failed)" : std::string()) +
                      ": the retrieval is incomplete; nothing was kept.");
    }
    before = received, announcedBefore = announced;
  }
  stopListening();
  if (received == 0)
    throw PacsError(node.describe() + " sent no instance of a kind the workstation takes (images); nothing was kept.");

  RetrieveResult result;
  result.label = studyLabelFromUid(anonymiser ? newStudyUid : studyUid);
  result.folder = store / result.label;
  result.instances = received;
  result.skippedSeries = skipped.size();
  // The mapping first: once the study is in place, a later retrieval of its
  // other series must find it, and file them under the same new study.
  if (anonymiser && !options.mapping.empty()) {
    try {
      anonymiser->save();
    } catch (const std::exception& e) {
      throw PacsError("The UID mapping " + options.mapping.string() + " could not be written (" + e.what() + "); nothing was kept.");
    }
  }
  std::error_code ec;
  if (!fs::exists(result.folder, ec)) {
    // A new study: one rename, so it appears whole.
    fs::rename(staged, result.folder, ec);
    if (ec) throw PacsError("The retrieved study could not be moved into the study store: " + ec.message() + "; nothing was kept.");
  } else {
    // Series of a study already there: each replaces its namesake in one rename.
    for (const auto& folder : seriesReceived) replaceFolder(staged / folder, result.folder / folder);
  }
  progress.report(1, "retrieved " + std::to_string(received) + " instances");
  return result;
}

static std::size_t storeWithin(const Node& node, const LocalEntity& local, const std::vector<fs::path>& paths, Progress& progress) {
  quietDcmtk();
  struct Item {
    fs::path path;
    std::string sopClass, xfer;
  };
  std::vector<Item> items;
  auto add = [&](const fs::path& p) {
    DcmFileFormat ff;
    if (loadDicomFile(ff, p, 4096).bad()) return false;  // not DICOM: skipped in folders
    Item it{p, get(*ff.getDataset(), DCM_SOPClassUID), {}};
    const E_TransferSyntax x = ff.getDataset()->getOriginalXfer();
    it.xfer = DcmXfer(x).getXferID();
    if (it.sopClass.empty()) return false;
    items.push_back(std::move(it));
    return true;
  };
  for (const auto& p : paths) {
    std::error_code ec;
    if (fs::is_directory(p, ec)) {
      for (auto it = fs::recursive_directory_iterator(p, ec); !ec && it != fs::recursive_directory_iterator(); it.increment(ec))
        if (it->is_regular_file(ec)) add(it->path());
    } else if (!add(p)) {
      throw PacsError(p.string() + " is not a DICOM file that can be stored.");
    }
  }
  if (items.empty()) throw PacsError("No DICOM files were found to store.");
  std::map<std::string, std::set<std::string>> syntaxes;
  for (const auto& it : items) syntaxes[it.sopClass].insert(it.xfer);
  std::vector<std::pair<std::string, OFList<OFString>>> contexts;
  for (const auto& [cls, xfers] : syntaxes) {
    for (const auto& x : xfers) {  // each file's own syntax first, then the uncompressed ones
      OFList<OFString> ts;
      ts.push_back(x.c_str());
      contexts.emplace_back(cls, ts);
    }
    contexts.emplace_back(cls, uncompressed());
  }
  if (contexts.size() > 120) throw PacsError("Too many kinds of DICOM object to store in one association (" + std::to_string(contexts.size()) + ").");
  Association a(node, local, contexts);
  std::size_t stored = 0;
  for (const auto& it : items) {
    progress.checkCancelled();
    T_ASC_PresentationContextID pc = a.findPresentationContextID(it.sopClass.c_str(), it.xfer.c_str());
    if (pc == 0) pc = a.findAnyPresentationContextID(it.sopClass.c_str(), UID_LittleEndianExplicitTransferSyntax);
    if (pc == 0) pc = a.findAnyPresentationContextID(it.sopClass.c_str(), UID_LittleEndianImplicitTransferSyntax);
    if (pc == 0) throw PacsError(node.describe() + " does not accept " + it.path.string() + " (its SOP class or transfer syntax).");
    Uint16 status = 0;
    const OFCondition c = a.sendSTORERequest(pc, it.path.c_str(), nullptr, status);
    if (c.bad()) {
      a.markAborted();
      throw PacsError("Storing " + it.path.string() + " failed after " + std::to_string(stored) + " of " + std::to_string(items.size()) +
                      " files: " + a.what(c) + ".");
    }
    if (status != STATUS_Success && (status & 0xf000) != 0xb000) {
      char code[16];
      std::snprintf(code, sizeof code, "0x%04x", unsigned(status));
      throw PacsError(node.describe() + " refused " + it.path.string() + " (status " + code + ").");
    }
    ++stored;
    progress.report(double(stored) / double(items.size()), "storing: " + std::to_string(stored) + " of " + std::to_string(items.size()));
  }
  return stored;
}

RetrieveResult retrieve(const Node& node, const LocalEntity& local, const std::string& uid, const fs::path& store, Progress& progress,
                        const RetrieveOptions& options) {
  return cancellable(progress, node, [&] { return retrieveWithin(node, local, uid, store, progress, options); });
}

std::size_t store(const Node& node, const LocalEntity& local, const std::vector<fs::path>& paths, Progress& progress) {
  return cancellable(progress, node, [&] { return storeWithin(node, local, paths, progress); });
}

void echo(const Node& node, const LocalEntity& local, Progress& progress) {
  cancellable(progress, node, [&] {
    echo(node, local);
    return 0;
  });
}

std::vector<StudyMatch> findStudies(const Node& node, const LocalEntity& local, const StudyQuery& query, Progress& progress) {
  return cancellable(progress, node, [&] { return findStudies(node, local, query); });
}

std::vector<SeriesMatch> findSeries(const Node& node, const LocalEntity& local, const std::string& studyUid, const std::string& seriesUid,
                                    Progress& progress) {
  return cancellable(progress, node, [&] { return findSeries(node, local, studyUid, seriesUid); });
}

} // namespace motiontf::dicom::net
