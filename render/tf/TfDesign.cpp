#include "TfDesign.h"

#include "AtomicFile.h"

#include "EmbeddedResources.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace motiontf::tf {

using json = nlohmann::json;

ColourMap::ColourMap(std::string name, std::vector<std::array<double, 4>> points) : name_(std::move(name)), points_(std::move(points)) {
  if (points_.size() < 2) throw std::invalid_argument("colour map '" + name_ + "' needs at least two points");
  for (std::size_t i = 0; i < points_.size(); ++i) {
    for (double v : points_[i])
      if (!(v >= 0 && v <= 1)) throw std::invalid_argument("colour map '" + name_ + "': point " + std::to_string(i) + " has a value outside [0,1]");
    if (i && !(points_[i][0] > points_[i - 1][0]))
      throw std::invalid_argument("colour map '" + name_ + "': point positions must increase (point " + std::to_string(i) + ")");
  }
}

Rgb ColourMap::at(double x) const {
  x = std::clamp(x, 0.0, 1.0);
  if (x <= points_.front()[0]) return {points_.front()[1], points_.front()[2], points_.front()[3]};
  for (std::size_t i = 1; i < points_.size(); ++i)
    if (x <= points_[i][0]) {
      const auto& a = points_[i - 1];
      const auto& b = points_[i];
      const double t = (x - a[0]) / (b[0] - a[0]);
      return {a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2]), a[3] + t * (b[3] - a[3])};
    }
  return {points_.back()[1], points_.back()[2], points_.back()[3]};
}

namespace {

std::vector<std::string> namesUnder(const std::string& folder) {
  std::vector<std::string> out;
  for (const auto& [k, v] : resources::all())
    if (k.rfind(folder + "/", 0) == 0 && k.size() > folder.size() + 6 && k.substr(k.size() - 5) == ".json")
      out.push_back(k.substr(folder.size() + 1, k.size() - folder.size() - 6));
  return out;
}

void refuseUnknownKeys(const json& j, std::initializer_list<const char*> known, const std::string& where) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    bool ok = false;
    for (const char* k : known) ok = ok || it.key() == k;
    if (!ok) {
      std::string list;
      for (const char* k : known) list += std::string(list.empty() ? "" : ", ") + k;
      throw std::invalid_argument(where + ": unknown key '" + it.key() + "' (known: " + list + ")");
    }
  }
}

} // namespace

std::vector<std::string> colourMapNames() { return namesUnder("colormaps"); }

ColourMap colourMap(const std::string& name) {
  auto s = resources::find("colormaps/" + name + ".json");
  if (!s) {
    std::string list;
    for (const auto& n : colourMapNames()) list += (list.empty() ? "" : ", ") + n;
    throw std::invalid_argument("unknown colour map '" + name + "' (known: " + list + ")");
  }
  const json j = json::parse(*s);
  std::vector<std::array<double, 4>> pts;
  for (const auto& p : j.at("points")) pts.push_back({p.at(0).get<double>(), p.at(1).get<double>(), p.at(2).get<double>(), p.at(3).get<double>()});
  return ColourMap(name, pts);
}

OpacityCurve::OpacityCurve(std::vector<std::pair<double, double>> points) : points_(std::move(points)) {
  if (points_.size() < 2 || points_.size() > 64) throw std::invalid_argument("the opacity curve needs 2 to 64 points");
  for (std::size_t i = 0; i < points_.size(); ++i) {
    const auto [x, a] = points_[i];
    if (!(x >= 0 && x <= 1) || !(a >= 0 && a <= 1))
      throw std::invalid_argument("opacity curve point " + std::to_string(i) + " must lie in [0,1] x [0,1]");
    if (i && !(x > points_[i - 1].first)) throw std::invalid_argument("opacity curve positions must increase (point " + std::to_string(i) + ")");
  }
}

double OpacityCurve::at(double x) const {
  x = std::clamp(x, 0.0, 1.0);
  if (x <= points_.front().first) return points_.front().second;
  for (std::size_t i = 1; i < points_.size(); ++i)
    if (x <= points_[i].first) {
      const auto& a = points_[i - 1];
      const auto& b = points_[i];
      return a.second + (x - a.first) / (b.first - a.first) * (b.second - a.second);
    }
  return points_.back().second;
}

double OpacityCurve::maxOver(double lo, double hi) const {
  lo = std::clamp(lo, 0.0, 1.0), hi = std::clamp(hi, 0.0, 1.0);
  if (hi < lo) std::swap(lo, hi);
  double m = std::max(at(lo), at(hi));
  for (const auto& p : points_)
    if (p.first > lo && p.first < hi) m = std::max(m, p.second);
  return m;
}

