#include "SessionFile.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <stdexcept>

namespace motiontf::gui {

std::string sessionToJson(const Session& s) {
  nlohmann::json j;
  j["version"] = 1;
  j["study"] = s.study;
  j["viewports"] = s.viewports;
  j["camerasLinked"] = s.camerasLinked;
  j["phasesLinked"] = s.phasesLinked;
  j["phase"] = s.phase;
  j["views"] = nlohmann::json::array();
  for (const auto& v : s.views)
    j["views"].push_back({{"design", nlohmann::json::parse(tf::designToJson(v.design))},
                          {"standardDvr", v.standardDvr},
                          {"phaseOffset", v.phaseOffset},
                          {"camera",
                           {{"position", v.camera.position}, {"focalPoint", v.camera.focalPoint}, {"viewUp", v.camera.viewUp}, {"viewAngle", v.camera.viewAngle}}}});
  return j.dump(2) + "\n";
}

Session parseSession(const std::string& text, const std::string& source) {
  try {
    const nlohmann::json j = nlohmann::json::parse(text);
    if (j.value("version", 0) != 1) throw std::invalid_argument("not a motiontf session (version 1)");
    Session s;
    s.study = j.at("study").get<std::string>();
    s.viewports = j.value("viewports", 1);
    s.camerasLinked = j.value("camerasLinked", true);
    s.phasesLinked = j.value("phasesLinked", true);
    s.phase = j.value("phase", 0);
    for (const auto& v : j.at("views")) {
      SessionView view;
      view.design = tf::parseDesign(v.at("design").dump(), source);
      view.standardDvr = v.value("standardDvr", false);
      view.phaseOffset = v.value("phaseOffset", 0);
      const auto& c = v.at("camera");
      view.camera.position = c.at("position").get<std::array<double, 3>>();
      view.camera.focalPoint = c.at("focalPoint").get<std::array<double, 3>>();
      view.camera.viewUp = c.at("viewUp").get<std::array<double, 3>>();
      view.camera.viewAngle = c.at("viewAngle").get<double>();
      s.views.push_back(std::move(view));
      if (s.views.size() == 4) break;
    }
    return s;
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    throw std::invalid_argument(what.rfind(source, 0) == 0 ? what : source + ": " + what);
  } catch (const std::exception& e) {
    throw std::invalid_argument(source + ": " + e.what());
  }
}

std::string studyForSessionFile(const std::string& study, const std::string& sessionFile) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (study.empty() || !fs::exists(study, ec)) return study;  // a scene name
  const fs::path folder = fs::absolute(fs::path(sessionFile), ec).parent_path();
  const fs::path rel = fs::absolute(study, ec).lexically_normal().lexically_relative(folder.lexically_normal());
  return rel.empty() ? study : rel.generic_string();
}

std::string studyFromSessionFile(const std::string& stored, const std::string& sessionFile) {
  namespace fs = std::filesystem;
  const fs::path p(stored);
  if (stored.empty() || p.is_absolute()) return stored;
  std::error_code ec;
  const fs::path resolved = (fs::absolute(fs::path(sessionFile), ec).parent_path() / p).lexically_normal();
  return fs::exists(resolved, ec) ? resolved.string() : stored;
}

} // namespace motiontf::gui
