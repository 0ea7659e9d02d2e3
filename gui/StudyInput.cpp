#include "StudyInput.h"

#include <cctype>
#include <fstream>

#include "CineLoader.h"
#include "ImportError.h"
#include "Scene.h"

#include <filesystem>

namespace motiontf::gui {

LoadedInput loadStudyOrScene(const std::string& input, Progress& progress, bool keepTruth) {
  LoadedInput in;
  std::error_code ec;
  // A folder, or a file that looks like DICOM (the DICM marker at byte 128,
  // or a .dcm name): DICOM, so that a single file is refused as what it is
  // (one image, or damaged), not as bad scene JSON. Anything else is a scene.
  auto looksLikeDicom = [&](const std::filesystem::path& f) {
    std::string ext = f.extension().string();
    for (char& c : ext) c = char(std::tolower((unsigned char)c));
    if (ext == ".dcm") return true;
    std::ifstream in(f, std::ios::binary);
    char head[132] = {};
    return in.read(head, sizeof head) && std::string(head + 128, 4) == "DICM";
  };
  const bool dicomPath = std::filesystem::is_directory(input, ec) || (std::filesystem::is_regular_file(input, ec) && looksLikeDicom(input));
  if (dicomPath) {
    in.scan = dicom::scanPath(input, progress);
    const dicom::SeriesScan* best = in.scan->bestCine();
    if (!best) throw dicom::ImportError(dicom::explainNoCine(*in.scan));
    in.cine = dicom::loadCine(*best, progress);
    // A folder that holds more than one cine (two patients, or two
    // acquisitions): the largest is used, and the others are said.
    std::vector<std::string> others;
    for (const auto& s : in.scan->series)
      if (&s != best && s.layout.usable)
        others.push_back("series " + (s.seriesNumber ? std::to_string(*s.seriesNumber) : s.seriesInstanceUid) + " (" + std::to_string(s.images.size()) +
                         " images, " + s.studyLabel + ")");
    if (!others.empty()) {
      std::string w = "the folder holds " + std::to_string(others.size() + 1) + " cine series; series " +
                      (best->seriesNumber ? std::to_string(*best->seriesNumber) : best->seriesInstanceUid) + " (" + std::to_string(best->images.size()) +
                      " images, " + best->studyLabel + ") was used, not ";
      for (std::size_t k = 0; k < others.size(); ++k) w += (k ? ", " : "") + others[k];
      in.cine.warnings.push_back(w + ".");
    }
    // Warnings name files, whose folders are often named by the patient:
    // what repeats the identity is withheld, for every front end.
    if (!best->images.empty())
      for (auto& w : in.cine.warnings) w = dicom::withholdIdentityWithinOf(best->images.front().path, w);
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
