// motiontf process: one study of a cohort, end to end and idempotent. It
// loads the study, computes its motion (or takes it from the motion cache),
// exports one annotated loop per design through the frame pipeline (the same
// exporter as `motiontf export`), and writes summary.json: geometry, heart
// rate, motion statistics, cycle closure, timings and the tool version.
//
// Everything is made in a hidden folder beside --out and renamed into place
// at the end, so --out holds either the previous run or this one, never half
// of one. The done-marker holds a hash of the inputs (every file's name, size
// and modification time) and of the parameters (designs, loop options, flow
// parameters, tool version): a rerun with neither changed does nothing. A
// failed study gets a summary.json with its status and reason and no marker,
// so the next run tries it again.
#include "Cohort.h"
#include "CommandSupport.h"
#include "Commands.h"

#include "AtomicFile.h"
#include "Attributes.h"
#include "DicomScanner.h"
#include "ImportError.h"
#include "LoopExport.h"
#include "MotionCache.h"
#include "OpenCLContext.h"
#include "Scene.h"
#include "Trilinear.h"

#include <nlohmann/json.hpp>


#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <iostream>

namespace fs = std::filesystem;
using nlohmann::json;

namespace motiontf::app {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::string hex64(const std::string& s) {
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", (unsigned long long)fnv1a(s));
  return b;
}

std::string utcNow() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return b;
}

// What the study is read from, as names, sizes and modification times: a
// changed, added or removed file changes it, and nothing needs to be read.
std::string inputsFingerprint(const std::string& input) {
  std::error_code ec;
  const fs::path root(input);
  std::vector<std::string> rows;
  auto add = [&](const fs::path& p, const std::string& rel) {
    const auto size = fs::file_size(p, ec);
    const auto mtime = fs::last_write_time(p, ec).time_since_epoch().count();
    rows.push_back(rel + "\t" + std::to_string(size) + "\t" + std::to_string(mtime));
  };
  if (fs::is_directory(root, ec)) {
    for (auto it = fs::recursive_directory_iterator(root, fs::directory_options::skip_permission_denied, ec);
         !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
      if (isHidden(it->path())) {
        if (it->is_directory(ec)) it.disable_recursion_pending();
        continue;
      }
      if (it->is_regular_file(ec)) add(it->path(), it->path().lexically_relative(root).generic_string());
    }
  } else if (fs::is_regular_file(root, ec)) {
    add(root, root.filename().string());
  } else {
    rows.push_back("scene:" + input);  // a built-in scene: its name and the tool version say it all
  }
  std::sort(rows.begin(), rows.end());
  std::string all;
  for (const auto& r : rows) all += r + "\n";
  return hex64(all);
}

// The first DICOM file of a folder (or the file itself), to read identity
// from; empty when there is none.
fs::path firstDicomFile(const gui::LoadedInput& loaded) {
  if (loaded.scan)
    for (const auto& s : loaded.scan->series)
      if (!s.images.empty()) return s.images.front().path;
  return {};
}

std::string replaceAll(std::string s, const std::string& from, const std::string& to) {
  if (from.empty()) return s;
  for (std::size_t at = s.find(from); at != std::string::npos; at = s.find(from, at + to.size())) s.replace(at, from.size(), to);
  return s;
}

std::string safeFileName(const std::string& s) {
  std::string r;
  for (char c : s) r += (std::isalnum((unsigned char)c) || c == '-' || c == '_' || c == '.') ? c : '-';
  return r.empty() ? "design" : r;
}

std::string extensionOf(const std::string& format) {
  if (format == "mp4") return ".mp4";
  if (format == "webm") return ".webm";
  if (format == "apng") return ".apng";
  if (format == "dcm") return ".dcm";
  if (format == "png") return "";  // a folder of PNG frames
  throw std::invalid_argument("--format " + format + ": choose mp4, webm, apng, dcm or png");
}

