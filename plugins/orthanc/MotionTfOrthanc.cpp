// motiontf inside Orthanc: a plugin that serves the motion-moderated view of
// a stored cine series over Orthanc's REST API.
//
//   GET  /motiontf/series/{id}/info                 the cine geometry and label (JSON)
//   GET  /motiontf/series/{id}/loop?design=&size=WxH&format=mp4|webm|apng|dcm&beats=&chain=0|1
//   POST /motiontf/series/{id}/secondary-capture    body {"design": , "size": "WxH", "beats": , "chain": }:
//                                                   the loop as a DICOM secondary capture, stored
//                                                   as a new series of the same study
//   GET  /motiontf/series/{id}/player               a page that plays the loop in the browser
//   GET  /motiontf/jobs                             running jobs with their progress, and counters
//
// Instances are read through Orthanc's own REST API (never its storage
// folder) into a folder per series version in the plugin's work folder; a
// series that changes (instances added or removed) is another version, and
// the old folder is removed, as is the folder of a series deleted from
// Orthanc (with its study or patient too). The frames are made by the motiontf executable
// (`motiontf export`, the same frame pipeline and exporter as the
// workstation, headless), run as a child process: a render that crashes or
// is killed fails its request and nothing else. Motion is cached in the work
// folder by the motion cache, keyed by hashes of the series' content only.
// Requests for one series are served one at a time (so that concurrent
// requests compute its motion once), and at most `Workers` jobs run at once.
//
// Configuration (Orthanc's JSON): "MotionTF": { "Executable": "/usr/bin/motiontf",
//   "WorkDirectory": "/var/lib/orthanc/motiontf", "Workers": 2, "TimeoutSeconds": 900 }
#include <orthanc/OrthancCPlugin.h>

#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <cctype>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

OrthancPluginContext* context = nullptr;

struct Config {
  std::string executable = "motiontf";
  fs::path work;
  int workers = 2;
  int timeoutSeconds = 900;
} config;

// A failed request: the HTTP status and one sentence.
struct HttpError : std::runtime_error {
  int status;
  HttpError(int s, const std::string& what) : std::runtime_error(what), status(s) {}
};

std::string hex64(const std::string& s) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", (unsigned long long)h);
  return b;
}

// ---- Orthanc's REST API, in process.

std::string restGet(const std::string& uri) {
  OrthancPluginMemoryBuffer b{};
  if (OrthancPluginRestApiGet(context, &b, uri.c_str()) != OrthancPluginErrorCode_Success) throw HttpError(404, uri + " is not in this Orthanc.");
  std::string s(static_cast<const char*>(b.data), b.size);
  OrthancPluginFreeMemoryBuffer(context, &b);
  return s;
}

std::string restPost(const std::string& uri, const std::string& body) {
  OrthancPluginMemoryBuffer b{};
  const auto rc = OrthancPluginRestApiPost(context, &b, uri.c_str(), body.data(), std::uint32_t(body.size()));
  if (rc != OrthancPluginErrorCode_Success)
    throw HttpError(500, "Orthanc refused " + uri + " (" + OrthancPluginGetErrorDescription(context, rc) + ").");
  std::string s(static_cast<const char*>(b.data), b.size);
  OrthancPluginFreeMemoryBuffer(context, &b);
  return s;
}

void restDelete(const std::string& uri) { OrthancPluginRestApiDelete(context, uri.c_str()); }

// ---- Jobs: bounded, one series at a time, with progress.

class Workers {
public:
  void acquire() {
    std::unique_lock<std::mutex> l(m_);
    cv_.wait(l, [this] { return busy_ < config.workers; });
    ++busy_;
  }
  void release() {
    {
      std::lock_guard<std::mutex> l(m_);
      --busy_;
    }
    cv_.notify_one();
  }

private:
  std::mutex m_;
  std::condition_variable cv_;
  int busy_ = 0;
} workers;

struct Job {
  std::string series, kind, what;
  int percent = 0;
  pid_t pid = 0;
  std::chrono::steady_clock::time_point started;
};
std::mutex jobsMutex;
std::map<int, Job> jobs;
int nextJob = 1;
std::atomic<int> motionComputed{0}, motionReused{0}, requestsServed{0}, requestsFailed{0};

std::mutex seriesLocksMutex;
std::map<std::string, std::shared_ptr<std::mutex>> seriesLocks;

std::shared_ptr<std::mutex> lockFor(const std::string& series) {
  std::lock_guard<std::mutex> l(seriesLocksMutex);
  auto& m = seriesLocks[series];
  if (!m) m = std::make_shared<std::mutex>();
  return m;
}

