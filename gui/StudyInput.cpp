#include "StudyInput.h"

#include <cctype>
#include <fstream>

#include "CineLoader.h"
#include "ImportError.h"
#include "Scene.h"
#include "StudyLabel.h"

#include <algorithm>
#include <functional>
#include <iterator>
#include <set>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <optional>
#include <vector>

namespace motiontf::gui {
namespace {

namespace fs = std::filesystem;

bool looksLikeDicomFile(const fs::path& f) {
  std::string ext = f.extension().string();
  for (char& c : ext) c = char(std::tolower((unsigned char)c));
  if (ext == ".dcm") return true;
  std::ifstream in(f, std::ios::binary);
  char head[132] = {};
  return in.read(head, sizeof head) && std::string(head + 128, 4) == "DICM";
}

// An absolute, normal path without a trailing separator ("dir/" names dir).
fs::path normalFolder(const fs::path& p) {
  std::error_code ec;
  fs::path n = fs::absolute(p, ec);
  if (ec) n = p;
  n = n.lexically_normal();
  return n.has_filename() || !n.has_relative_path() ? n : n.parent_path();
}

// Whether `p` lies strictly below the folder `below` (both normalFolder).
bool strictlyBelow(const fs::path& p, const fs::path& below) {
  const fs::path rel = p.lexically_relative(below);
  return !rel.empty() && rel != "." && *rel.begin() != "..";
}

// Breadth first below `anchor` (itself included, six deep, at most 20000
// folders): each folder that holds a DICOM file `matches` says yes to
// (up to sixteen of a folder's files read: the series sought is a cine,
// most of the files of its folder, among a localiser's or two) is offered
// to `accept`, which gives the study's folder or declines; the first
// accepted is returned. `exhausted`: the search stopped at its bounds before
// it had looked everywhere.
std::optional<fs::path> findBelow(const fs::path& anchor, const std::function<bool(const dicom::ImageRecord&)>& matches,
                                  const std::function<std::optional<fs::path>(const fs::path&)>& accept, Progress& progress, bool& exhausted) {
  constexpr int kDepth = 6;
  constexpr std::size_t kFolders = 20000;
  std::vector<std::pair<fs::path, int>> queue = {{anchor, 0}};
  exhausted = false;
  for (std::size_t k = 0; k < queue.size(); ++k) {
    if (k == kFolders) {
      exhausted = true;
      break;
    }
    progress.checkCancelled();
    const auto [dir, depth] = queue[k];
    std::error_code ec;
    std::vector<fs::path> subdirs;
    int read = 0;
    bool found = false;
    for (auto it = fs::directory_iterator(dir, fs::directory_options::skip_permission_denied, ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
      const std::string name = it->path().filename().string();
      if (name.empty() || name[0] == '.') continue;
      if (it->is_directory(ec) && !it->is_symlink(ec)) {
        subdirs.push_back(it->path());
      } else if (!found && read < 16 && it->is_regular_file(ec) && looksLikeDicomFile(it->path())) {
        // Sixteen headers of others, and the folder holds none of what is sought; its folders are still searched.
        progress.checkCancelled();
        ++read;
        const auto scan = dicom::scanFile(it->path());
        found = !scan.images.empty() && matches(scan.images.front());
      }
    }
    if (found)
      if (auto study = accept(dir)) return study;
    if (depth < kDepth) {
      std::sort(subdirs.begin(), subdirs.end());
      for (auto& s : subdirs) queue.emplace_back(std::move(s), depth + 1);
    }
  }
  return std::nullopt;
}

} // namespace

std::string rememberedStudy(const std::string& source, const dicom::ScanResult* scan) {
  const dicom::SeriesScan* best = scan ? scan->bestCine() : nullptr;
  if (!best || best->images.empty()) return source;
  const fs::path file = best->images.front().path;
  auto repeatsIdentity = [&](const std::string& s) { return dicom::withholdIdentityWithinOf(file, s) != s; };
  if (!repeatsIdentity(source)) return source;
  const fs::path study = normalFolder(source);
  fs::path anchor = study;
  do anchor = anchor.parent_path();
  while (anchor.has_relative_path() && repeatsIdentity(anchor.string()));
  if (!best->isStack()) return std::string(kStudyReference) + dicom::uidHash(best->seriesInstanceUid) + kStudyReferenceBelow + anchor.string();
  // A stack's series may each have a folder of their own: it is found by a
  // folder of its study (any file there tells the study) at the depth of the
  // study's shallowest, as many folders up as the study lies above those,
  // where the stack is found again by its key.
  const std::string& studyUid = best->images.front().studyInstanceUid;
  int up = -1;
  for (const auto& s : scan->series)
    if (!s.images.empty() && s.images.front().studyInstanceUid == studyUid)
      for (const auto& f : s.folders) {
        const fs::path rel = normalFolder(f).lexically_relative(study);
        if (rel.empty() || *rel.begin() == "..") continue;
        const int depth = rel == "." ? 0 : int(std::distance(rel.begin(), rel.end()));
        if (up < 0 || depth < up) up = depth;
      }
  return std::string(kStackReference) + dicom::uidHash(studyUid) + kStudyReferenceStack + best->seriesInstanceUid + kStudyReferenceUp +
         std::to_string(std::max(up, 0)) + kStudyReferenceBelow + anchor.string();
}

LoadedInput loadStudyOrScene(const std::string& given, Progress& progress, bool keepTruth) {
  LoadedInput in;
  std::error_code ec;
  std::string input = given;
  if (isStudyReference(given)) {
    const std::string hash = studyReferenceHash(given);
    const fs::path below = normalFolder(studyReferenceFolder(given));
    const int up = studyReferenceUp(given);
    if (up < 0) throw dicom::ImportError("A study reference is damaged (its up= is not a count of folders); open the study's folder instead.");
    const std::string stack = studyReferenceStack(given);
    progress.report(0, "finding the study");
    bool exhausted = false;
    std::set<fs::path> tried;
    const auto found = findBelow(
        below,
        [&](const dicom::ImageRecord& r) { return dicom::uidHash(isStackReference(given) ? r.studyInstanceUid : r.seriesInstanceUid) == hash; },
        [&](const fs::path& dir) -> std::optional<fs::path> {
          if (stack.empty() && up == 0) return dir;  // a series: the folder that holds it
          fs::path study = normalFolder(dir);
          for (int k = 0; k < up; ++k) study = study.parent_path();
          if (!strictlyBelow(study, below) || !tried.insert(study).second) return std::nullopt;
          if (stack.empty()) return study;
          try {  // the folder of another series of the study, or a copy of it elsewhere: not this stack
            const dicom::ScanResult scan = dicom::scanPath(study, progress);
            const dicom::SeriesScan* s = scan.find(stack);
            if (s && s->layout.usable) return study;
          } catch (const dicom::ImportError&) {
          }
          return std::nullopt;
        },
        progress, exhausted);
    if (!found && exhausted)
      throw dicom::ImportError("The study was not found in the first 20000 folders, six deep, below " + below.string() + "; open its folder instead.");
    if (!found) throw dicom::ImportError("The study is no longer below " + below.string() + " (it may have been moved, renamed or removed).");
    const fs::path study = *found;
    input = study.string();
  }
  in.source = input;
  // A folder, or a file that looks like DICOM (the DICM marker at byte 128,
  // or a .dcm name): DICOM, so that a single file is refused as what it is
  // (one image, or damaged), not as bad scene JSON. Anything else is a scene.
  const bool dicomPath = std::filesystem::is_directory(input, ec) || (std::filesystem::is_regular_file(input, ec) && looksLikeDicomFile(input));
  if (dicomPath) {
    in.scan = dicom::scanPath(input, progress);
    // Sentences name files, whose folders are often named by the patient:
    // what repeats the identity is withheld, for every front end.
    const dicom::IdentityWithholder withheld(*in.scan);
    const dicom::SeriesScan* best = in.scan->bestCine();
    if (!best) throw dicom::ImportError(withheld(dicom::explainNoCine(*in.scan)));
    try {
      in.cine = dicom::loadCine(*best, progress);
    } catch (const dicom::ImportError& e) {
      throw dicom::ImportError(withheld(e.what()));
    }
    // A folder that holds more than one cine (two patients, or two
    // acquisitions): the largest is used, and the others are said.
    // A member of a stack that could be used is named as the stack, not alone.
    auto inAStack = [&](const dicom::SeriesScan& s) {
      return std::any_of(in.scan->series.begin(), in.scan->series.end(), [&](const dicom::SeriesScan& t) { return t.layout.usable && t.hasMember(s); });
    };
    std::vector<std::string> others;
    for (const auto& s : in.scan->series)
      if (&s != best && s.layout.usable && !inAStack(s))
        others.push_back(dicom::seriesName(s) + " (" + std::to_string(s.images.size()) + " images, " + s.studyLabel + ")");
    if (!others.empty()) {
      std::string w = "the folder holds " + std::to_string(others.size() + 1) + " cine series; " + dicom::seriesName(*best) + " (" +
                      std::to_string(best->images.size()) + " images, " + best->studyLabel + ") was used, not ";
      for (std::size_t k = 0; k < others.size(); ++k) w += (k ? ", " : "") + others[k];
      in.cine.warnings.push_back(w + ".");
    }
    // Single-slice series that seemed to belong together but do not make one stack: why.
    for (const auto& s : in.scan->series)
      if (s.isStack() && !s.layout.usable)
        in.cine.warnings.push_back(dicom::seriesName(s) + " does not make one stack: " + s.layout.problem);
    for (auto& w : in.cine.warnings) w = withheld(w);
  } else {
    // A path that names nothing is a folder gone missing (moved, renamed,
    // a recent entry or a session of another machine), not a scene.
    const std::filesystem::path asPath(input);
    std::error_code missing;
    if (asPath.extension() != ".json" && input.find('/') != std::string::npos && !std::filesystem::exists(asPath, missing))
      throw dicom::ImportError(input + ": no such folder or file (it may have been moved or renamed).");
    progress.report(0, "simulating the phantom");
    in.truth = phantom::simulatePhantom(phantom::loadScene(input), progress);
    in.cine = std::move(in.truth->image);
    if (!keepTruth) in.truth.reset();
    progress.report(1, "phantom ready");
  }
  return in;
}

} // namespace motiontf::gui