struct Request {
  std::string ext;
  std::vector<tf::TfDesign> designs;
  gui::LoopOptions base;  // the first design's tile; each loop puts its own design in it
};

Request request(const ProcessArgs& a) {
  Request r;
  r.ext = extensionOf(a.format);
  for (const auto& d : a.designs) r.designs.push_back(designFrom(d));
  if (r.designs.empty()) throw std::invalid_argument("give at least one --design");
  r.base.tiles.push_back({r.designs.front(), a.azimuth, a.elevation, std::nullopt, 0});
  r.base.width = a.width, r.base.height = a.height, r.base.beats = a.beats;
  r.base.compose.chain = !a.noChain;
  r.base.compose.history = a.history;
  r.base.validate();
  return r;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const auto k = std::size_t(std::clamp(q, 0.0, 1.0) * double(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + long(k), v.end());
  return v[k];
}

// The evidence above which a voxel of a phase counts as moving tissue: the
// tenth of the voxels with evidence that have the most (every voxel when the
// field has no evidence). Relative, because evidence scales with the noise
// of the series.
float movingTissueThreshold(const float* e, std::size_t n) {
  if (!e) return -1;
  std::vector<double> positive;
  for (std::size_t i = 0; i < n; ++i)
    if (e[i] > 0) positive.push_back(e[i]);
  return positive.empty() ? 2.0f : float(percentile(std::move(positive), 0.9));
}

// Per phase: the mean displacement (weighted by the motion evidence) and its
// 99th percentile over moving tissue. Cycle closure: points of moving tissue
// at phase 0 carried round all phases, and how far from their start they end.
json motionStatistics(const MotionField4D& f) {
  const auto& g = f.geometry;
  const std::size_t n = g.voxelsPerPhase(), nt = g.size[3];
  json perPhase = json::array();
  double meanSum = 0, peak = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    const float* u = f.phase(t);
    const float* e = f.evidenceOf(t);
    double wsum = 0, msum = 0;
    const float moving = movingTissueThreshold(e, n);
    std::vector<double> strong;
    for (std::size_t i = 0; i < n; ++i) {
      const double m = speedOf(u + 3 * i);
      const double w = e ? double(e[i]) : 1.0;
      wsum += w, msum += w * m;
      if (!e || e[i] >= moving) strong.push_back(m);
    }
    const double mean = wsum > 0 ? msum / wsum : 0, p99 = percentile(std::move(strong), 0.99);
    perPhase.push_back({{"phase", t}, {"meanMm", mean}, {"p99Mm", p99}});
    meanSum += mean, peak = std::max(peak, p99);
  }

  // Chains round the cycle from phase 0, at most about 20 000 of them.
  std::vector<std::size_t> starts;
  const float* e0 = f.evidenceOf(0);
  const float moving0 = movingTissueThreshold(e0, n);
  for (std::size_t i = 0; i < n; ++i)
    if (!e0 || e0[i] >= moving0) starts.push_back(i);
  const std::size_t stride = std::max<std::size_t>(1, starts.size() / 20000);
  const auto& D = g.direction;  // columns: the index axes in patient space
  std::vector<double> residual;
  for (std::size_t k = 0; k < starts.size(); k += stride) {
    const std::size_t i = starts[k];
    const double p0[3] = {double(i % g.size[0]), double((i / g.size[0]) % g.size[1]), double(i / (g.size[0] * g.size[1]))};
    double p[3] = {p0[0], p0[1], p0[2]};
    for (std::size_t t = 0; t < nt; ++t) {
      double u[3];
      flow::sampleTrilinear<3>(f.phase(t), {g.size[0], g.size[1], g.size[2]}, p[0], p[1], p[2], u);
      for (int a = 0; a < 3; ++a) p[a] += (D[0 * 3 + a] * u[0] + D[1 * 3 + a] * u[1] + D[2 * 3 + a] * u[2]) / g.spacingMm[a];
    }
    double d2 = 0;
    for (int a = 0; a < 3; ++a) d2 += std::pow((p[a] - p0[a]) * g.spacingMm[a], 2);
    residual.push_back(std::sqrt(d2));
  }
  double rmean = 0;
  for (double r : residual) rmean += r;
  rmean = residual.empty() ? 0 : rmean / double(residual.size());
  return {{"meanMm", nt ? meanSum / double(nt) : 0},
          {"peakMm", peak},
          {"perPhase", perPhase},
          {"closure", {{"chains", residual.size()}, {"meanMm", rmean}, {"p95Mm", percentile(residual, 0.95)}}}};
}

