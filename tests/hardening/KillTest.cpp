// Processes really killed (SIGKILL) while they write: the motion cache and the
// flow output of `motiontf flow`, and a session file, each at many points. What
// was good before stays good, no entry is ever half there, and the next run
// recomputes what is missing or damaged and gives the same result.
#include "SessionFile.h"
#include "TestData.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <xxhash.h>

#include <chrono>
#include <csignal>
#include <fcntl.h>
#include <fstream>
#include <random>
#include <set>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

namespace fs = std::filesystem;
using motiontf::test::runCommand;
using motiontf::test::ScratchDir;

namespace {

std::string bytesOf(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

std::string quoted(const fs::path& p) { return "'" + p.string() + "'"; }

// The checksum the cache records, computed here from the file's bytes by libxxhash itself.
std::string xxh3(const std::string& bytes) {
  const std::uint64_t h = XXH3_64bits(bytes.data(), bytes.size());
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", (unsigned long long)h);
  return b;
}

// Every visible entry of the cache is whole: its meta parses, and its field and
// evidence have the bytes its checksums name. Returns the number of entries.
int expectEveryCacheEntryWhole(const fs::path& cache) {
  int entries = 0;
  if (!fs::exists(cache / "motion")) return 0;
  for (const auto& e : fs::directory_iterator(cache / "motion")) {
    if (e.path().filename().string().front() == '.') continue;  // a temporary: never read
    ++entries;
    SCOPED_TRACE(e.path().string());
    const auto meta = nlohmann::json::parse(bytesOf(e.path() / "meta.json"), nullptr, false);
    EXPECT_FALSE(meta.is_discarded()) << "meta.json is not whole";
    if (meta.is_discarded()) continue;
    EXPECT_EQ(xxh3(bytesOf(e.path() / "field.f32")), meta.at("fieldChecksum").get<std::string>());
    if (meta.at("evidence").get<bool>()) {
      EXPECT_EQ(xxh3(bytesOf(e.path() / "evidence.f32")), meta.at("evidenceChecksum").get<std::string>());
    }
  }
  return entries;
}

// The flow output folder is there whole (ten phases' fields) or not at all.
void expectOutputWholeOrAbsent(const fs::path& out) {
  if (!fs::exists(out)) return;
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(out)) files += e.path().extension() == ".mha";
  EXPECT_EQ(files, 10u) << out << " is half written";
}

// The names in a folder; with `hiddenOnly`, the temporaries (AtomicFile.h) alone.
std::set<std::string> names(const fs::path& folder, bool hiddenOnly = false) {
  std::set<std::string> found;
  std::error_code ec;
  for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec))
    if (!hiddenOnly || it->path().filename().string().front() == '.') found.insert(it->path().filename().string());
  return found;
}

// `motiontf flow SCENE --out OUT` with the cache in CACHE, as a child process of its own (no shell between).
pid_t spawnFlow(const fs::path& scene, const fs::path& out, const fs::path& cache) {
  const pid_t pid = fork();
  if (pid < 0) std::abort();  // never kill(-1, ...) below
  if (pid == 0) {
    setenv("MOTIONTF_CACHE_DIR", cache.c_str(), 1);
    const int null = open("/dev/null", O_WRONLY);
    dup2(null, 1);
    dup2(null, 2);
    execl(MOTIONTF_BINARY, "motiontf", "flow", scene.c_str(), "--out", out.c_str(), (char*)nullptr);
    _exit(127);
  }
  return pid;
}

// A phantom just large enough that its cache entry (21 MB) takes a while to write.
const char* kScene = R"({ "version": 1, "name": "kill-test", "seed": 3,
  "grid": { "size": [128, 128, 8], "spacingMm": [2.0, 2.0, 8.0], "phases": 10, "rrIntervalMs": 800 },
  "anatomy": { "leftVentricle": { "ejectionFraction": 0.6, "twistDeg": 8 } }, "effects": [] })";

} // namespace

