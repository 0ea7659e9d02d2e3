#include "SessionFile.h"

#include "AtomicFile.h"
#include "StudyReference.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace motiontf::gui {
namespace {

void refuse(const std::string& what) { throw std::invalid_argument(what); }

// A camera VTK can place: finite, a focal point away from the eye, an up
// vector not along the view direction, an angle of a lens.
void checkCamera(const SessionCamera& c, std::size_t view) {
  const std::string where = "views[" + std::to_string(view) + "].camera";
  for (const auto* a : {&c.position, &c.focalPoint, &c.viewUp})
    for (double x : *a)
      if (!std::isfinite(x)) refuse(where + " has a value that is not a finite number");
  const double d[3] = {c.focalPoint[0] - c.position[0], c.focalPoint[1] - c.position[1], c.focalPoint[2] - c.position[2]};
  const double dn = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  const auto& u = c.viewUp;
  const double un = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
  if (!(dn > 1e-9)) refuse(where + ": the focal point is the position");
  if (!(un > 1e-9)) refuse(where + ": viewUp is zero");
  const double cross[3] = {d[1] * u[2] - d[2] * u[1], d[2] * u[0] - d[0] * u[2], d[0] * u[1] - d[1] * u[0]};
  if (std::sqrt(cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]) < 1e-6 * dn * un)
    refuse(where + ": viewUp lies along the view direction");
  if (!(c.viewAngle > 0 && c.viewAngle < 180)) refuse(where + ".viewAngle must be in (0, 180) degrees");
}

// An integer field, or `fallback` when absent; anything else (a fraction, a
// string, a number past int) is refused by name.
int integerField(const nlohmann::json& j, const char* key, int fallback, const std::string& where = {}) {
  if (!j.contains(key)) return fallback;
  const auto& v = j.at(key);
  const std::string name = where + key;
  if (!v.is_number_integer()) refuse(name + " must be a whole number");
  if (v.is_number_unsigned() ? v.get<std::uint64_t>() > std::uint64_t(std::numeric_limits<int>::max())
                             : (v.get<std::int64_t>() > std::numeric_limits<int>::max() || v.get<std::int64_t>() < std::numeric_limits<int>::min()))
    refuse(name + " is out of range");
  return int(v.get<std::int64_t>());
}

