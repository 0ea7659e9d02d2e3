#include "AtomicFile.h"

#include <cerrno>
#include <charconv>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <string>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <unistd.h>

namespace fs = std::filesystem;

namespace motiontf {

namespace {

// "out/" names the folder "out": its temporaries go beside it, not into it.
fs::path withoutTrailingSeparator(const fs::path& p) { return !p.has_filename() && p.has_parent_path() ? p.parent_path() : p; }

std::string temporaryPrefix(const fs::path& target) { return "." + withoutTrailingSeparator(target).filename().string() + ".partial-"; }

// This machine, as 8 hex digits of its host name: a process ID means nothing
// on another machine sharing the folder.
const std::string& hostTag() {
  static const std::string tag = [] {
    char name[256] = {};
    gethostname(name, sizeof name - 1);
    std::uint32_t h = 2166136261u;
    for (const char* c = name; *c; ++c) h = (h ^ std::uint8_t(*c)) * 16777619u;
    char b[9];
    std::snprintf(b, sizeof b, "%08x", h);
    return std::string(b);
  }();
  return tag;
}

// Whether the process has ended: gone, or killed and not yet reaped (a
// zombie, or exiting), which can write nothing more.
bool processEnded(pid_t pid) {
  if (kill(pid, 0) == -1 && errno == ESRCH) return true;
  std::FILE* f = std::fopen(("/proc/" + std::to_string(pid) + "/stat").c_str(), "r");
  if (!f) return false;
  char line[512] = {};
  const std::size_t n = std::fread(line, 1, sizeof line - 1, f);
  std::fclose(f);
  // "PID (COMMAND) STATE ...": the command may hold spaces and parentheses.
  const char* close = nullptr;
  for (std::size_t i = 0; i < n; ++i)
    if (line[i] == ')') close = line + i;
  return close && close + 2 < line + n && (close[2] == 'Z' || close[2] == 'X');
}

} // namespace

fs::path temporaryBeside(const fs::path& target) {
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  return withoutTrailingSeparator(target).parent_path() / (temporaryPrefix(target) + hostTag() + "-" + std::to_string(getpid()) + "-" +
                                 std::to_string(rng() % 1000000000ull));
}

void removeAbandonedTemporaries(const fs::path& targetAsGiven) {
  const fs::path target = withoutTrailingSeparator(targetAsGiven);
  // ".NAME.partial-HOST-PID-RANDOM": this machine's, of a process that has ended.
  const std::string prefix = temporaryPrefix(target) + hostTag() + "-";
  std::error_code ec;
  const fs::path folder = target.parent_path().empty() ? fs::path(".") : target.parent_path();
  for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.rfind(prefix, 0) != 0) continue;
    const std::string rest = name.substr(prefix.size());
    const auto dash = rest.find('-');
    if (dash == 0 || dash == std::string::npos || dash > 10) continue;
    long long pid = 0;
    const auto [at, error] = std::from_chars(rest.data(), rest.data() + dash, pid);
    if (error != std::errc() || at != rest.data() + dash || pid <= 0 || pid > std::numeric_limits<pid_t>::max()) continue;
    if (processEnded(pid_t(pid))) {
      std::error_code ignored;
      fs::remove_all(it->path(), ignored);
    }
  }
}

void writeFileAtomically(const fs::path& target, const std::function<bool(const fs::path&)>& write) {
  removeAbandonedTemporaries(target);
  // Ending as the target does: writers that choose the format by the name (ITK's) write the right one.
  fs::path tmp = temporaryBeside(target);
  tmp += withoutTrailingSeparator(target).extension();
  std::error_code ec;
  bool ok = false;
  try {
    ok = write(tmp);
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
  if (ok) fs::rename(tmp, target, ec);
  if (!ok || ec) {
    const std::string why = ec ? " (" + ec.message() + ")" : "";
    fs::remove(tmp, ec);
    throw std::runtime_error(target.string() + ": could not be written" + why);
  }
}

void writeFolderAtomically(const fs::path& targetAsGiven, const std::function<void(const fs::path&)>& fill) {
  const fs::path target = withoutTrailingSeparator(targetAsGiven);
  std::error_code ec;
  if (fs::exists(target, ec) && !(fs::is_directory(target, ec) && fs::is_empty(target, ec)))
    throw std::runtime_error(target.string() + " already exists and is not empty; choose a new folder");
  removeAbandonedTemporaries(target);
  const fs::path tmp = temporaryBeside(target);
  try {
    fs::create_directories(tmp);
    fill(tmp);
    if (fs::exists(target, ec)) fs::remove(target, ec);
    fs::rename(tmp, target);
  } catch (const fs::filesystem_error& e) {
    fs::remove_all(tmp, ec);
    throw std::runtime_error(target.string() + ": could not be written (" + e.code().message() + ")");
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
}

} // namespace motiontf
