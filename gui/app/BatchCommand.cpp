// motiontf batch: every study below some folders through `motiontf process`,
// N at a time, each in a process of its own (a study that crashes its
// process stops nothing else). Progress per study and overall; Ctrl-C or
// SIGTERM stops the running studies (each leaves its folder as it was) and
// what finished stays finished. At the end, OUT/summary.csv lists every
// study, the failed ones with their reason. `motiontf summarise OUT` writes
// the same table from the study folders alone (for workflow engines).
#include "Cohort.h"
#include "CommandSupport.h"
#include "Commands.h"

#include "AtomicFile.h"
#include "DicomScanner.h"
#include "ImportError.h"
#include "StudyLabel.h"

#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <poll.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <deque>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <set>

extern char** environ;

namespace fs = std::filesystem;
using nlohmann::json;

namespace motiontf::app {
namespace {

bool looksLikeDicom(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  if (ext == ".dcm" || ext == ".ima" || ext == ".dicom") return true;
  std::ifstream in(p, std::ios::binary);
  char b[132];
  return in.read(b, 132) && std::memcmp(b + 128, "DICM", 4) == 0;
}

std::string hex8(const std::string& s) {
  char b[9];
  std::snprintf(b, sizeof b, "%08llx", (unsigned long long)(fnv1a(s) & 0xffffffffull));
  return b;
}

// Topmost folders below `dir` (itself included) that directly hold DICOM files.
void collectStudyFolders(const fs::path& dir, std::vector<fs::path>& found, int depth, const fs::path& exclude) {
  std::error_code ec;
  if (depth > 32) return;
  if (!exclude.empty() && fs::equivalent(dir, exclude, ec)) return;
  std::vector<fs::path> subdirs;
  bool holdsDicom = false;
  for (auto it = fs::directory_iterator(dir, fs::directory_options::skip_permission_denied, ec); !ec && it != fs::directory_iterator();
       it.increment(ec)) {
    if (isHidden(it->path())) continue;
    if (it->is_directory(ec) && !it->is_symlink(ec)) subdirs.push_back(it->path());
    else if (!holdsDicom && it->is_regular_file(ec) && looksLikeDicom(it->path())) holdsDicom = true;
  }
  if (holdsDicom) {
    found.push_back(dir);
    return;
  }
  std::sort(subdirs.begin(), subdirs.end());
  for (const auto& s : subdirs) collectStudyFolders(s, found, depth + 1, exclude);
}

std::string csvField(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

std::string number(const json& j, const char* fmt = "%.3f") {
  if (!j.is_number()) return "";
  char b[64];
  std::snprintf(b, sizeof b, fmt, j.get<double>());
  return b;
}

fs::path selfExecutable() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw std::runtime_error("cannot find the motiontf executable (/proc/self/exe): " + ec.message());
  return p;
}

// A study store keeps each series in a folder of its own, so a short-axis
// stack stored one series per slice lies in sibling folders. Where three or
// more sibling study folders' first images share a study, an image size and
// a plane orientation, their parent is read whole; where its best cine (what
// `process`, given the parent, shows) is a stack across those folders, they
// are one study, their parent, and the other folders stay studies of their
// own (as every series folder of a study store is). Where `exclude` (the
// output) lies below such a parent, the study would hold what the batch
// writes: refused. Returns each such folder with its stack's key.
std::map<fs::path, std::string> foldersOfStacks(const std::vector<fs::path>& folders, const std::vector<std::optional<dicom::ImageRecord>>& firsts,
                                                const fs::path& exclude) {
  std::error_code ec;
  std::map<fs::path, std::vector<std::size_t>> byParent;
  for (std::size_t k = 0; k < folders.size(); ++k)
    if (firsts[k] && firsts[k]->orientation && firsts[k]->positionMm && firsts[k]->format.numberOfFrames == 1)
      byParent[folders[k].parent_path()].push_back(k);
  auto alike = [](const dicom::ImageRecord& a, const dicom::ImageRecord& b) {
    bool same = a.studyInstanceUid == b.studyInstanceUid && a.format.rows == b.format.rows && a.format.columns == b.format.columns;
    for (int c = 0; c < 6 && same; ++c) same = std::abs((*a.orientation)[size_t(c)] - (*b.orientation)[size_t(c)]) <= dicom::kOrientationTolerance;
    return same;
  };
  std::map<fs::path, std::string> merged;
  for (const auto& [parent, members] : byParent) {
    std::vector<std::vector<std::size_t>> clusters;
    for (std::size_t k : members) {
      auto c = std::find_if(clusters.begin(), clusters.end(), [&](const auto& cl) { return alike(*firsts[cl.front()], *firsts[k]); });
      if (c == clusters.end()) clusters.push_back({k});
      else c->push_back(k);
    }
    if (std::none_of(clusters.begin(), clusters.end(), [](const auto& cl) { return cl.size() >= 3; })) continue;
    try {
      const dicom::ScanResult whole = dicom::scanPath(parent);
      const dicom::SeriesScan* best = whole.bestCine();
      if (!best || !best->isStack() || best->folders.size() < 2) continue;
      if (!exclude.empty()) {
        const fs::path rel = fs::weakly_canonical(exclude, ec).lexically_relative(fs::weakly_canonical(parent, ec));
        if (!rel.empty() && *rel.begin() != "..")
          throw std::invalid_argument(dicom::withholdIdentityWithinOf(
              best->images.front().path,
              parent.string() + " is one study (its series folders hold a stack of single-slice series), and --out lies inside it; put --out outside the study."));
      }
      for (std::size_t k : members)
        if (std::find(best->folders.begin(), best->folders.end(), folders[k]) != best->folders.end()) merged[folders[k]] = best->seriesInstanceUid;
    } catch (const dicom::ImportError&) {
      // too many files to read whole: its folders stay studies of their own
    }
  }
  return merged;
}

} // namespace

std::vector<StudyFolder> findStudies(const std::vector<fs::path>& roots, const fs::path& exclude) {
  std::vector<StudyFolder> studies;
  std::vector<std::string> seriesOf;  // per study folder: the Series Instance UID it was labelled by (or its path)
  for (const auto& root : roots) {
    std::error_code ec;
    if (!fs::is_directory(root, ec)) throw std::invalid_argument(root.string() + " is not a folder.");
    std::vector<fs::path> folders;
    collectStudyFolders(root, folders, 0, exclude);
    // Each folder's first DICOM file that has a Study Instance UID.
    std::vector<std::optional<dicom::ImageRecord>> firsts;
    for (const auto& f : folders) {
      std::optional<dicom::ImageRecord> first;
      for (auto it = fs::directory_iterator(f, ec); !ec && it != fs::directory_iterator() && !first; it.increment(ec)) {
        if (isHidden(it->path()) || !it->is_regular_file(ec) || !looksLikeDicom(it->path())) continue;
        auto scan = dicom::scanFile(it->path());
        if (!scan.images.empty() && !scan.images.front().studyInstanceUid.empty()) first = std::move(scan.images.front());
      }
      firsts.push_back(std::move(first));
    }
    const auto stackParents = foldersOfStacks(folders, firsts, exclude);
    auto uidOf = [&](std::size_t k) { return firsts[k] ? firsts[k]->studyInstanceUid : std::string(); };
    auto seriesUidOf = [&](std::size_t k) { return firsts[k] ? firsts[k]->seriesInstanceUid : std::string(); };
    auto add = [&](const fs::path& f, const std::string& uid, const std::string& series) {
      StudyFolder s;
      s.folder = f;
      const fs::path rel = f.lexically_relative(root);
      s.name = (rel.empty() || rel == ".") ? fs::absolute(f).lexically_normal().filename().string() : rel.generic_string();
      if (s.name.empty()) s.name = f.string();
      s.label = uid.empty() ? "unread-" + hex8(fs::absolute(f).lexically_normal().string()) : dicom::studyLabelFromUid(uid);
      seriesOf.push_back(series.empty() ? fs::absolute(f).lexically_normal().string() : series);
      studies.push_back(std::move(s));
    };
    std::set<fs::path> added;
    for (std::size_t k = 0; k < folders.size(); ++k) {
      const auto stack = stackParents.find(folders[k]);
      if (stack == stackParents.end()) add(folders[k], uidOf(k), seriesUidOf(k));
      else if (added.insert(folders[k].parent_path()).second) add(folders[k].parent_path(), uidOf(k), stack->second);
    }
  }
  // Folders of one study: each is named by its own series too, never by the
  // order the folders were found in, so that a folder added later cannot
  // take another's name and its finished results. A series folder of the
  // study store (`pacs get`: series-<number>-<hash>) always is, so that its
  // name stays when its study's next series arrives.
  std::map<std::string, int> count;
  for (const auto& s : studies) ++count[s.label];
  for (std::size_t k = 0; k < studies.size(); ++k)
    if (count[studies[k].label] > 1 || studies[k].folder.filename().string().rfind("series-", 0) == 0) studies[k].label += "-" + hex8(seriesOf[k]);
  // Copies of one series in two folders: by their folders as well.
  count.clear();
  for (const auto& s : studies) ++count[s.label];
  for (auto& s : studies)
    if (count[s.label] > 1) s.label += "-" + hex8(fs::absolute(s.folder).lexically_normal().string());
  return studies;
}

json readJsonFile(const fs::path& p) {
  std::ifstream in(p);
  if (!in) return nullptr;
  try {
    return json::parse(in);
  } catch (const std::exception&) {
    return nullptr;
  }
}

std::string studyStatus(const fs::path& studyOut) {
  const json j = readJsonFile(studyOut / kSummaryFile);
  return j.is_object() ? j.value("status", "") : "";
}

std::size_t writeCohortSummary(const fs::path& out) {
  std::vector<std::pair<std::string, json>> rows;
  std::error_code ec;
  for (auto it = fs::directory_iterator(out, ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
    if (isHidden(it->path()) || !it->is_directory(ec)) continue;
    if (!fs::exists(it->path() / kSummaryFile, ec)) continue;  // not a study's results
    json j = readJsonFile(it->path() / kSummaryFile);
    if (!j.is_object())  // there, but damaged: listed, so that it is not lost from the cohort
      j = {{"status", "unreadable"}, {"reason", it->path().filename().string() + "/" + kSummaryFile + " is not a summary motiontf can read (not a JSON object)"}};
    // Parts of another shape than ours are left out, not fatal.
    for (const char* k : {"geometry", "motion", "seconds", "study", "heart", "tool"})
      if (j.contains(k) && !j.at(k).is_object()) j.erase(k);
    for (const char* k : {"name", "status", "reason"})
      if (j.contains(k) && !j.at(k).is_string()) j.erase(k);
    rows.emplace_back(it->path().filename().string(), std::move(j));
  }
  std::sort(rows.begin(), rows.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  std::string csv =
      "study,label,name,status,reason,columns,rows,slices,phases,spacing_x_mm,spacing_y_mm,spacing_z_mm,heart_rate_bpm,"
      "motion_mean_mm,motion_peak_mm,closure_mean_mm,closure_p95_mm,motion_backend,motion_from_cache,loops,"
      "seconds_import,seconds_motion,seconds_loops,seconds_total,version\n";
  for (const auto& [folder, j] : rows) {
    const json geo = j.value("geometry", json::object()), mo = j.value("motion", json::object()), sec = j.value("seconds", json::object());
    const json closure = mo.value("closure", json::object()), spacing = geo.value("spacingMm", json::array());
    auto at = [](const json& o, const char* k) { return o.contains(k) ? o[k] : json(nullptr); };
    auto integer = [&](const json& o, const char* k) { return o.contains(k) && o[k].is_number() ? std::to_string(o[k].get<long long>()) : std::string(); };
    std::vector<std::string> f = {
        folder,
        j.contains("study") ? j["study"].value("label", "") : "",
        j.value("name", ""),
        j.value("status", ""),
        j.value("reason", ""),
        integer(geo, "columns"), integer(geo, "rows"), integer(geo, "slices"), integer(geo, "phases"),
        spacing.size() == 3 ? number(spacing[0], "%.4f") : "", spacing.size() == 3 ? number(spacing[1], "%.4f") : "",
        spacing.size() == 3 ? number(spacing[2], "%.4f") : "",
        j.contains("heart") && j.at("heart").is_object() ? number(j.at("heart").value("heartRateBpm", json()), "%.1f") : "",
        number(at(mo, "meanMm"), "%.4f"), number(at(mo, "peakMm"), "%.4f"),
        number(at(closure, "meanMm"), "%.4f"), number(at(closure, "p95Mm"), "%.4f"),
        mo.value("backend", ""),
        mo.contains("fromCache") && mo.at("fromCache").is_boolean() ? (mo.at("fromCache").get<bool>() ? "yes" : "no") : "",
        j.contains("loops") ? std::to_string(j["loops"].size()) : "",
        number(at(sec, "import"), "%.2f"), number(at(sec, "motion"), "%.2f"), number(at(sec, "loops"), "%.2f"),
        number(at(sec, "total"), "%.2f"),
        j.contains("tool") ? j["tool"].value("version", "") : ""};
    for (std::size_t k = 0; k < f.size(); ++k) csv += (k ? "," : "") + csvField(f[k]);
    csv += "\n";
  }
  writeFileAtomically(out / "summary.csv", [&](const fs::path& tmp) {
    std::ofstream o(tmp, std::ios::binary);
    o << csv;
    o.close();
    return bool(o);
  });
  return rows.size();
}

int runSummarise(const SummariseArgs& a) {
  return refusingBadInput([&]() -> int {
    std::error_code ec;
    if (!fs::is_directory(a.out, ec)) throw std::invalid_argument(a.out.string() + " is not a folder.");
    bool any = false;
    for (auto it = fs::directory_iterator(a.out, ec); !ec && !any && it != fs::directory_iterator(); it.increment(ec))
      any = !isHidden(it->path()) && it->is_directory(ec) && fs::exists(it->path() / kSummaryFile, ec);
    if (!any) throw std::invalid_argument(a.out.string() + " holds no study's results (no folder in it has a " + kSummaryFile + "); give the --out of a batch.");
    const std::size_t n = writeCohortSummary(a.out);
    std::printf("%zu stud%s in %s\n", n, n == 1 ? "y" : "ies", (a.out / "summary.csv").c_str());
    return 0;
  });
}

int runBatch(const BatchArgs& a) {
  return refusingBadInput([&]() -> int {
    const auto studies = findStudies(a.roots, a.out);  // the results, when they lie below a searched folder, are no study
    if (a.list) {
      json j = json::array();
      for (const auto& s : studies) j.push_back({{"folder", fs::absolute(s.folder).lexically_normal().string()}, {"name", s.name}, {"label", s.label}});
      std::printf("%s\n", j.dump(2).c_str());
      return 0;
    }
    if (a.out.empty()) throw std::invalid_argument("give --out, the folder the studies' results go into");
    if (a.designs.empty()) throw std::invalid_argument("give at least one --design");
    if (a.jobs < 1 || a.jobs > 256) throw std::invalid_argument("--jobs must be 1 to 256");
    // The request is the same for every study: refused once, before any study's results are touched.
    ProcessArgs each;
    each.designs = a.designs, each.format = a.format, each.width = a.width, each.height = a.height, each.beats = a.beats, each.noChain = a.noChain;
    checkProcessRequest(each);
    // The results go into --out, which may hold earlier runs' results.
    std::error_code ec;
    if (!fs::exists(a.out, ec)) requireWritableFolderFor(a.out, true);
    else if (!fs::is_directory(a.out, ec))
      throw std::invalid_argument(a.out.string() + " is a file, not a folder for the studies' results; choose another --out.");
    fs::create_directories(a.out);
    const fs::path exe = selfExecutable();

    Progress cancelled;
    CancelOnSignals cancelOnSignals(cancelled);
    const bool tty = isatty(STDERR_FILENO);
    const std::size_t total = studies.size();
    std::fprintf(stderr, "batch: %zu stud%s below %zu folder%s, %d at a time\n", total, total == 1 ? "y" : "ies", a.roots.size(),
                 a.roots.size() == 1 ? "" : "s", a.jobs);

    struct Running {
      pid_t pid;
      int fd;
      std::string label, buffer, last, stage;
      std::chrono::steady_clock::time_point started;
      std::filesystem::path folder;
    };
    std::deque<std::size_t> pending;
    for (std::size_t k = 0; k < total; ++k) pending.push_back(k);
    std::vector<Running> running;
    std::size_t finished = 0, failed = 0, upToDate = 0, stopped = 0;  // finished: ended one way or another; stopped: cancelled
    std::vector<std::string> failures;

    auto start = [&](std::size_t k) {
      const StudyFolder& s = studies[k];
      std::vector<std::string> args = {"motiontf", "process", s.folder.string(), "--out", (a.out / s.label).string(), "--name=" + s.name,
                                       "--format", a.format, "--size", std::to_string(a.width), std::to_string(a.height),
                                       "--beats", std::to_string(a.beats)};
      for (const auto& d : a.designs) args.insert(args.end(), {"--design", d});
      if (a.noChain) args.push_back("--no-chain");
      std::vector<char*> argv;
      for (auto& s2 : args) argv.push_back(s2.data());
      argv.push_back(nullptr);
      int p[2];
      if (pipe2(p, O_CLOEXEC) != 0) throw std::runtime_error(std::string("cannot make a pipe: ") + std::strerror(errno));
      posix_spawn_file_actions_t fa;
      posix_spawn_file_actions_init(&fa);
      posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
      posix_spawn_file_actions_adddup2(&fa, p[1], 1);
      posix_spawn_file_actions_adddup2(&fa, p[1], 2);
      posix_spawnattr_t attr;
      posix_spawnattr_init(&attr);
      sigset_t none;
      sigemptyset(&none);
      posix_spawnattr_setsigmask(&attr, &none);
      posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK);
      pid_t pid = 0;
      const int rc = posix_spawn(&pid, exe.c_str(), &fa, &attr, argv.data(), environ);
      posix_spawn_file_actions_destroy(&fa);
      posix_spawnattr_destroy(&attr);
      close(p[1]);
      if (rc != 0) {
        close(p[0]);
        throw std::runtime_error(std::string("cannot start motiontf process: ") + std::strerror(rc));
      }
      fcntl(p[0], F_SETFL, O_NONBLOCK);
      running.push_back({pid, p[0], s.label, "", "starting", "", std::chrono::steady_clock::now(), s.folder});
      if (!tty) std::fprintf(stderr, "%s: started\n", s.label.c_str());
    };

    auto drain = [&](Running& r) {
      char b[4096];
      for (;;) {
        const ssize_t n = read(r.fd, b, sizeof b);
        if (n <= 0) break;
        r.buffer.append(b, std::size_t(n));
      }
      std::size_t cut;
      while ((cut = r.buffer.find_first_of("\r\n")) != std::string::npos) {
        std::string line = r.buffer.substr(0, cut);
        r.buffer.erase(0, cut + 1);
        while (!line.empty() && std::isspace((unsigned char)line.back())) line.pop_back();
        if (line.empty()) continue;
        r.last = line;
        // Without a terminal (a log), each study's progress as it enters a
        // stage: "ST-...: motion: phase 3 of 20 10%" once per stage.
        std::string stage;
        for (char c : line.substr(0, line.find(':')))
          if (!std::isdigit((unsigned char)c)) stage += c;
        if (!tty && stage != r.stage && line.back() == '%') std::fprintf(stderr, "%s: %s\n", r.label.c_str(), line.c_str());
        r.stage = stage;
      }
    };

    auto lastPrint = std::chrono::steady_clock::now();
    bool stopping = false;
    while (!pending.empty() || !running.empty()) {
      while (!cancelled.cancelled() && !pending.empty() && int(running.size()) < a.jobs) {
        start(pending.front());
        pending.pop_front();
      }
      std::vector<pollfd> fds;
      for (const auto& r : running) fds.push_back({r.fd, POLLIN, 0});
      poll(fds.data(), fds.size(), 200);
      for (auto& r : running) drain(r);
      if (cancelled.cancelled() && !stopping) {
        stopping = true;
        pending.clear();
        for (const auto& r : running) kill(r.pid, SIGTERM);
        std::fprintf(stderr, "\nbatch: cancelling the %zu running stud%s\n", running.size(), running.size() == 1 ? "y" : "ies");
      }
      for (auto it = running.begin(); it != running.end();) {
        int status = 0;
        if (waitpid(it->pid, &status, WNOHANG) != it->pid) {
          ++it;
          continue;
        }
        drain(*it);
        close(it->fd);
        const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - it->started).count();
        const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        const json sj = readJsonFile(a.out / it->label / kSummaryFile);
        std::string line;
        if (code == kProcessDone) {
          const bool same = it->last.find("up to date") != std::string::npos;
          upToDate += same;
          line = it->label + ": " + (same ? "up to date" : "done") + " (" + std::to_string(int(secs + 0.5)) + " s)";
        } else if (cancelled.cancelled() && (code == kProcessCancelled || (WIFSIGNALED(status) && (WTERMSIG(status) == SIGTERM || WTERMSIG(status) == SIGINT)))) {
          // Stopped by the cancel (one started just before it may not yet have taken the signal itself).
          line = it->label + ": cancelled, left as it was";
          ++stopped;
        } else {
          ++failed;
          // A summary's reason is withheld already; the child's last line, when
          // it wrote no summary (an internal failure), is withheld here.
          std::string reason = sj.is_object() && sj.value("status", "").rfind("failed", 0) == 0 ? sj.value("reason", "")
                                                                                                : withheldWithinFromAnyFile(it->folder.string(), it->last);
          if (!WIFEXITED(status)) reason = "its process died of signal " + std::to_string(WTERMSIG(status)) + " (" + strsignal(WTERMSIG(status)) + ")";
          const std::string status2 = sj.is_object() ? sj.value("status", "failed") : "failed";
          line = it->label + ": " + status2 + ": " + reason;
          failures.push_back(line);
        }
        ++finished;
        std::fprintf(stderr, "%s[%zu/%zu] %s\n", tty ? "\r\033[K" : "", finished, total, line.c_str());
        it = running.erase(it);
      }
      if (tty && std::chrono::steady_clock::now() - lastPrint > std::chrono::milliseconds(300)) {
        lastPrint = std::chrono::steady_clock::now();
        std::string s = "batch " + std::to_string(finished) + "/" + std::to_string(total) + " done";
        if (failed) s += ", " + std::to_string(failed) + " failed";
        for (const auto& r : running) s += " | " + r.label + " " + r.last;
        if (s.size() > 150) s.resize(150);
        std::fprintf(stderr, "\r\033[K%s", s.c_str());
      }
    }
    const std::size_t rows = writeCohortSummary(a.out);
    if (tty) std::fprintf(stderr, "\r\033[K");
    std::string cancelledNote;
    if (cancelled.cancelled()) cancelledNote = ", cancelled (" + std::to_string(stopped) + " stopped, " + std::to_string(total - finished) + " not started)";
    std::printf("batch: %zu stud%s, %zu done (%zu already up to date), %zu failed%s; %zu rows in %s\n", total, total == 1 ? "y" : "ies",
                finished - failed - stopped, upToDate, failed, cancelledNote.c_str(), rows, (a.out / "summary.csv").c_str());
    for (const auto& f : failures) std::printf("  failed: %s\n", f.c_str());
    if (cancelled.cancelled()) return kProcessCancelled;
    return failed ? 1 : 0;
  });
}

} // namespace motiontf::app