std::string TfDesign::key() const {
  std::ostringstream o;
  o.precision(17);
  o << "colour=" << colour.text() << "|opacity=" << opacity.text() << "|map=" << colourMap.name();
  for (const auto& p : colourMap.points()) o << ";" << p[0] << "," << p[1] << "," << p[2] << "," << p[3];
  o << "|curve";
  for (const auto& p : curve.points()) o << ";" << p.first << "," << p.second;
  return o.str();
}

TfDesign parseDesign(const std::string& text, const std::string& source) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    throw std::invalid_argument(source + ": not valid JSON (byte " + std::to_string(e.byte) + ")");
  } catch (const json::exception&) {  // out_of_range: a number no double holds
    throw std::invalid_argument(source + ": not valid JSON (a number is out of range)");
  }
  if (!j.is_object()) throw std::invalid_argument(source + ": a design must be a JSON object");
  refuseUnknownKeys(j, {"version", "name", "description", "colour", "opacity", "colourMap", "opacityCurve"}, source);
  if (!j.contains("version") || !j["version"].is_number_integer())
    throw std::invalid_argument(source + ": 'version' is missing (this program writes version " + std::to_string(TfDesign::kVersion) + ")");
  if (j["version"].get<std::int64_t>() != TfDesign::kVersion)
    throw std::invalid_argument(source + ": design version " + std::to_string(j["version"].get<std::int64_t>()) + " is not supported (this program reads version " +
                                std::to_string(TfDesign::kVersion) + ")");
  auto str = [&](const char* key, const std::string& def) {
    if (!j.contains(key)) return def;
    if (!j[key].is_string()) throw std::invalid_argument(source + ": '" + key + "' must be a string");
    return j[key].get<std::string>();
  };
  TfDesign d;
  d.name = str("name", "untitled");
  d.description = str("description", "");
  auto expr = [&](const char* key, const std::string& def, const char* what) {
    const std::string t = str(key, def);
    try {
      return Expression::parse(t);
    } catch (const ExpressionError& e) {
      // A long expression is quoted by its start: the error says where.
      std::size_t cut = std::min<std::size_t>(t.size(), 77);
      while (cut > 0 && cut < t.size() && (static_cast<unsigned char>(t[cut]) & 0xC0) == 0x80) --cut;  // not inside a UTF-8 character
      const std::string quoted = t.size() > 80 ? t.substr(0, cut) + "..." : t;
      throw std::invalid_argument(source + ": " + what + " expression '" + quoted + "', " + e.what());
    }
  };
  d.colour = expr("colour", "lut(I)", "colour");
  d.opacity = expr("opacity", "I", "opacity");
  if (d.opacity.isColour()) throw std::invalid_argument(source + ": the opacity expression must be a number; lut(...) gives a colour");
  try {
    d.colourMap = colourMap(str("colourMap", "greyscale"));
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(source + ": " + e.what());
  }
  if (j.contains("opacityCurve")) {
    std::vector<std::pair<double, double>> pts;
    const auto& c = j["opacityCurve"];
    if (!c.is_array()) throw std::invalid_argument(source + ": 'opacityCurve' must be an array of [x, opacity] pairs");
    for (const auto& p : c) {
      if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number())
        throw std::invalid_argument(source + ": 'opacityCurve' must be an array of [x, opacity] pairs");
      pts.emplace_back(p[0].get<double>(), p[1].get<double>());
    }
    try {
      d.curve = OpacityCurve(pts);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(source + ": " + e.what());
    }
  }
  return d;
}

std::string designToJson(const TfDesign& d) {
  json j;
  j["version"] = TfDesign::kVersion;
  j["name"] = d.name;
  if (!d.description.empty()) j["description"] = d.description;
  j["colour"] = d.colour.text();
  j["opacity"] = d.opacity.text();
  j["colourMap"] = d.colourMap.name();
  json c = json::array();
  for (const auto& p : d.curve.points()) c.push_back({p.first, p.second});
  j["opacityCurve"] = c;
  return j.dump(2) + "\n";
}

TfDesign loadDesign(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::invalid_argument(path + ": cannot be read");
  in.seekg(0, std::ios::end);
  const auto size = in.tellg();
  if (size > (1 << 20)) throw std::invalid_argument(path + ": larger than 1 MiB, not a design file");
  in.seekg(0);
  std::string text(static_cast<std::size_t>(size), '\0');
  in.read(text.data(), size);
  return parseDesign(text, path);
}

void saveDesign(const TfDesign& d, const std::string& path) {
  writeFileAtomically(path, [&](const std::filesystem::path& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << designToJson(d);
    return bool(out.flush());
  });
}

std::vector<std::string> presetNames() { return namesUnder("presets"); }

TfDesign preset(const std::string& name) {
  auto s = resources::find("presets/" + name + ".json");
  if (!s) throw std::invalid_argument("unknown preset '" + name + "'");
  return parseDesign(*s, "preset " + name);
}

} // namespace motiontf::tf
