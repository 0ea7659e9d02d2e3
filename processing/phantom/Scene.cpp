#include "Scene.h"

#include "EmbeddedResources.h"

#include <nlohmann/json.hpp>

#include <fstream>
#include <set>
#include <sstream>

namespace motiontf::phantom {
namespace {

using json = nlohmann::json;

std::string num(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

// Reads one JSON object, remembering which keys were used, so that any key
// left over (a typo, an unknown option) is refused by name.
class Reader {
public:
  Reader(const json& j, std::string path, const std::string& source) : j_(j), path_(std::move(path)), source_(source) {
    if (!j_.is_object()) fail(path_.empty() ? "the scene" : path_, "must be a JSON object");
  }

  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    throw SceneError(source_ + ": '" + key + "' " + what + ".");
  }
  std::string key(const std::string& k) const { return path_.empty() ? k : path_ + "." + k; }
  bool has(const std::string& k) const { return j_.contains(k); }

  double number(const std::string& k, double def, double lo, double hi) {
    used_.insert(k);
    if (!j_.contains(k)) return def;
    const json& v = j_.at(k);
    if (!v.is_number()) fail(key(k), "must be a number, not " + std::string(v.type_name()));
    double d = v.get<double>();
    if (!(d >= lo && d <= hi)) fail(key(k), "must lie in [" + num(lo) + ", " + num(hi) + "], got " + num(d));
    return d;
  }
  std::optional<double> optionalNumber(const std::string& k, double lo, double hi) {
    if (!j_.contains(k)) {
      used_.insert(k);
      return std::nullopt;
    }
    return number(k, 0, lo, hi);
  }
  int integer(const std::string& k, int def, int lo, int hi) {
    used_.insert(k);
    if (!j_.contains(k)) return def;
    const json& v = j_.at(k);
    if (!v.is_number_integer()) fail(key(k), "must be an integer, not " + std::string(v.is_number() ? "a fraction" : v.type_name()));
    long long d = v.get<long long>();
    if (d < lo || d > hi) fail(key(k), "must lie in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + std::to_string(d));
    return int(d);
  }
  bool boolean(const std::string& k, bool def) {
    used_.insert(k);
    if (!j_.contains(k)) return def;
    if (!j_.at(k).is_boolean()) fail(key(k), "must be true or false");
    return j_.at(k).get<bool>();
  }
  std::string string(const std::string& k, const std::string& def, const std::vector<std::string>& allowed = {}) {
    used_.insert(k);
    if (!j_.contains(k)) return def;
    if (!j_.at(k).is_string()) fail(key(k), "must be a string");
    std::string s = j_.at(k).get<std::string>();
    if (!allowed.empty() && std::find(allowed.begin(), allowed.end(), s) == allowed.end()) {
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
      fail(key(k), "must be one of " + list + ", got '" + s + "'");
    }
    return s;
  }
  template <size_t N, typename T>
  std::array<T, N> array(const std::string& k, std::array<T, N> def, double lo, double hi) {
    used_.insert(k);
    if (!j_.contains(k)) return def;
    const json& v = j_.at(k);
    if (!v.is_array() || v.size() != N) fail(key(k), "must be an array of " + std::to_string(N) + " numbers");
    std::array<T, N> out{};
    for (size_t i = 0; i < N; ++i) {
      const std::string ki = key(k) + "[" + std::to_string(i) + "]";
      if (!v[i].is_number()) fail(ki, "must be a number");
      if constexpr (std::is_integral_v<T>)
        if (!v[i].is_number_integer()) fail(ki, "must be an integer");
      double d = v[i].get<double>();
      if (!(d >= lo && d <= hi)) fail(ki, "must lie in [" + num(lo) + ", " + num(hi) + "], got " + num(d));
      out[i] = T(d);
    }
    return out;
  }
  std::optional<Reader> object(const std::string& k) {
    used_.insert(k);
    if (!j_.contains(k)) return std::nullopt;
    return Reader(j_.at(k), key(k), source_);
  }
  const json* list(const std::string& k) {
    used_.insert(k);
    if (!j_.contains(k)) return nullptr;
    if (!j_.at(k).is_array()) fail(key(k), "must be an array");
    return &j_.at(k);
  }
  void finish() const {
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (!used_.count(it.key())) fail(key(it.key()), "is not a known key here");
  }

private:
  const json& j_;
  std::string path_;
  const std::string& source_;
  std::set<std::string> used_;
};

void readLeftVentricle(Reader r, LeftVentricleSpec& lv) {
  lv.centreOffsetMm = r.array<3, double>("centreOffsetMm", lv.centreOffsetMm, -500, 500);
  lv.endocardialRadiusMm = r.number("endocardialRadiusMm", lv.endocardialRadiusMm, 5, 60);
  lv.endocardialHalfLengthMm = r.number("endocardialHalfLengthMm", lv.endocardialHalfLengthMm, 5, 100);
  lv.wallThicknessMm = r.number("wallThicknessMm", lv.wallThicknessMm, 2, 25);
  lv.baseAboveCentreMm = r.number("baseAboveCentreMm", lv.baseAboveCentreMm, 0, 100);
  lv.ejectionFraction = r.number("ejectionFraction", lv.ejectionFraction, 0.05, 0.85);
  lv.longitudinalShortening = r.number("longitudinalShortening", lv.longitudinalShortening, 0, 0.3);
  lv.twistDeg = r.number("twistDeg", lv.twistDeg, -30, 30);
  lv.bloodIntensity = r.number("bloodIntensity", lv.bloodIntensity, 0, 30000);
  lv.myocardiumIntensity = r.number("myocardiumIntensity", lv.myocardiumIntensity, 0, 30000);
  lv.endSystoleFraction = r.number("endSystoleFraction", lv.endSystoleFraction, 0.2, 0.5);
  r.finish();
  if (lv.baseAboveCentreMm >= lv.endocardialHalfLengthMm)
    r.fail(r.key("baseAboveCentreMm"), "must be below the cavity's half length (endocardialHalfLengthMm), or the base would not cut the cavity");
  if (lv.longitudinalShortening >= lv.ejectionFraction)
    r.fail(r.key("longitudinalShortening"), "must be smaller than ejectionFraction (the cavity cannot widen in systole)");
}

EffectSpec readEffect(Reader r, std::set<std::string>& seen) {
  EffectSpec e;
  e.type = r.string("type", "", knownEffects());
  if (e.type.empty()) r.fail(r.key("type"), "is required");
  if (!seen.insert(e.type).second) r.fail(r.key("type"), "lists '" + e.type + "' a second time");
  if (e.type == "ricianNoise") {
    e.sigma = r.optionalNumber("sigma", 0, 1e5);
    e.snr = r.optionalNumber("snr", 0.5, 1e4);
    if (e.sigma.has_value() == e.snr.has_value()) r.fail(r.key("sigma"), "or 'snr' must be given, one of the two");
  } else if (e.type == "strainIntensity") {
    e.gain = r.number("gain", e.gain, -3, 3);
  } else if (e.type == "sliceProfile") {
    e.thicknessMm = r.number("thicknessMm", 0, 0.1, 50);
    if (e.thicknessMm == 0) r.fail(r.key("thicknessMm"), "is required");
    e.shape = r.string("shape", e.shape, {"gaussian", "rect"});
    e.samples = r.integer("samples", e.samples, 1, 31);
  } else if (e.type == "breathingDrift") {
    e.amplitudeMm = r.number("amplitudeMm", e.amplitudeMm, 0, 10);
    e.direction = r.array<3, double>("direction", e.direction, -1, 1);
    if (e.direction[0] == 0 && e.direction[1] == 0 && e.direction[2] == 0) r.fail(r.key("direction"), "must not be zero");
    e.breathsPerCycle = r.number("breathsPerCycle", e.breathsPerCycle, 0, 2);
    e.perSliceBreathHold = r.boolean("perSliceBreathHold", e.perSliceBreathHold);
  } else if (e.type == "gatingJitter") {
    e.sigmaMs = r.number("sigmaMs", 0, 0, 100);
  }
  r.finish();
  return e;
}

} // namespace

const std::vector<std::string>& knownEffects() {
  static const std::vector<std::string> k{"ricianNoise", "strainIntensity", "sliceProfile", "breathingDrift", "gatingJitter"};
  return k;
}

const EffectSpec* Scene::effect(const std::string& type) const {
  for (const auto& e : effects)
    if (e.type == type) return &e;
  return nullptr;
}

Scene parseScene(const std::string& text, const std::string& source) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    throw SceneError(source + ": not valid JSON (byte " + std::to_string(e.byte) + ").");
  } catch (const json::exception&) {  // out_of_range: a number no double holds
    throw SceneError(source + ": not valid JSON (a number is out of range).");
  }
  Scene s;
  Reader r(j, "", source);
  s.version = r.integer("version", 1, 1, 1);
  s.name = r.string("name", std::filesystem::path(source).stem().string());
  s.description = r.string("description", "");
  s.seed = std::uint64_t(r.integer("seed", 1, 0, 2147483647));
  if (auto g = r.object("grid")) {
    s.grid.size = g->array<3, int>("size", s.grid.size, 1, 1024);
    s.grid.spacingMm = g->array<3, double>("spacingMm", s.grid.spacingMm, 0.1, 50);
    s.grid.phases = g->integer("phases", s.grid.phases, 2, 100);
    s.grid.rrIntervalMs = g->number("rrIntervalMs", s.grid.rrIntervalMs, 250, 2500);
    g->finish();
    const double voxels = double(s.grid.size[0]) * s.grid.size[1] * s.grid.size[2] * s.grid.phases;
    if (voxels > 2e8) g->fail("grid", "asks for " + num(voxels) + " voxels over all phases; at most 2e8 are simulated");
  }
  if (auto a = r.object("anatomy")) {
    if (auto lv = a->object("leftVentricle")) readLeftVentricle(*lv, s.leftVentricle);
    if (auto rv = a->object("rightVentricle")) {
      RightVentricleSpec spec;
      spec.radiusMm = rv->number("radiusMm", spec.radiusMm, 10, 60);
      spec.wallThicknessMm = rv->number("wallThicknessMm", spec.wallThicknessMm, 1, 10);
      spec.bloodIntensity = rv->number("bloodIntensity", spec.bloodIntensity, 0, 30000);
      spec.myocardiumIntensity = rv->number("myocardiumIntensity", spec.myocardiumIntensity, 0, 30000);
      rv->finish();
      s.rightVentricle = spec;
    }
    if (const json* d = a->list("distractors")) {
      std::set<std::string> kinds;
      for (size_t i = 0; i < d->size(); ++i) {
        Reader dr((*d)[i], "anatomy.distractors[" + std::to_string(i) + "]", source);
        DistractorSpec ds;
        ds.kind = dr.string("kind", "", {"chestWall", "liver", "spine"});
        if (ds.kind.empty()) dr.fail(dr.key("kind"), "is required");
        if (!kinds.insert(ds.kind).second) dr.fail(dr.key("kind"), "lists '" + ds.kind + "' a second time");
        const double def = ds.kind == "chestWall" ? 700 : ds.kind == "liver" ? 300 : 450;
        ds.intensity = dr.number("intensity", def, 0, 30000);
        dr.finish();
        s.distractors.push_back(ds);
      }
    }
    a->finish();
  }
  if (const json* e = r.list("effects")) {
    std::set<std::string> seen;
    for (size_t i = 0; i < e->size(); ++i) s.effects.push_back(readEffect(Reader((*e)[i], "effects[" + std::to_string(i) + "]", source), seen));
  }
  r.finish();
  s.canonicalJson = j.dump();
  return s;
}

