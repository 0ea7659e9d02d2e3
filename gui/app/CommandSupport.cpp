#include "CommandSupport.h"

#include "DicomScanner.h"
#include "ImportError.h"
#include "Scene.h"

#include <QGuiApplication>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <memory>
#include <mutex>

#include <pthread.h>
#include <unistd.h>

namespace motiontf::app {

CancelOnSignals::CancelOnSignals(Progress& p) {
  sigemptyset(&set_);
  sigaddset(&set_, SIGINT);
  sigaddset(&set_, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set_, nullptr);
  waiter_ = std::thread([this, &p] {
    const timespec tick{0, 100'000'000};
    while (!done_.load())
      if (sigtimedwait(&set_, nullptr, &tick) > 0) p.cancel();
  });
}

CancelOnSignals::~CancelOnSignals() {
  done_.store(true);
  waiter_.join();
  // This thread takes the signals again (a hang in what follows can still be stopped).
  pthread_sigmask(SIG_UNBLOCK, &set_, nullptr);
}

namespace {
std::atomic<bool> progressLineOpen{false};
} // namespace

Progress::Callback progressPrinter(int width) {
  struct State {
    std::mutex mutex;
    std::string lastStage;
    int lastPercent = -100;
    std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  };
  auto state = std::make_shared<State>();
  const bool tty = isatty(STDERR_FILENO);
  return [state, tty, width](double f, const std::string& what) {
    const int pct = int(f * 100);
    std::lock_guard<std::mutex> lock(state->mutex);
    if (tty) {
      std::fprintf(stderr, "\r%-*s %3d%%", width, what.substr(0, std::size_t(width)).c_str(), pct);
      progressLineOpen = true;
      return;
    }
    // Work that ends (or fails) within a second leaves no line in a log.
    if (std::chrono::steady_clock::now() - state->start < std::chrono::seconds(1)) return;
    // A stage is its words without their numbers: "reading pixels: file 3 of
    // 300" belongs to "reading pixels: file of".
    std::string stage;
    for (char c : what)
      if (!std::isdigit((unsigned char)c)) stage += c;
    if (stage != state->lastStage || pct >= state->lastPercent + 10) {
      std::fprintf(stderr, "%s %d%%\n", what.c_str(), pct);
      state->lastStage = stage, state->lastPercent = pct;
    }
  };
}

Progress progressLine() { return Progress(progressPrinter()); }

void sayFallback(const std::string& given) {
  if (given.empty()) return;
  std::string reason = given;
  while (!reason.empty() && (reason.back() == '.' || reason.back() == ' ')) reason.pop_back();
  std::fprintf(stderr, "motiontf: %s; the CPU reference made the frames instead.\n", reason.c_str());
}

void endProgressLine() {
  if (progressLineOpen.exchange(false)) std::fprintf(stderr, "\n");
}

void wipeProgressLine() {
  if (progressLineOpen.exchange(false)) std::fprintf(stderr, "\r\033[K");
}

int refusingBadInput(const std::function<int()>& body) {
  try {
    return body();
  } catch (const dicom::ImportError& e) {
    endProgressLine();
    std::cerr << "motiontf: " << e.what() << "\n";
  } catch (const phantom::SceneError& e) {
    endProgressLine();
    std::cerr << "motiontf: " << e.what() << "\n";
  } catch (const std::invalid_argument& e) {
    endProgressLine();
    std::cerr << "motiontf: " << e.what() << "\n";
  }
  return 2;
}

void requireNewFolder(const std::filesystem::path& out) {
  std::error_code ec;
  if (std::filesystem::exists(out, ec) && !std::filesystem::is_directory(out, ec))
    throw std::invalid_argument(out.string() + " is a file, not a folder; choose a new folder.");
  if (std::filesystem::exists(out, ec) && !std::filesystem::is_empty(out, ec))
    throw std::invalid_argument(out.string() + " already exists and is not empty; choose a new folder.");
  requireWritableFolderFor(out, true);
}

void requireNewFile(const std::filesystem::path& out) {
  std::error_code ec;
  if (std::filesystem::is_directory(out, ec)) throw std::invalid_argument(out.string() + " is a folder; give the name of a file.");
  requireWritableFolderFor(out);
}

void requireWritableFolderFor(const std::filesystem::path& outAsGiven, bool outIsFolder) {
  namespace fs = std::filesystem;
  // "out/" is the folder "out"; "." and ".." name no new folder or file.
  const fs::path out = !outAsGiven.has_filename() && outAsGiven.has_parent_path() ? outAsGiven.parent_path() : outAsGiven;
  if (out.filename() == "." || out.filename() == ".." || out.empty())
    throw std::invalid_argument(outAsGiven.string() + ": give the name of a new " + (outIsFolder ? "folder" : "file") + ", not a folder that is there already.");
  fs::path folder = out.has_parent_path() ? out.parent_path() : fs::path(".");
  std::error_code ec;
  if (outIsFolder)
    while (!fs::exists(fs::symlink_status(folder, ec))) {
      if (!folder.has_parent_path()) {  // a relative path's first folder: it is made in the working folder
        folder = ".";
        break;
      }
      if (folder.parent_path() == folder) break;
      folder = folder.parent_path();
    }
  const fs::file_status st = fs::status(folder, ec);
  if (!fs::exists(st)) throw std::invalid_argument(out.string() + ": the folder " + folder.string() + " does not exist.");
  if (!fs::is_directory(st)) throw std::invalid_argument(out.string() + ": " + folder.string() + " is a file, not a folder.");
  std::string probe = (folder / ".motiontf-probe-XXXXXX").string();
  const int fd = ::mkstemp(probe.data());
  if (fd < 0) {
    const int e = errno;
    if (e == EACCES || e == EPERM || e == EROFS) throw std::invalid_argument(out.string() + ": the folder " + folder.string() + " is not writable.");
    if (e == ENOSPC || e == EDQUOT) throw std::invalid_argument(out.string() + ": the disk of " + folder.string() + " is full.");
    throw std::invalid_argument(out.string() + ": the folder " + folder.string() + " cannot take a new file (" + std::strerror(e) + ").");
  }
  ::close(fd);
  ::unlink(probe.c_str());
}

namespace {

namespace fs = std::filesystem;

// The input itself when it is a file, or the first regular files below it
// (up to 32), until `visit` returns true: where a study's patient identity
// is read from before (or without) its series being known.
template <class Visit>
void forFirstFiles(const std::string& input, Visit visit) {
  std::error_code ec;
  if (fs::is_regular_file(input, ec)) {
    visit(fs::path(input));
    return;
  }
  int tried = 0;
  for (auto it = fs::recursive_directory_iterator(input, fs::directory_options::skip_permission_denied, ec);
       !ec && it != fs::recursive_directory_iterator() && tried < 32; it.increment(ec)) {
    if (!it->is_regular_file(ec)) continue;
    ++tried;
    if (visit(it->path())) return;
  }
}

} // namespace

// `name`, withheld when it repeats the patient identity of one of those
// files (for a study that failed before its series was known).
std::string withheldFromAnyFile(const std::string& input, const std::string& name) {
  std::string w = name;
  forFirstFiles(input, [&](const fs::path& f) { return (w = dicom::withholdIdentityOf(f, name)) != name; });
  return w;
}

// A sentence for summary.json (a reason, a warning), with every word of it
// that repeats the patient identity of those files withheld: the files it
// names may carry the patient's ID or name in their own names or folders.
// Each file's identity is applied (a folder may mix patients).
std::string withheldWithinFromAnyFile(const std::string& input, std::string sentence) {
  forFirstFiles(input, [&](const fs::path& f) {
    sentence = dicom::withholdIdentityWithinOf(f, sentence);
    return false;
  });
  return sentence;
}

tf::TfDesign designFrom(const std::string& name) {
  std::error_code ec;
  if (std::filesystem::is_regular_file(name, ec)) return tf::loadDesign(name);
  const auto presets = tf::presetNames();
  if (std::find(presets.begin(), presets.end(), name) != presets.end()) return tf::preset(name);
  std::string list;
  for (const auto& p : presets) list += (list.empty() ? "" : ", ") + p;
  throw std::invalid_argument("'" + name + "' is neither a design file nor a preset (presets: " + list + ")");
}

HeadlessGui::HeadlessGui() {
  qputenv("QT_QPA_PLATFORM", "offscreen");
  if (qEnvironmentVariableIsEmpty("XDG_RUNTIME_DIR")) {  // Qt warns without one; a private folder will do
    const auto dir = std::filesystem::temp_directory_path() / ("motiontf-runtime-" + std::to_string(getuid()));
    std::filesystem::create_directories(dir);
    std::filesystem::permissions(dir, std::filesystem::perms::owner_all, std::filesystem::perm_options::replace);
    qputenv("XDG_RUNTIME_DIR", dir.string().c_str());
  }
  app_ = std::make_unique<QGuiApplication>(argc_, argv_);
}

HeadlessGui::~HeadlessGui() = default;

} // namespace motiontf::app