TEST(Kill, FlowKilledAnywhereLeavesNoHalfCacheEntryOrOutput) {
  ScratchDir dir;
  const fs::path scene = dir.path / "scene.json", cache = dir.path / "cache";
  std::ofstream(scene) << kScene;
  auto flow = [&](const fs::path& out, bool quiet = true) {
    return "MOTIONTF_CACHE_DIR=" + quoted(cache) + " " + MOTIONTF_BINARY + " flow " + quoted(scene) + " --out " + quoted(out) +
           (quiet ? " > /dev/null 2>&1" : " 2>&1");
  };
  // The reference: one uninterrupted run without the cache.
  const auto [rc0, out0] = runCommand(std::string(MOTIONTF_BINARY) + " flow " + quoted(scene) + " --no-cache --out " + quoted(dir.path / "reference") + " 2>&1");
  ASSERT_EQ(rc0, 0) << out0;

  std::mt19937 rng(11);
  const auto started = std::chrono::steady_clock::now();
  const auto run = runCommand(flow(dir.path / "timing"));
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  ASSERT_EQ(run.first, 0);
  fs::remove_all(cache);

  int killedWhileWritingTheCache = 0;
  for (int point = 0; point < 16; ++point) {
    SCOPED_TRACE("kill " + std::to_string(point));
    const fs::path out = dir.path / ("out-" + std::to_string(point));
    const auto before = names(cache / "motion");
    const pid_t pid = spawnFlow(scene, out, cache);
    if (point % 2 == 0) {
      // Anywhere in the run, spread over its length.
      std::this_thread::sleep_for(std::chrono::duration<double>(seconds * (0.05 + 0.9 * point / 16.0)));
    } else {
      // Once the run starts writing its cache entry (anything new appears there): in the middle of writing it.
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(3 * seconds + 5);
      while (names(cache / "motion") == before && std::chrono::steady_clock::now() < deadline)
        std::this_thread::sleep_for(std::chrono::microseconds(500));
      std::this_thread::sleep_for(std::chrono::microseconds(std::uniform_int_distribution<int>(0, 8000)(rng)));
      for (const auto& name : names(cache / "motion", true)) killedWhileWritingTheCache += !before.count(name);
    }
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    EXPECT_TRUE(WIFSIGNALED(status) || (WIFEXITED(status) && WEXITSTATUS(status) == 0)) << "the run failed on its own";
    expectEveryCacheEntryWhole(cache);
    expectOutputWholeOrAbsent(out);
    // Whole entries go, so that every run writes one; a dead run's temporary stays for the next run to clear.
    if (fs::exists(cache / "motion"))
      for (const auto& e : fs::directory_iterator(cache / "motion"))
        if (e.path().filename().string().front() != '.') fs::remove_all(e.path());
  }
  EXPECT_GT(killedWhileWritingTheCache, 0) << "no kill landed while the cache was being written";
  std::printf("%d of 8 kills landed while the cache entry was being written\n", killedWhileWritingTheCache);

  // The next run completes, leaves one whole entry and no temporary of the dead run before it.
  const auto [rc1, out1] = runCommand(flow(dir.path / "final", false));
  ASSERT_EQ(rc1, 0) << out1;
  EXPECT_EQ(expectEveryCacheEntryWhole(cache), 1);
  for (const auto& e : fs::directory_iterator(cache / "motion")) EXPECT_NE(e.path().filename().string().front(), '.') << e.path() << " was left behind";
  // The same fields as the uninterrupted run, computed or from the cache.
  for (int t = 0; t < 10; ++t) {
    char name[32];
    std::snprintf(name, sizeof name, "displacement_t%02d.mha", t);
    EXPECT_EQ(bytesOf(dir.path / "final" / name), bytesOf(dir.path / "reference" / name)) << name;
  }

  // A damaged entry (one flipped byte) is not used: it is recomputed and rewritten whole.
  fs::path entry;
  for (const auto& e : fs::directory_iterator(cache / "motion")) entry = e.path();
  {
    std::fstream f(entry / "field.f32", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(4096);
    f.put('\x7f');
  }
  const auto [rc2, out2] = runCommand(flow(dir.path / "after-damage", false));
  ASSERT_EQ(rc2, 0) << out2;
  EXPECT_EQ(out2.find("from the cache"), std::string::npos) << "a damaged entry was used: " << out2;
  EXPECT_EQ(expectEveryCacheEntryWhole(cache), 1);
  const auto [rc3, out3] = runCommand(flow(dir.path / "from-cache", false));
  ASSERT_EQ(rc3, 0) << out3;
  EXPECT_NE(out3.find("from the cache"), std::string::npos) << out3;
  EXPECT_EQ(bytesOf(dir.path / "from-cache" / "displacement_t03.mha"), bytesOf(dir.path / "reference" / "displacement_t03.mha"));
}

// Whether process `pid`'s main thread blocks SIGINT and SIGTERM (the
// program's CancelOnSignals is in place), from /proc/PID/status.
static bool blocksInterrupts(pid_t pid) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(status, line);)
    if (line.rfind("SigBlk:", 0) == 0) {
      const unsigned long long mask = std::stoull(line.substr(7), nullptr, 16);
      const unsigned long long wanted = (1ull << (SIGINT - 1)) | (1ull << (SIGTERM - 1));
      return (mask & wanted) == wanted;
    }
  return false;
}