void writeJson(const fs::path& p, const json& j) {
  std::ofstream o(p);
  o << j.dump(2) << "\n";
  o.close();
  if (!o) throw std::runtime_error(p.string() + ": could not be written (disk full or not writable).");
}

// OUT is replaced by the finished stage: the old one is moved aside first
// (under a temporary name that the next run removes if this one dies), so
// OUT is either the old run or the new one.
void replaceFolder(const fs::path& stage, const fs::path& out) {
  std::error_code ec;
  if (fs::exists(out, ec)) {
    const fs::path old = temporaryBeside(out);
    fs::rename(out, old);
    try {
      fs::rename(stage, out);
    } catch (...) {
      fs::rename(old, out, ec);  // the previous result stays
      throw;
    }
    fs::remove_all(old, ec);
  } else {
    fs::rename(stage, out);
  }
}

} // namespace

void checkProcessRequest(const ProcessArgs& a) { (void)request(a); }

int runProcess(const ProcessArgs& a) {
  const auto t0 = Clock::now();
  const fs::path out = fs::absolute(a.out).lexically_normal();
  std::error_code ec;
  // Only a folder this command made is ever replaced.
  if (fs::exists(out, ec)) {
    if (!fs::is_directory(out, ec)) {
      std::cerr << "motiontf: " << out.string() << " is a file, not a study output folder; choose another --out.\n";
      return kProcessBadInput;
    }
    if (!fs::is_empty(out, ec) && !fs::exists(out / kSummaryFile, ec) && !fs::exists(out / kDoneMarker, ec)) {
      std::cerr << "motiontf: " << out.string() << " holds files that motiontf process did not write; choose a new or empty --out.\n";
      return kProcessBadInput;
    }
  }
  // The request itself (designs, format, loop options) is checked before the
  // study or --out is touched: a mistyped argument is refused, and a finished
  // result in --out stays as it was.
  std::string ext;
  std::vector<tf::TfDesign> designs;
  gui::LoopOptions base;
  try {
    const Request r = request(a);
    ext = r.ext, designs = r.designs, base = r.base;
    // An input that names nothing (a mistyped folder) is such a request too.
    const auto scenes = phantom::builtInSceneNames();
    if (!fs::exists(a.input, ec) && std::find(scenes.begin(), scenes.end(), a.input) == scenes.end())
      throw std::invalid_argument(a.input + ": no such folder or file");
    requireWritableFolderFor(out, true);
  } catch (const std::exception& e) {
    std::cerr << "motiontf: " << e.what() << " (" << out.string() << " was left as it was)\n";
    return kProcessBadInput;
  }
  fs::create_directories(out.parent_path(), ec);
  removeAbandonedTemporaries(out);

  Progress progress = progressLine();
  CancelOnSignals cancelOnSignals(progress);

  json summary = {{"tool", {{"name", "motiontf"}, {"version", MOTIONTF_VERSION}}}};
  std::string name = a.name.empty() ? fs::path(a.input).filename().string() : a.name;
  summary["name"] = name;
  const fs::path stage = temporaryBeside(out);
  auto cleanStage = [&] { fs::remove_all(stage, ec); };
  // The input's path in a message is shown as its name (which is withheld
  // when it repeats the patient's identity).
  auto sentence = [&](const std::string& what) {
    std::string s = replaceAll(what, fs::absolute(a.input).lexically_normal().string(), name);
    // The input as given, where it is long enough not to match inside other words ("." would).
    if (a.input.size() > 3) s = replaceAll(s, a.input, name);
    return withheldWithinFromAnyFile(a.input, s);
  };

  bool nameChecked = false;
  auto fail = [&](int code, const std::string& status, const std::string& reason) {
    cleanStage();
    if (!nameChecked) name = withheldFromAnyFile(a.input, name), summary["name"] = name;
    summary["status"] = status;
    summary["reason"] = sentence(reason);
    summary["finished"] = utcNow();
    summary["seconds"]["total"] = since(t0);
    try {
      fs::create_directories(stage);
      writeJson(stage / kSummaryFile, summary);
      replaceFolder(stage, out);
    } catch (const std::exception& e) {
      cleanStage();
      std::cerr << "motiontf: " << e.what() << "\n";
    }
    endProgressLine();
    std::cerr << "motiontf: " << status << ": " << summary["reason"].get<std::string>() << "\n";
    return code;
  };

  HeadlessGui headless;
  try {
    const flow::FlowParams flowParams;
    json params = {{"designs", json::array()}, {"format", a.format}, {"size", {a.width, a.height}}, {"beats", a.beats},
                   {"history", a.history}, {"chain", !a.noChain}, {"azimuth", a.azimuth}, {"elevation", a.elevation},
                   {"flow", flowParams.key()}, {"attributes", kAttributeDefinition}, {"version", MOTIONTF_VERSION}};
    for (const auto& d : designs) params["designs"].push_back(tf::designToJson(d));
    const std::string inputs = inputsFingerprint(a.input);
    const std::string key = hex64(inputs + "\n" + params.dump());

    // Nothing changed since the last finished run: nothing to do.
    const json marker = readJsonFile(out / kDoneMarker);
    if (marker.is_object() && marker.value("key", "") == key && fs::exists(out / kSummaryFile, ec)) {
      bool whole = true;
      for (const auto& f : marker.value("outputs", json::array())) {
        const fs::path p = out / f.get<std::string>();
        // There, and not an empty file (a loop truncated to nothing is no loop).
        whole = whole && fs::exists(p, ec) && (fs::is_directory(p, ec) ? !fs::is_empty(p, ec) : fs::file_size(p, ec) > 0);
      }
      if (whole) {
        // Its summary dated now: a workflow that judges by file times (Snakemake)
        // then sees the study as made after the inputs it just checked.
        fs::last_write_time(out / kSummaryFile, fs::file_time_type::clock::now(), ec);
        std::printf("%s: up to date (finished %s; inputs and parameters unchanged)\n", out.filename().c_str(),
                    marker.value("finished", "").c_str());
        return kProcessDone;
      }
    }

    fs::create_directories(stage);
    const auto tImport = Clock::now();
    auto loaded = std::make_shared<gui::LoadedInput>(loadStudyOrScene(a.input, progress, false));
    const double importSeconds = since(tImport);
    if (const fs::path f = firstDicomFile(*loaded); !f.empty()) name = dicom::withholdIdentityOf(f, name);
    nameChecked = true;
    summary["name"] = name;
    const Cine4D& cine = loaded->cine;
    const auto& g = cine.geometry();
    summary["study"] = {{"label", cine.studyLabel}, {"seriesDescription", cine.seriesDescription}};
    summary["geometry"] = {{"columns", g.size[0]}, {"rows", g.size[1]}, {"slices", g.size[2]}, {"phases", g.size[3]},
                           {"spacingMm", g.spacingMm}, {"triggerTimesMs", cine.triggerTimesMs},
                           {"triggerTimesFromHeader", cine.triggerTimesFromHeader}};
    summary["heart"] = {{"rrIntervalMs", cine.rrIntervalMs > 0 ? json(cine.rrIntervalMs) : json(nullptr)},
                        {"heartRateBpm", cine.rrIntervalMs > 0 ? json(60000.0 / cine.rrIntervalMs) : json(nullptr)}};
    summary["warnings"] = json::array();
    for (const auto& w : cine.warnings) summary["warnings"].push_back(sentence(w));

    auto study = std::make_shared<render::StudyInputs>(cine, loaded);
    const auto tMotion = Clock::now();
    bool cached = false;
    auto motion = std::make_shared<flow::MotionResult>(flow::cachedMotion(cine, flowParams, progress, &cached));
    const double motionSeconds = since(tMotion);
    study->setMotion(std::shared_ptr<const MotionField4D>(motion, &motion->field));
    std::size_t unsolved = 0;
    for (auto u : motion->unsolved) unsolved += u;
    json stats = motionStatistics(motion->field);
    stats["fromCache"] = cached;
    stats["backend"] = motion->backend;
    stats["unsolvedPercent"] = motion->unsolved.empty() ? 0.0 : 100.0 * double(unsolved) / double(g.voxelsPerPhase() * g.size[3]);
    stats["warnings"] = motion->warnings;
    summary["motion"] = stats;
    if (auto* c = ocl::Context::shared()) summary["openclDevice"] = c->info().name + " (" + c->info().type + ")";
    else summary["openclDevice"] = nullptr;

    const auto tLoops = Clock::now();
    json loops = json::array(), outputs = json::array({kSummaryFile});
    std::vector<std::string> used;
    for (std::size_t k = 0; k < designs.size(); ++k) {
      std::string file = "loop-" + safeFileName(designs[k].name);
      for (int n = 2; std::find(used.begin(), used.end(), file) != used.end(); ++n) file = "loop-" + safeFileName(designs[k].name) + "-" + std::to_string(n);
      used.push_back(file);
      file += ext;
      gui::LoopOptions o = base;
      o.tiles.front().design = designs[k];
      const gui::LoopResult r = gui::exportLoop(study, o, stage / file, progress);
      loops.push_back({{"file", file}, {"design", designs[k].name}, {"frames", r.frames}, {"fps", r.fps},
                       {"width", r.width}, {"height", r.height}, {"format", render::loopFormatName(r.format)}, {"seconds", r.seconds}});
      outputs.push_back(file);
    }
    summary["loops"] = loops;
    summary["seconds"] = {{"import", importSeconds}, {"motion", motionSeconds}, {"loops", since(tLoops)}, {"total", since(t0)}};
    summary["status"] = "done";
    summary["finished"] = utcNow();
    writeJson(stage / kSummaryFile, summary);
    writeJson(stage / kDoneMarker, {{"key", key}, {"inputs", inputs}, {"params", hex64(params.dump())},
                                    {"finished", summary["finished"]}, {"outputs", outputs}});
    replaceFolder(stage, out);
    endProgressLine();
    std::printf("%s: done in %.1f s (%s %s, motion %s, %zu loop%s)\n", out.filename().c_str(), since(t0), cine.studyLabel.c_str(),
                name.c_str(), cached ? "from the cache" : "computed", designs.size(), designs.size() == 1 ? "" : "s");
    return kProcessDone;
  } catch (const Cancelled&) {
    cleanStage();
    endProgressLine();
    std::cerr << "motiontf: cancelled; " << out.string() << " was left as it was\n";
    return kProcessCancelled;
  } catch (const dicom::ImportError& e) {
    return fail(kProcessBadInput, "failed: bad input", e.what());
  } catch (const phantom::SceneError& e) {
    return fail(kProcessBadInput, "failed: bad input", e.what());
  } catch (const std::invalid_argument& e) {
    return fail(kProcessBadInput, "failed: bad input", e.what());
  } catch (const std::exception& e) {
    return fail(kProcessInternal, "failed: internal", e.what());
  }
}

} // namespace motiontf::app