// A job's record while it runs.
class JobScope {
public:
  JobScope(const std::string& series, const std::string& kind) {
    std::lock_guard<std::mutex> l(jobsMutex);
    id_ = nextJob++;
    jobs[id_] = {series, kind, "waiting", 0, 0, std::chrono::steady_clock::now()};
  }
  ~JobScope() {
    std::lock_guard<std::mutex> l(jobsMutex);
    jobs.erase(id_);
  }
  template <typename F> void update(F f) {
    std::lock_guard<std::mutex> l(jobsMutex);
    f(jobs[id_]);
  }

private:
  int id_ = 0;
};

struct RunResult {
  int exitCode = -1;
  int signal = 0;
  std::string output;    // stdout
  std::string sentence;  // the last "motiontf: ..." line of stderr
  bool motionComputed = false, motionFromCache = false;
};

// Runs the motiontf executable with `args`; progress lines ("... NN%") go to the job.
RunResult runMotiontf(const std::vector<std::string>& args, JobScope& job) {
  std::vector<std::string> argv = {config.executable};
  argv.insert(argv.end(), args.begin(), args.end());
  std::vector<char*> cargv;
  for (auto& a : argv) cargv.push_back(a.data());
  cargv.push_back(nullptr);
  std::vector<std::string> env;
  for (char** e = environ; *e; ++e)
    if (std::strncmp(*e, "MOTIONTF_CACHE_DIR=", 19) != 0) env.emplace_back(*e);
  env.push_back("MOTIONTF_CACHE_DIR=" + (config.work / "motion-cache").string());
  env.push_back("QT_QPA_PLATFORM=offscreen");
  std::vector<char*> cenv;
  for (auto& e : env) cenv.push_back(e.data());
  cenv.push_back(nullptr);

  int out[2] = {-1, -1}, err[2] = {-1, -1};
  if (pipe2(out, O_CLOEXEC) != 0 || pipe2(err, O_CLOEXEC) != 0) {
    for (int fd : {out[0], out[1], err[0], err[1]})
      if (fd >= 0) close(fd);
    throw HttpError(500, "the plugin could not make a pipe.");
  }
  // The child runs in its own process group (a kill reaches whatever it
  // started) and in an empty folder (a design name is never a file there).
  const std::string cwd = (config.work / "tmp").string();
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_adddup2(&fa, out[1], 1);
  posix_spawn_file_actions_adddup2(&fa, err[1], 2);
  posix_spawn_file_actions_addchdir_np(&fa, cwd.c_str());
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t none;
  sigemptyset(&none);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setpgroup(&attr, 0);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETPGROUP);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, config.executable.c_str(), &fa, &attr, cargv.data(), cenv.data());
  posix_spawn_file_actions_destroy(&fa);
  posix_spawnattr_destroy(&attr);
  close(out[1]);
  close(err[1]);
  if (rc != 0) {
    close(out[0]);
    close(err[0]);
    throw HttpError(500, "the motiontf executable (" + config.executable + ") could not be started: " + std::strerror(rc) + ".");
  }
  // Whatever happens below, the pipes are closed and the child is reaped.
  struct Child {
    pid_t pid;
    int out, err;
    int status = 0;
    bool reaped = false;
    ~Child() {
      close(out);
      close(err);
      if (!reaped) {
        kill(-pid, SIGKILL);
        waitpid(pid, &status, 0);
      }
    }
  } child{pid, out[0], err[0]};
  job.update([&](Job& j) { j.pid = pid, j.what = "starting"; });
  RunResult r;
  std::string errText, line;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(config.timeoutSeconds);
  std::chrono::steady_clock::time_point killedAt{};
  bool outOpen = true, errOpen = true, timedOut = false;
  while (outOpen || errOpen) {
    pollfd fds[2] = {{child.out, short(outOpen ? POLLIN : 0), 0}, {child.err, short(errOpen ? POLLIN : 0), 0}};
    poll(fds, 2, 500);
    char b[4096];
    if (outOpen && (fds[0].revents & (POLLIN | POLLHUP))) {
      const ssize_t n = read(child.out, b, sizeof b);
      if (n <= 0) outOpen = false;
      else r.output.append(b, std::size_t(n));
    }
    if (errOpen && (fds[1].revents & (POLLIN | POLLHUP))) {
      const ssize_t n = read(child.err, b, sizeof b);
      if (n <= 0) errOpen = false;
      else errText.append(b, std::size_t(n));
      // Progress: the last complete line, when it ends in " NN%".
      const std::size_t end = errText.find_last_of("\r\n");
      if (end != std::string::npos && end > 0) {
        const std::size_t start = errText.find_last_of("\r\n", end - 1);
        const std::string last = errText.substr(start == std::string::npos ? 0 : start + 1, end - (start == std::string::npos ? 0 : start + 1));
        const std::size_t pct = last.size() > 1 && last.back() == '%' ? last.find_last_of(' ') : std::string::npos;
        if (pct != std::string::npos && pct + 2 < last.size() && pct + 5 >= last.size()) {
          const std::string digits = last.substr(pct + 1, last.size() - pct - 2);
          if (!digits.empty() && std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; }))
            job.update([&](Job& j) { j.what = last.substr(0, pct), j.percent = std::stoi(digits); });
        }
      }
      if (errText.size() > (1u << 20)) errText.erase(0, errText.size() - (1u << 19));  // a chatty child stays bounded
    }
    const auto now = std::chrono::steady_clock::now();
    if (now > deadline && !timedOut) {
      timedOut = true;
      killedAt = now;
      kill(-pid, SIGKILL);
    }
    if (timedOut && now - killedAt > std::chrono::seconds(5)) break;  // something still holds the pipes
  }
  if (timedOut) kill(-pid, SIGKILL);
  waitpid(pid, &child.status, 0);
  child.reaped = true;
  const int status = child.status;
  if (WIFEXITED(status)) r.exitCode = WEXITSTATUS(status);
  else if (WIFSIGNALED(status)) r.signal = WTERMSIG(status);
  std::istringstream lines(errText);
  while (std::getline(lines, line, '\n')) {
    for (auto& c : line)
      if (c == '\r') c = '\n';
    const auto cut = line.find_last_of('\n');
    const std::string l = cut == std::string::npos ? line : line.substr(cut + 1);
    // After a progress line that ends without a newline, the sentence can follow on the same line.
    if (const auto at = l.find("motiontf: "); at != std::string::npos) r.sentence = l.substr(at + 10);
    if (l.find("motion: computed and cached") != std::string::npos) r.motionComputed = true;
    if (l.find("motion: from the cache") != std::string::npos) r.motionFromCache = true;
  }
  // The plugin's work folder is nobody's business: a path into a series
  // folder ("WORK/series/ID/VERSION/...") reads "series ID".
  const std::string prefix = (config.work / "series").string() + "/";
  for (std::size_t at = r.sentence.find(prefix); at != std::string::npos; at = r.sentence.find(prefix, at)) {
    const std::size_t idStart = at + prefix.size(), idEnd = r.sentence.find('/', idStart);
    std::size_t end = r.sentence.find(' ', idStart);
    if (end == std::string::npos) end = r.sentence.size();
    const std::string id = r.sentence.substr(idStart, std::min(idEnd, end) - idStart);
    r.sentence.replace(at, end - at, "series " + id);
    at += 7 + id.size();
  }
  if (timedOut) throw HttpError(500, "the render job ran past " + std::to_string(config.timeoutSeconds) + " s and was stopped.");
  if (r.signal) throw HttpError(500, std::string("the render job was killed (signal ") + std::to_string(r.signal) + ", " + strsignal(r.signal) + "); nothing was made.");
  if (r.exitCode == 2) throw HttpError(400, r.sentence.empty() ? "the series or the request was refused." : r.sentence);
  if (r.exitCode != 0) throw HttpError(500, "the render job failed" + (r.sentence.empty() ? std::string(".") : ": " + r.sentence));
  if (r.motionComputed) ++motionComputed;
  if (r.motionFromCache) ++motionReused;
  return r;
}