// Ctrl-C (SIGINT) or SIGTERM during `flow`, `render --cine` or `phantom`: the run
// stops with exit status 130 (or had finished: 0), and leaves its output
// whole or absent and no temporary beside it.
TEST(Kill, FlowRenderAndPhantomInterruptedLeaveNothingHalfWritten) {
  ScratchDir dir;
  const fs::path scene = dir.path / "scene.json", cache = dir.path / "cache";
  // A few seconds of work each, so that the signals land in every stage.
  std::ofstream(scene) << R"({ "version": 1, "name": "interrupt-test", "seed": 3,
    "grid": { "size": [192, 192, 10], "spacingMm": [1.5, 1.5, 8.0], "phases": 20, "rrIntervalMs": 800 },
    "anatomy": { "leftVentricle": { "ejectionFraction": 0.6, "twistDeg": 8 } }, "effects": [] })";
  struct Command {
    const char* name;
    std::string tag;
    std::vector<std::string> args;  // after the binary; the output path is appended
  };
  const std::vector<Command> commands = {
      {"flow", "flow", {"flow", scene.string(), "--no-cache", "--out"}},
      {"render --cine", "render", {"render", scene.string(), "--design", "fig8c-motion-times-intensity", "--size", "256", "256", "--cine"}},
      {"phantom", "phantom", {"phantom", scene.string(), "--out"}}};
  int interrupted = 0;
  for (const Command& c : commands) {
    // How long an uninterrupted run takes, after one that fills the motion
    // cache (render's motion then comes from it, as in the runs below).
    const std::string& tag = c.tag;
    std::string line = "MOTIONTF_CACHE_DIR=" + quoted(cache) + " " + MOTIONTF_BINARY;
    for (const auto& a : c.args) line += " " + motiontf::test::shellQuote(a);
    ASSERT_EQ(runCommand(line + " " + quoted(dir.path / (tag + "-warm")) + " > /dev/null 2>&1").first, 0) << c.name;
    const auto started = std::chrono::steady_clock::now();
    ASSERT_EQ(runCommand(line + " " + quoted(dir.path / (tag + "-whole")) + " > /dev/null 2>&1").first, 0) << c.name;
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    const std::size_t files = names(dir.path / (tag + "-whole")).size();  // what a whole output holds
    EXPECT_GE(files, 2u) << c.name;
    for (int point = 0; point < 6; ++point) {
      const int signal = point % 2 ? SIGTERM : SIGINT;
      SCOPED_TRACE(std::string(c.name) + ", signal " + std::to_string(signal) + " at " + std::to_string(point));
      const fs::path parent = dir.path / (tag + "-run-" + std::to_string(point));
      fs::create_directories(parent);
      const fs::path out = parent / "out";
      const pid_t pid = fork();
      ASSERT_GE(pid, 0);
      if (pid == 0) {
        setenv("MOTIONTF_CACHE_DIR", cache.c_str(), 1);
        const int null = open("/dev/null", O_WRONLY);
        dup2(null, 1);
        dup2(null, 2);
        std::vector<std::string> args = {"motiontf"};
        args.insert(args.end(), c.args.begin(), c.args.end());
        args.push_back(out.string());
        std::vector<char*> argv;
        for (auto& a : args) argv.push_back(a.data());
        argv.push_back(nullptr);
        execv(MOTIONTF_BINARY, argv.data());
        _exit(127);
      }
      // Once the program takes the signals itself (before that, a signal's
      // default action ends any program), then spread over the run.
      const auto spawned = std::chrono::steady_clock::now();
      while (!blocksInterrupts(pid) && std::chrono::steady_clock::now() - spawned < std::chrono::seconds(60))
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      const double startup = std::chrono::duration<double>(std::chrono::steady_clock::now() - spawned).count();
      std::this_thread::sleep_for(std::chrono::duration<double>(std::max(0.0, seconds - startup) * 0.9 * point / 6.0));
      kill(pid, signal);
      int status = 0;
      waitpid(pid, &status, 0);
      ASSERT_TRUE(WIFEXITED(status)) << c.name << " was killed by the signal instead of stopping";
      EXPECT_TRUE(WEXITSTATUS(status) == 130 || WEXITSTATUS(status) == 0) << c.name << " exited " << WEXITSTATUS(status);
      interrupted += WEXITSTATUS(status) == 130;
      EXPECT_TRUE(names(parent, true).empty()) << c.name << " left a temporary: " << *names(parent, true).begin();
      if (fs::exists(out)) EXPECT_EQ(names(out).size(), files) << out << " is half written";
      if (WEXITSTATUS(status) == 130) EXPECT_FALSE(fs::exists(out)) << "a cancelled run left its output";
    }
  }
  EXPECT_GT(interrupted, 7) << "few signals landed before the runs finished";
}

