#include "Commands.h"

#include "CineLoader.h"
#include "SeriesReport.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>

namespace motiontf::app {
namespace {

nlohmann::json describeCine(const Cine4D& c, double seconds) {
  const auto& g = c.geometry();
  float lo = 0, hi = 0;
  const size_t n = g.voxelsPerPhase() * g.size[3];
  if (n) {
    lo = hi = c.voxels()[0];
    for (size_t i = 0; i < n; ++i) {
      lo = std::min(lo, c.voxels()[i]);
      hi = std::max(hi, c.voxels()[i]);
    }
  }
  nlohmann::json j;
  j["studyLabel"] = c.studyLabel;
  j["size"] = {{"columns", g.size[0]}, {"rows", g.size[1]}, {"slicePositions", g.size[2]}, {"phases", g.size[3]}};
  j["spacingMm"] = g.spacingMm;
  j["originMm"] = g.originMm;
  j["direction"] = g.direction;
  j["triggerTimesMs"] = c.triggerTimesMs;
  j["triggerTimesFromHeader"] = c.triggerTimesFromHeader;
  j["rrIntervalMs"] = c.rrIntervalMs;
  j["heartRateBpm"] = c.rrIntervalMs > 0 ? nlohmann::json(60000.0 / c.rrIntervalMs) : nlohmann::json(nullptr);
  j["intensityRange"] = {lo, hi};
  j["warnings"] = c.warnings;
  j["loadSeconds"] = seconds;
  return j;
}

} // namespace

int runInfo(const InfoArgs& args) {
  try {
    dicom::ScanResult scan = dicom::scanPath(args.path);
    nlohmann::json out;
    if (args.json) out = dicom::scanToJson(scan);
    else std::cout << dicom::scanToText(scan);
    if (args.load) {
      const dicom::SeriesScan* s = args.series.empty() ? scan.bestCine() : scan.find(args.series);
      if (!s) {
        std::string why = args.series.empty() ? dicom::explainNoCine(scan)
                                              : args.path.string() + " has no series with UID or number " + args.series + ", nor a stack of series so numbered.";
        throw dicom::ImportError(dicom::IdentityWithholder(scan)(why));
      }
      // What names files is withheld where it repeats the patient's identity.
      const dicom::IdentityWithholder withheld(scan);
      auto t0 = std::chrono::steady_clock::now();
      Cine4D cine;
      try {
        cine = dicom::loadCine(*s);
      } catch (const dicom::ImportError& e) {
        throw dicom::ImportError(withheld(e.what()));
      }
      for (auto& w : cine.warnings) w = withheld(w);
      double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      nlohmann::json d = describeCine(cine, secs);
      if (args.json) {
        out["loaded"] = d;
      } else {
        const auto& g = cine.geometry();
        std::printf("\nLoaded %s: %zu x %zu x %zu voxels x %zu phases, spacing %.3f x %.3f x %.3f mm, in %.2f s.\n",
                    cine.studyLabel.c_str(), g.size[0], g.size[1], g.size[2], g.size[3], g.spacingMm[0], g.spacingMm[1],
                    g.spacingMm[2], secs);
        std::printf("  origin (LPS) %.2f, %.2f, %.2f mm; intensity %g .. %g\n", g.originMm[0], g.originMm[1], g.originMm[2],
                    double(d["intensityRange"][0]), double(d["intensityRange"][1]));
        if (cine.rrIntervalMs > 0)
          std::printf("  trigger times %.1f .. %.1f ms, R-R interval about %.0f ms (%.0f bpm)\n", cine.triggerTimesMs.front(),
                      cine.triggerTimesMs.back(), cine.rrIntervalMs, 60000.0 / cine.rrIntervalMs);
        for (const auto& w : cine.warnings) std::printf("  note: %s\n", w.c_str());
      }
    }
    if (args.json) std::cout << out.dump(2) << "\n";
    return 0;
  } catch (const dicom::ImportError& e) {
    std::cerr << "motiontf: " << e.what() << "\n";
    return 2;
  }
}

} // namespace motiontf::app