// ---- A series' instances as a folder of DICOM files.

fs::path temporaryName(const fs::path& dir, const std::string& stem) {
  static std::mt19937_64 rng{std::random_device{}()};
  static std::mutex m;
  std::lock_guard<std::mutex> l(m);
  return dir / ("." + stem + ".partial-" + std::to_string(getpid()) + "-" + std::to_string(rng() % 1000000000ull));
}

// Marks a series folder whose instances came de-identified; at start, a
// folder without it is removed.
constexpr const char* kDeidentified = ".deidentified";

fs::path materialise(const std::string& series, JobScope& job) {
  json s;
  try {
    s = json::parse(restGet("/series/" + series));
  } catch (const HttpError&) {
    throw HttpError(404, "there is no series " + series + " in this Orthanc.");
  }
  std::vector<std::string> instances = s.value("Instances", std::vector<std::string>{});
  std::sort(instances.begin(), instances.end());
  if (instances.empty()) throw HttpError(400, "series " + series + " holds no instances.");
  std::string all = series;
  for (const auto& i : instances) all += "," + i;
  const std::string version = hex64(all);
  const fs::path root = config.work / "series" / series;
  const fs::path dir = root / version;
  std::error_code ec;
  if (fs::exists(dir / ".complete", ec)) return dir;  // made by this plugin, so de-identified: others went at start
  fs::create_directories(root, ec);
  // Another version of this series (it changed): no longer of use.
  for (const auto& e : fs::directory_iterator(root, ec))
    if (e.path().filename() != version) fs::remove_all(e.path(), ec);
  const fs::path tmp = temporaryName(root, version);
  fs::create_directories(tmp);
  auto written = [&](const fs::path& file, const std::string& bytes) {
    std::ofstream o(file, std::ios::binary);
    o.write(bytes.data(), std::streamsize(bytes.size()));
    o.close();
    return bool(o);
  };
  // Each instance comes de-identified by Orthanc (DICOM PS3.15's basic
  // profile, not stored): the work folder never holds a patient's identity.
  // Its UIDs stay, so the series, its frame of reference and the exports
  // are those of the original.
  const std::string deidentify =
      json{{"Keep", {"StudyInstanceUID", "SeriesInstanceUID", "SOPInstanceUID", "FrameOfReferenceUID"}}, {"Force", true}}.dump();
  try {
    std::size_t k = 0;
    for (const auto& i : instances) {
      job.update([&](Job& j) { j.what = "reading instances from Orthanc", j.percent = int(100 * k / instances.size()); });
      if (!written(tmp / (i + ".dcm"), restPost("/instances/" + i + "/anonymize", deidentify)))
        throw HttpError(500, "the plugin's work folder could not be written (disk full?).");
      ++k;
    }
    if (!written(tmp / kDeidentified, "PS3.15 basic profile, by Orthanc\n") || !written(tmp / ".complete", std::to_string(instances.size()) + "\n"))
      throw HttpError(500, "the plugin's work folder could not be written (disk full?).");
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
  fs::rename(tmp, dir, ec);
  if (ec) fs::remove_all(tmp, ec);  // another request finished it first
  return dir;
}

// ---- Requests.

// Names checked by hand (std::regex recurses per character on long input).
bool isPresetName(const std::string& s) {
  return !s.empty() && s.size() <= 64 && std::isalnum((unsigned char)s[0]) &&
         std::all_of(s.begin(), s.end(), [](char c) { return std::isalnum((unsigned char)c) || c == '-' || c == '_'; });
}
bool isOrthancId(const std::string& s) {
  return !s.empty() && s.size() <= 64 && std::all_of(s.begin(), s.end(), [](char c) { return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f') || c == '-'; });
}

// A request's parameters: a GET's from its query; a POST's from its body, a
// JSON object (Orthanc hands a plugin the query of GET requests only, so a
// POST's query would be dropped without a word).
class RequestArgs {
public:
  explicit RequestArgs(const OrthancPluginHttpRequest* r) {
    if (r->method == OrthancPluginHttpMethod_Get) {
      for (std::uint32_t i = 0; i < r->getCount; ++i) values_[r->getKeys[i]] = r->getValues[i];
      return;
    }
    const std::string body(static_cast<const char*>(r->body), r->bodySize);
    if (body.find_first_not_of(" \t\r\n") == std::string::npos) return;
    const json j = json::parse(body, nullptr, false);
    if (!j.is_object())
      throw HttpError(400, "the parameters of a POST go in its body as a JSON object, such as {\"design\": \"fig3a-intensity\", \"size\": \"256x256\"}.");
    for (const auto& [k, v] : j.items()) {
      if (v.is_string()) values_[k] = v.get<std::string>();
      else if (v.is_number_integer()) values_[k] = std::to_string(v.get<long long>());
      else if (v.is_boolean()) values_[k] = v.get<bool>() ? "1" : "0";
      else throw HttpError(400, "the parameter " + k.substr(0, 64) + " must be a string or a whole number.");
    }
  }
  // Every parameter given must be one the request knows.
  void allowOnly(const std::vector<std::string>& known) const {
    for (const auto& [k, v] : values_)
      if (std::find(known.begin(), known.end(), k) == known.end()) {
        std::string list;
        for (const auto& n : known) list += (list.empty() ? "" : ", ") + n;
        throw HttpError(400, "unknown parameter '" + k.substr(0, 64) + "'; this request takes " + list + ".");
      }
  }
  std::string get(const std::string& key, const std::string& fallback) const {
    const auto it = values_.find(key);
    return it == values_.end() ? fallback : it->second;
  }

private:
  std::map<std::string, std::string> values_;
};

struct LoopRequest {
  std::string design = "fig8c-motion-times-intensity", format = "mp4";
  int width = 512, height = 512, beats = 1;
  bool chain = true;
  double azimuth = 30, elevation = 25;
};

int intArg(const std::string& s, const char* what, int lo, int hi) {
  char* end = nullptr;
  const long v = std::strtol(s.c_str(), &end, 10);
  if (s.empty() || *end || v < lo || v > hi) throw HttpError(400, std::string(what) + " must be a whole number from " + std::to_string(lo) + " to " + std::to_string(hi) + ".");
  return int(v);
}

LoopRequest parseLoop(const OrthancPluginHttpRequest* r, const std::string& defaultFormat, bool formatFixed) {
  const RequestArgs args(r);
  std::vector<std::string> known = {"design", "size", "beats", "chain", "azimuth", "elevation"};
  if (!formatFixed) known.push_back("format");
  args.allowOnly(known);
  LoopRequest q;
  q.design = args.get("design", q.design);
  // Preset names only: a path would let a request read the server's files.
  if (!isPresetName(q.design)) throw HttpError(400, "design must be a preset name (letters, digits, - and _).");
  q.format = args.get("format", defaultFormat);
  if (q.format != "mp4" && q.format != "webm" && q.format != "apng" && q.format != "dcm") throw HttpError(400, "format must be mp4, webm, apng or dcm.");
  const std::string size = args.get("size", "512x512");
  const auto x = size.find('x');
  if (x == std::string::npos) throw HttpError(400, "size must be WIDTHxHEIGHT, such as 512x512.");
  q.width = intArg(size.substr(0, x), "the width", 16, 3840);
  q.height = intArg(size.substr(x + 1), "the height", 16, 2160);
  q.beats = intArg(args.get("beats", "1"), "beats", 1, 10);
  const std::string chain = args.get("chain", "1");
  if (chain != "0" && chain != "1") throw HttpError(400, "chain must be 0 or 1.");
  q.chain = chain == "1";
  q.azimuth = intArg(args.get("azimuth", "30"), "azimuth", -360, 360);
  q.elevation = intArg(args.get("elevation", "25"), "elevation", -90, 90);
  return q;
}

// The loop of a series as a file (in a temporary folder the caller removes).
fs::path renderLoop(const std::string& series, const LoopRequest& q, const fs::path& tmp, JobScope& job) {
  const fs::path dir = materialise(series, job);
  const fs::path out = tmp / ("loop." + q.format);
  std::vector<std::string> args = {"export", dir.string(), "--design", q.design, "--out", out.string(), "--size", std::to_string(q.width),
                                   std::to_string(q.height), "--beats", std::to_string(q.beats), "--azimuth", std::to_string(q.azimuth),
                                   "--elevation", std::to_string(q.elevation)};
  if (!q.chain) args.push_back("--no-chain");
  runMotiontf(args, job);
  return out;
}

std::string readFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

struct TempDir {
  fs::path path;
  TempDir() {
    path = temporaryName(config.work / "tmp", "request");
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

void answerJson(OrthancPluginRestOutput* output, const json& j) {
  const std::string s = j.dump(2);
  OrthancPluginAnswerBuffer(context, output, s.data(), std::uint32_t(s.size()), "application/json");
}

// Every route: another method than its own is refused, errors become their
// status with {"error": sentence}; nothing escapes into Orthanc.
template <typename F>
OrthancPluginErrorCode guarded(OrthancPluginRestOutput* output, const char* url, const OrthancPluginHttpRequest* r, OrthancPluginHttpMethod method, F body) {
  if (r->method != method) {
    OrthancPluginSendMethodNotAllowed(context, output, method == OrthancPluginHttpMethod_Post ? "POST" : "GET");
    return OrthancPluginErrorCode_Success;
  }
  try {
    body();
    ++requestsServed;
  } catch (const HttpError& e) {
    ++requestsFailed;
    const std::string s = json{{"error", e.what()}, {"status", e.status}}.dump();
    OrthancPluginLogWarning(context, (std::string("motiontf: ") + url + ": " + e.what()).c_str());
    OrthancPluginSendHttpStatus(context, output, std::uint16_t(e.status), s.data(), std::uint32_t(s.size()));
  } catch (const std::exception& e) {
    ++requestsFailed;
    const std::string s = json{{"error", std::string("the plugin failed: ") + e.what()}, {"status", 500}}.dump();
    OrthancPluginLogError(context, (std::string("motiontf: ") + url + ": " + e.what()).c_str());
    OrthancPluginSendHttpStatus(context, output, 500, s.data(), std::uint32_t(s.size()));
  }
  return OrthancPluginErrorCode_Success;
}

// A job on one series: a worker, then the series' own lock.
template <typename F> void seriesJob(const std::string& series, const std::string& kind, F body) {
  if (!isOrthancId(series)) throw HttpError(404, "there is no series " + series + " in this Orthanc.");
  JobScope job(series, kind);
  // The series first: requests waiting for their series hold no worker.
  const auto lock = lockFor(series);
  std::lock_guard<std::mutex> serial(*lock);
  workers.acquire();
  struct Release {
    ~Release() { workers.release(); }
  } release;
  body(job);
}

OrthancPluginErrorCode onInfo(OrthancPluginRestOutput* output, const char* url, const OrthancPluginHttpRequest* r) {
  return guarded(output, url, r, OrthancPluginHttpMethod_Get, [&] {
    const std::string series = r->groups[0];
    seriesJob(series, "info", [&](JobScope& job) {
      const fs::path dir = materialise(series, job);
      const RunResult res = runMotiontf({"info", "--json", "--load", dir.string()}, job);
      json j = json::parse(res.output);
      j.erase("path");  // the plugin's work folder is nobody's business
      answerJson(output, {{"series", series}, {"motiontf", j}});
    });
  });
}

const char* mimeOf(const std::string& format) {
  if (format == "mp4") return "video/mp4";
  if (format == "webm") return "video/webm";
  if (format == "apng") return "image/apng";
  return "application/dicom";
}

OrthancPluginErrorCode onLoop(OrthancPluginRestOutput* output, const char* url, const OrthancPluginHttpRequest* r) {
  return guarded(output, url, r, OrthancPluginHttpMethod_Get, [&] {
    const std::string series = r->groups[0];
    const LoopRequest q = parseLoop(r, "mp4", false);
    seriesJob(series, "loop", [&](JobScope& job) {
      TempDir tmp;
      const std::string bytes = readFile(renderLoop(series, q, tmp.path, job));
      OrthancPluginAnswerBuffer(context, output, bytes.data(), std::uint32_t(bytes.size()), mimeOf(q.format));
    });
  });
}

// The secondary capture is exported without identity (the pseudonym only);
// Orthanc then files it under the source study: a copy with the study's
// patient and study attributes, made by Orthanc, replaces the upload. The
// identity never leaves Orthanc.
OrthancPluginErrorCode onSecondaryCapture(OrthancPluginRestOutput* output, const char* url, const OrthancPluginHttpRequest* r) {
  return guarded(output, url, r, OrthancPluginHttpMethod_Post, [&] {
    const std::string series = r->groups[0];
    const LoopRequest q = parseLoop(r, "dcm", true);
    seriesJob(series, "secondary-capture", [&](JobScope& job) {
      TempDir tmp;
      const std::string bytes = readFile(renderLoop(series, q, tmp.path, job));
      const json source = json::parse(restGet("/series/" + series));
      const json study = json::parse(restGet("/studies/" + source.at("ParentStudy").get<std::string>()));
      const json uploaded = json::parse(restPost("/instances", bytes));
      const std::string upload = uploaded.at("ID").get<std::string>();
      json modified;
      try {
        const json patientTags = study.value("PatientMainDicomTags", json::object());
        // The copy carries the study's identity, so it no longer says it was de-identified.
        const json replace = {{"PatientID", patientTags.value("PatientID", "")},
                              {"PatientName", patientTags.value("PatientName", "")},
                              {"StudyInstanceUID", study.at("MainDicomTags").value("StudyInstanceUID", "")},
                              {"PatientIdentityRemoved", "NO"}};
        // Instance by instance (one here: the multi-frame capture), as Orthanc
        // modifies patient attributes only below the patient level.
        const std::string modifiedBytes =
            restPost("/instances/" + upload + "/modify",
                     json{{"Replace", replace}, {"Remove", {"DeidentificationMethod", "DeidentificationMethodCodeSequence"}}, {"Force", true},
                          {"Keep", {"SeriesInstanceUID", "SOPInstanceUID"}}}
                         .dump());
        restDelete("/instances/" + upload);  // the upload as it came, under the pseudonym (its empty parents go with it)
        const json stored = json::parse(restPost("/instances", modifiedBytes));
        modified = {{"ID", stored.at("ParentSeries")}};
      } catch (...) {
        restDelete("/instances/" + upload);
        throw;
      }
      answerJson(output, {{"series", modified.at("ID")}, {"study", source.at("ParentStudy")}, {"sourceSeries", series}});
    });
  });
}

OrthancPluginErrorCode onPlayer(OrthancPluginRestOutput* output, const char* url, const OrthancPluginHttpRequest* r) {
  return guarded(output, url, r, OrthancPluginHttpMethod_Get, [&] {
    const std::string series = r->groups[0];
    if (!isOrthancId(series)) throw HttpError(404, "there is no series " + series + " in this Orthanc.");
    const std::string page = R"(<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>motiontf loop</title>
<style>body{background:#111;color:#ddd;font-family:sans-serif;margin:1.5em} video{display:block;margin-top:1em;max-width:100%}
#status{margin-top:.5em;color:#aaa}</style></head><body>
<h3>motiontf: motion-moderated loop</h3>
<label>Design <select id="design">
<option>fig8c-motion-times-intensity</option><option>fig3a-intensity</option><option>fig3b-intensity-gradient</option>
<option>fig3c-motion</option><option>fig9-colour-motion</option><option>fig9-colour-motion-times-intensity</option>
<option>fig9-colour-motion-times-lut</option><option>fig10-standard-dvr</option><option>fig10-motion-red-green</option>
<option>fig11-motion-gradient</option><option>evidence-times-intensity</option></select></label>
<label>Size <select id="size"><option>512x512</option><option>768x768</option><option>1024x1024</option></select></label>
<label><input type="checkbox" id="chain" checked> chain of flow</label>
<button id="play">Render and play</button><div id="status"></div>
<video id="video" controls loop autoplay muted></video>
<script>
const series = ")" + series + R"(";
const status = document.getElementById('status');
document.getElementById('play').onclick = async () => {
  const q = new URLSearchParams({design: design.value, size: size.value, format: 'webm', chain: chain.checked ? '1' : '0'});
  status.textContent = 'Rendering (the first time computes the motion)...';
  const poll = setInterval(async () => {
    const j = await (await fetch('../../../jobs')).json();
    const mine = j.jobs.filter(x => x.series === series);
    if (mine.length) status.textContent = mine[0].what + ' ' + mine[0].percent + '%';
  }, 500);
  try {
    const r = await fetch('loop?' + q);
    if (!r.ok) { status.textContent = (await r.json()).error; return; }
    video.src = URL.createObjectURL(await r.blob());
    status.textContent = '';
  } finally { clearInterval(poll); }
};
</script></body></html>
)";
    OrthancPluginAnswerBuffer(context, output, page.data(), std::uint32_t(page.size()), "text/html; charset=utf-8");
  });
}

OrthancPluginErrorCode onJobs(OrthancPluginRestOutput* output, const char* url, const OrthancPluginHttpRequest* r) {
  return guarded(output, url, r, OrthancPluginHttpMethod_Get, [&] {
    json list = json::array();
    {
      std::lock_guard<std::mutex> l(jobsMutex);
      const auto now = std::chrono::steady_clock::now();
      for (const auto& [id, j] : jobs)
        list.push_back({{"id", id}, {"series", j.series}, {"kind", j.kind}, {"what", j.what}, {"percent", j.percent},
                        {"seconds", std::chrono::duration<double>(now - j.started).count()}, {"pid", j.pid}});
    }
    answerJson(output, {{"jobs", list}, {"workers", config.workers}, {"motionComputed", motionComputed.load()},
                        {"motionFromCache", motionReused.load()}, {"requestsServed", requestsServed.load()}, {"requestsFailed", requestsFailed.load()}});
  });
}

const char* kExplorerScript = R"(
$('#series').live('pagebeforeshow', function() {
  $('#motiontf-loop').remove();
  var b = $('<a>').attr('id', 'motiontf-loop').attr('data-role', 'button').attr('data-icon', 'arrow-r')
    .attr('data-theme', 'e').text('motiontf: play the motion loop');
  b.insertBefore($('#series-delete').parent().parent());
  b.button();
  b.click(function() {
    window.open('../motiontf/series/' + $.mobile.pageData.uuid + '/player');
  });
});
)";

// Copies of series that Orthanc no longer holds (deleted: the series, or
// its study or patient) are removed from the work folder, each under its
// series' lock. On a thread of its own, woken by Orthanc's change callback,
// which must return at once and may not wait on the REST API.
class DeletedSeriesSweeper {
public:
  void wake() {
    {
      std::lock_guard<std::mutex> l(m_);
      due_ = true;
      if (!thread_.joinable()) thread_ = std::thread([this] { run(); });
    }
    cv_.notify_all();
  }
  void stop() {
    {
      std::lock_guard<std::mutex> l(m_);
      stop_ = true;
    }
    cv_.notify_all();
    if (thread_.joinable()) thread_.join();
  }

private:
  void run() {
    std::unique_lock<std::mutex> l(m_);
    for (;;) {
      cv_.wait(l, [this] { return stop_ || due_; });
      if (stop_) return;
      due_ = false;
      l.unlock();
      try {
        sweep();
      } catch (...) {
        // A sweep that failed leaves copies for the next one; Orthanc goes on.
      }
      l.lock();
    }
  }
  // Known to be gone: Orthanc answered that it has no such series (any
  // other failure, a busy database, leaves the copy).
  static bool knownDeleted(const std::string& series) {
    OrthancPluginMemoryBuffer b{};
    const auto rc = OrthancPluginRestApiGet(context, &b, ("/series/" + series).c_str());
    if (rc == OrthancPluginErrorCode_Success) OrthancPluginFreeMemoryBuffer(context, &b);
    return rc == OrthancPluginErrorCode_UnknownResource || rc == OrthancPluginErrorCode_InexistentItem;
  }
  static void sweep() {
    std::error_code ec;
    std::vector<std::string> kept;
    for (auto it = fs::directory_iterator(config.work / "series", ec); !ec && it != fs::directory_iterator(); it.increment(ec))
      if (it->is_directory(ec) && isOrthancId(it->path().filename().string())) kept.push_back(it->path().filename().string());
    for (const auto& series : kept) {
      if (!knownDeleted(series)) continue;
      const auto lock = lockFor(series);
      std::lock_guard<std::mutex> serial(*lock);
      if (knownDeleted(series)) fs::remove_all(config.work / "series" / series, ec);  // again, under the lock: not sent anew meanwhile
    }
  }
  std::mutex m_;
  std::condition_variable cv_;
  bool due_ = false, stop_ = false;
  std::thread thread_;
};
DeletedSeriesSweeper sweeper;

OrthancPluginErrorCode onChange(OrthancPluginChangeType change, OrthancPluginResourceType type, const char*) {
  if (change == OrthancPluginChangeType_Deleted &&
      (type == OrthancPluginResourceType_Series || type == OrthancPluginResourceType_Study || type == OrthancPluginResourceType_Patient))
    sweeper.wake();
  return OrthancPluginErrorCode_Success;
}

} // namespace

extern "C" {

ORTHANC_PLUGINS_API int32_t OrthancPluginInitialize(OrthancPluginContext* c) {
  context = c;
  if (!OrthancPluginCheckVersion(c)) {
    OrthancPluginLogError(c, "motiontf: this Orthanc is older than the plugin SDK it was built with");
    return -1;
  }
  try {
    char* text = OrthancPluginGetConfiguration(c);
    const json all = json::parse(text ? text : "{}");
    if (text) OrthancPluginFreeString(c, text);
    const json mine = all.value("MotionTF", json::object());
    config.executable = mine.value("Executable", config.executable);
    config.work = mine.value("WorkDirectory", (fs::temp_directory_path() / ("motiontf-orthanc-" + std::to_string(getuid()))).string());
    config.workers = std::clamp(mine.value("Workers", config.workers), 1, 64);
    config.timeoutSeconds = std::clamp(mine.value("TimeoutSeconds", config.timeoutSeconds), 10, 24 * 3600);
    fs::create_directories(config.work / "tmp");
    // It holds the series' instances: ours alone, and not a folder someone else made.
    struct stat st {};
    if (stat(config.work.c_str(), &st) != 0 || st.st_uid != geteuid())
      throw std::runtime_error(config.work.string() + " is not owned by Orthanc's user");
    fs::permissions(config.work, fs::perms::owner_all, fs::perm_options::replace);
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(config.work / "tmp", ec)) fs::remove_all(e.path(), ec);  // from a previous run
    for (const auto& s : fs::directory_iterator(config.work / "series", ec))  // copies not known to be de-identified
      for (const auto& v : fs::directory_iterator(s.path(), ec))
        if (!fs::exists(v.path() / kDeidentified, ec)) fs::remove_all(v.path(), ec);
  } catch (const std::exception& e) {
    OrthancPluginLogError(c, (std::string("motiontf: bad \"MotionTF\" configuration: ") + e.what()).c_str());
    return -1;
  }
  OrthancPluginSetDescription(c, "motiontf: motion-moderated volume rendering of cine MRI series, as loops and secondary captures");
  OrthancPluginRegisterRestCallbackNoLock(c, "/motiontf/series/([^/]+)/info", onInfo);
  OrthancPluginRegisterRestCallbackNoLock(c, "/motiontf/series/([^/]+)/loop", onLoop);
  OrthancPluginRegisterRestCallbackNoLock(c, "/motiontf/series/([^/]+)/secondary-capture", onSecondaryCapture);
  OrthancPluginRegisterRestCallbackNoLock(c, "/motiontf/series/([^/]+)/player", onPlayer);
  OrthancPluginRegisterRestCallbackNoLock(c, "/motiontf/jobs", onJobs);
  OrthancPluginRegisterOnChangeCallback(c, onChange);
  OrthancPluginExtendOrthancExplorer(c, kExplorerScript);
  OrthancPluginLogWarning(c, ("motiontf: serving /motiontf with " + config.executable + ", work folder " + config.work.string()).c_str());
  return 0;
}

ORTHANC_PLUGINS_API void OrthancPluginFinalize() { sweeper.stop(); }
ORTHANC_PLUGINS_API const char* OrthancPluginGetName() { return "motiontf"; }
ORTHANC_PLUGINS_API const char* OrthancPluginGetVersion() { return MOTIONTF_VERSION; }

} // extern "C"