TEST(Kill, SessionSaveKilledAnywhereLeavesTheLastWholeSession) {
  using namespace motiontf;
  ScratchDir dir;
  const fs::path path = dir.path / "study.motiontf-session.json";
  // Two sessions that differ everywhere, the second much longer (its design's description).
  gui::Session a, b;
  a.study = "clean";
  a.views.resize(1);
  b.study = "distractors";
  b.viewports = 4;
  b.phase = 7;
  b.views.resize(4);
  for (auto& v : b.views) v.design.description = std::string(20000, 'd');
  const std::string textA = gui::sessionToJson(a), textB = gui::sessionToJson(b);
  gui::writeSessionFile(a, path.string());

  std::mt19937 rng(5);
  int sawB = 0;
  for (int point = 0; point < 60; ++point) {
    const pid_t pid = fork();
    ASSERT_GE(pid, 0) << "fork failed";
    if (pid == 0) {
      for (int i = 0;; ++i) gui::writeSessionFile(i % 2 ? a : b, path.string());
    }
    std::this_thread::sleep_for(std::chrono::microseconds(std::uniform_int_distribution<int>(200, 20000)(rng)));
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    const std::string now = bytesOf(path);
    ASSERT_TRUE(now == textA || now == textB) << "kill " << point << " left " << now.size() << " bytes that are neither session";
    sawB += now == textB;
    EXPECT_NO_THROW((void)gui::parseSession(now, path.string()));
  }
  EXPECT_GT(sawB, 0);
  // The temporaries of the killed writers are removed by the next save.
  gui::writeSessionFile(a, path.string());
  std::size_t entries = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir.path)) ++entries;
  EXPECT_EQ(entries, 1u);
}