// The other kinds of field, each refused by name when it is there but not of its kind.
bool boolField(const nlohmann::json& j, const char* key, bool fallback, const std::string& where = {}) {
  if (!j.contains(key)) return fallback;
  if (!j.at(key).is_boolean()) refuse(where + key + " must be true or false");
  return j.at(key).get<bool>();
}
const nlohmann::json& member(const nlohmann::json& j, const char* key, const std::string& where = {}) {
  if (!j.is_object()) refuse(where.empty() ? "the session must be a JSON object" : where.substr(0, where.size() - 1) + " must be an object");
  if (!j.contains(key)) refuse(where + key + " is missing");
  return j.at(key);
}
double numberField(const nlohmann::json& j, const char* key, const std::string& where) {
  const auto& v = member(j, key, where);
  if (!v.is_number()) refuse(where + key + " must be a number");
  return v.get<double>();
}
std::array<double, 3> vectorField(const nlohmann::json& j, const char* key, const std::string& where) {
  const auto& v = member(j, key, where);
  if (!v.is_array() || v.size() != 3 || !std::all_of(v.begin(), v.end(), [](const nlohmann::json& x) { return x.is_number(); }))
    refuse(where + key + " must be three numbers");
  return {v[0].get<double>(), v[1].get<double>(), v[2].get<double>()};
}

} // namespace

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
    if (!j.is_object() || !j.contains("version") || !j["version"].is_number_integer() || j["version"].get<std::int64_t>() != 1)
      throw std::invalid_argument("not a motiontf session (version 1)");
    Session s;
    const auto& study = member(j, "study");
    if (!study.is_string() || study.get<std::string>().empty()) refuse("study must name the study's folder or scene");
    s.study = study.get<std::string>();
    s.viewports = integerField(j, "viewports", 1);
    s.camerasLinked = boolField(j, "camerasLinked", true);
    s.phasesLinked = boolField(j, "phasesLinked", true);
    s.phase = integerField(j, "phase", 0);
    if (s.viewports != 1 && s.viewports != 2 && s.viewports != 4) refuse("viewports must be 1, 2 or 4, got " + std::to_string(s.viewports));
    if (s.phase < 0 || s.phase > kMaxPhases) refuse("phase must be 0.." + std::to_string(kMaxPhases) + ", got " + std::to_string(s.phase));
    const auto& views = member(j, "views");
    if (!views.is_array() || views.size() < std::size_t(s.viewports) || views.size() > 4)
      refuse("views must list one entry per viewport (" + std::to_string(s.viewports) + ", at most 4)");
    for (const auto& v : views) {
      SessionView view;
      const std::string where = "views[" + std::to_string(s.views.size()) + "].";
      view.design = tf::parseDesign(member(v, "design", where).dump(), source);
      view.standardDvr = boolField(v, "standardDvr", false, where);
      view.phaseOffset = integerField(v, "phaseOffset", 0, where);
      const auto& c = member(v, "camera", where);
      const std::string at = where + "camera.";
      view.camera.position = vectorField(c, "position", at);
      view.camera.focalPoint = vectorField(c, "focalPoint", at);
      view.camera.viewUp = vectorField(c, "viewUp", at);
      view.camera.viewAngle = numberField(c, "viewAngle", at);
      checkCamera(view.camera, s.views.size());
      if (view.phaseOffset < 0 || view.phaseOffset > kMaxPhases)
        refuse("views[" + std::to_string(s.views.size()) + "].phaseOffset must be 0.." + std::to_string(kMaxPhases));
      s.views.push_back(std::move(view));
    }
    return s;
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    throw std::invalid_argument(what.rfind(source, 0) == 0 ? what : source + ": " + what);
  } catch (const nlohmann::json::parse_error& e) {
    // Not JSON: where, without the library's own numbering.
    std::string what = e.what();
    if (const auto at = what.find("] "); what.rfind("[json.exception", 0) == 0 && at != std::string::npos) what = what.substr(at + 2);
    throw std::invalid_argument(source + ": not valid JSON (" + what + ")");
  } catch (const std::exception& e) {
    throw std::invalid_argument(source + ": " + e.what());
  }
}

void writeSessionFile(const Session& s, const std::string& path) {
  const std::string text = sessionToJson(s);
  writeFileAtomically(path, [&](const std::filesystem::path& tmp) {
    std::ofstream out(tmp);
    out << text;
    return bool(out.flush());
  });
}

std::string studyForSessionFile(const std::string& study, const std::string& sessionFile) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (isStudyReference(study)) return withStudyReferenceFolder(study, studyForSessionFile(studyReferenceFolder(study), sessionFile));
  if (study.empty() || !fs::exists(study, ec)) return study;  // a scene name
  const fs::path folder = fs::absolute(fs::path(sessionFile), ec).parent_path();
  const fs::path rel = fs::absolute(study, ec).lexically_normal().lexically_relative(folder.lexically_normal());
  return rel.empty() ? study : rel.generic_string();
}

std::string studyFromSessionFile(const std::string& stored, const std::string& sessionFile) {
  namespace fs = std::filesystem;
  if (isStudyReference(stored)) return withStudyReferenceFolder(stored, studyFromSessionFile(studyReferenceFolder(stored), sessionFile));
  const fs::path p(stored);
  if (stored.empty() || p.is_absolute()) return stored;
  std::error_code ec;
  const fs::path resolved = (fs::absolute(fs::path(sessionFile), ec).parent_path() / p).lexically_normal();
  return fs::exists(resolved, ec) ? resolved.string() : stored;
}

} // namespace motiontf::gui
