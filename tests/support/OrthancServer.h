#pragma once
// A real Orthanc (Debian's `orthanc` package) for the PACS tests: its own
// configuration and storage in a scratch folder (in memory where /dev/shm
// exists), DICOM and HTTP on free loopback ports, started as a child
// process and stopped with it. Never the system service.
#include "TestData.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <csignal>
#include <fstream>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

extern char** environ;

namespace motiontf::test {

inline int freeLoopbackPort() {
  const int s = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof a;
  int port = -1;
  if (s >= 0 && bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 && getsockname(s, reinterpret_cast<sockaddr*>(&a), &len) == 0)
    port = ntohs(a.sin_port);
  if (s >= 0) close(s);
  return port;
}

inline bool portAccepts(int port) {
  const int s = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(std::uint16_t(port));
  const bool ok = s >= 0 && connect(s, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  if (s >= 0) close(s);
  return ok;
}

class OrthancServer {
public:
  static constexpr const char* kBinary = "/usr/sbin/Orthanc";
  static constexpr const char* kAeTitle = "ORTHANC";

  OrthancServer() : dir_(std::filesystem::exists("/dev/shm") ? "/dev/shm" : std::filesystem::temp_directory_path()) {
    if (access(kBinary, X_OK) != 0) throw std::runtime_error(std::string(kBinary) + " is missing: tools/install-deps.sh installs the orthanc package");
    std::filesystem::create_directories(dir_.path / "db");
    dicomPort_ = freeLoopbackPort();
    httpPort_ = freeLoopbackPort();
    movePort_ = freeLoopbackPort();
    const nlohmann::json config = {
        {"Name", "motiontf-test"}, {"StorageDirectory", (dir_.path / "db").string()}, {"IndexDirectory", (dir_.path / "db").string()},
        {"HttpPort", httpPort_}, {"DicomPort", dicomPort_}, {"DicomAet", kAeTitle}, {"DicomCheckCalledAet", true},
        {"RemoteAccessAllowed", false}, {"AuthenticationEnabled", false}, {"Plugins", nlohmann::json::array()},
        {"DicomAlwaysAllowEcho", true}, {"DicomAlwaysAllowStore", true}, {"DicomAlwaysAllowFind", true},
        {"DicomAlwaysAllowGet", true}, {"DicomAlwaysAllowMove", true}, {"SyncStorageArea", false}, {"StorageCompression", false},
        {"DicomModalities", {{"motiontf", {"MOTIONTF", "127.0.0.1", movePort_}}}}};
    std::ofstream(dir_.path / "orthanc.json") << config.dump(2);
    start();
  }
  ~OrthancServer() { stop(); }
  OrthancServer(const OrthancServer&) = delete;
  OrthancServer& operator=(const OrthancServer&) = delete;

  int dicomPort() const { return dicomPort_; }
  int httpPort() const { return httpPort_; }
  // The port Orthanc sends C-MOVE results to, for the AE title MOTIONTF.
  int movePort() const { return movePort_; }
  pid_t pid() const { return pid_; }

  // Starts it again on the same storage (after kill()).
  void start() {
    const std::string config = (dir_.path / "orthanc.json").string(), log = "--logfile=" + (dir_.path / "orthanc.log").string();
    char* argv[] = {const_cast<char*>(kBinary), const_cast<char*>(log.c_str()), const_cast<char*>(config.c_str()), nullptr};
    // The server dies with the test process (PR_SET_PDEATHSIG): a test that
    // crashes or is killed at its timeout leaves no Orthanc behind. Between
    // fork and exec the child makes async-signal-safe calls only.
    const pid_t parent = getpid();
    pid_ = fork();
    if (pid_ < 0) throw std::runtime_error("Orthanc could not be started");
    if (pid_ == 0) {
      const int null = open("/dev/null", O_WRONLY);
      if (null >= 0) dup2(null, 1), dup2(null, 2);
      if (prctl(PR_SET_PDEATHSIG, SIGKILL) != 0 || getppid() != parent) _exit(1);
      execve(kBinary, argv, environ);
      _exit(127);
    }
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (!(portAccepts(dicomPort_) && portAccepts(httpPort_))) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        throw std::runtime_error("Orthanc exited at start; its log is " + (dir_.path / "orthanc.log").string());
      }
      if (std::chrono::steady_clock::now() > deadline) throw std::runtime_error("Orthanc did not open its ports within 60 s");
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }
  // SIGKILL: the server dies at once, mid-transfer if there is one.
  void kill() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
      pid_ = -1;
    }
  }
  void stop() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGTERM);
    for (int k = 0; k < 200; ++k) {
      if (waitpid(pid_, nullptr, WNOHANG) == pid_) {
        pid_ = -1;
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    kill();
  }

  // GET on its REST API (loopback), parsed.
  nlohmann::json rest(const std::string& path) const {
    auto [rc, out] = runCommand("curl -sf http://127.0.0.1:" + std::to_string(httpPort_) + path);
    if (rc != 0) throw std::runtime_error("Orthanc's REST API did not answer " + path);
    return nlohmann::json::parse(out);
  }

private:
  struct Dir {
    std::filesystem::path path;
    explicit Dir(const std::filesystem::path& base) {
      std::random_device rd;
      path = base / ("motiontf-orthanc-" + std::to_string(rd()) + std::to_string(rd()));
      std::filesystem::create_directories(path);
    }
    ~Dir() {
      std::error_code ec;
      std::filesystem::remove_all(path, ec);
    }
  } dir_;
  int dicomPort_ = -1, httpPort_ = -1, movePort_ = -1;
  pid_t pid_ = -1;
};

} // namespace motiontf::test