std::vector<std::string> builtInSceneNames() {
  std::vector<std::string> names;
  for (const auto& [k, v] : resources::all())
    if (k.rfind("scenes/", 0) == 0) names.push_back(std::filesystem::path(k).stem().string());
  return names;
}

Scene loadScene(const std::string& pathOrName) {
  if (auto text = resources::find("scenes/" + pathOrName + ".json"); text && !std::filesystem::exists(pathOrName))
    return parseScene(*text, "scenes/" + pathOrName + ".json");
  std::error_code ec;
  const auto status = std::filesystem::status(pathOrName, ec);
  if (!std::filesystem::exists(status)) {
    std::string names;
    for (const auto& n : builtInSceneNames()) names += (names.empty() ? "" : ", ") + n;
    throw SceneError(pathOrName + ": no such scene file, and not a built-in scene (" + names + ").");
  }
  // Only a regular file is read: a FIFO or a device would block or never end.
  if (std::filesystem::is_directory(status)) throw SceneError(pathOrName + ": a folder, not a scene file (a scene is a JSON file); refused.");
  if (!std::filesystem::is_regular_file(status))
    throw SceneError(pathOrName + ": neither a folder nor a regular file (a FIFO, a device or a socket); refused.");
  const auto size = std::filesystem::file_size(pathOrName, ec);
  if (!ec && size > (1u << 20)) throw SceneError(pathOrName + ": larger than 1 MiB, which no scene is; refused.");
  std::ifstream in(pathOrName, std::ios::binary);
  if (!in || ec) throw SceneError(pathOrName + ": cannot be read.");
  std::stringstream ss;
  ss << in.rdbuf();
  return parseScene(ss.str(), pathOrName);
}

} // namespace motiontf::phantom
