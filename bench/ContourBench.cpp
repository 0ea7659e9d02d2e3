// Motion on real hearts: the Sunnybrook expert endocardial contours carried
// through the chain of per-phase fields (end-diastole to end-systole, and
// end-systole round to end-diastole) against the expert contour of the target
// phase; the mass concentration of I, gI, mu (and ev) inside the epicardium; and
// the closure of the chain once round the cycle. Ours beside no motion,
// OpenCV Farneback and DIS per slice and ITK diffeomorphic demons, in one run.
// With --degrade, the same again on each series as a lesser scan would have
// given it (coarser pixels, half the phases, more noise, slices out of line:
// SunnybrookContours.h),
// to see whether the ranking holds beyond the two shared series.
//   contour_bench [--data FINAL_DATA] [--patient ID ...] [--no-demons] [--csv FILE]
//                 [--ours "NAME:levels=2,window=13x13x1,smoothness=0,sweeps=6,iterations=1,evidence=0"]
//                 [--degrade "inplane=2" --degrade "phases=2" --degrade "noise=2" --degrade "inplane=2,noise=2"]
#include "Attributes.h"
#include "FlowPeers.h"
#include "MotionEstimation.h"
#include "MotionEvidence.h"
#include "FlowSettings.h"
#include "SunnybrookContours.h"

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <vector>

using namespace motiontf;
using Clock = std::chrono::steady_clock;

namespace {

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return NAN;
  const size_t k = size_t(p * double(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + long(k), v.end());
  return v[k];
}

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? NAN : s / double(v.size());
}

struct Estimate {
  MotionField4D field;  // LPS, with evidence when the method gives it
  double msPerPair = 0;
};

struct Method {
  std::string name, settings;
  std::function<Estimate(const Cine4D&)> run;
};

// A peer's per-pair field (image axes, mm) as a study field in LPS.
Estimate perPair(const Cine4D& cine, const std::function<std::vector<float>(const flow::Volume&, const flow::Volume&)>& fn) {
  const auto& g = cine.geometry();
  const auto scale = flow::robustScale(cine);
  Estimate e;
  e.field = MotionField4D(g);
  double ms = 0;
  for (std::size_t t = 0; t < g.size[3]; ++t) {
    const auto a = flow::phaseVolume(cine, t, scale), b = flow::phaseVolume(cine, (t + 1) % g.size[3], scale);
    const auto t0 = Clock::now();
    const auto f = fn(a, b);
    ms += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    e.field.setPhaseFromImageAxes(t, f);
  }
  e.msPerPair = ms / double(g.size[3]);
  return e;
}

// "inplane=2,phases=2,noise=2,shift=2": bin 2 x 2 pixels, every other
// phase, added Rician noise of twice the series' own noise scale, each
// slice moved by up to 2 pixels per axis.
struct Condition {
  std::string name;
  bench::Degradation degradation;  // its noiseSigma set per series, from noiseTimesSigma
  double noiseTimesSigma = 0;
};

Condition parseCondition(const std::string& spec) {
  Condition c;
  c.name = spec;
  std::stringstream in(spec);
  std::string item;
  while (std::getline(in, item, ',')) {
    const auto eq = item.find('=');
    const std::string key = item.substr(0, eq), value = eq == std::string::npos ? "" : item.substr(eq + 1);
    try {
      if (key == "inplane") c.degradation.binInPlane = std::size_t(std::stoul(value));
      else if (key == "phases" && value == "2") c.degradation.dropPhases = true;
      else if (key == "noise") c.noiseTimesSigma = std::stod(value);
      else if (key == "shift") c.degradation.sliceShift = std::stoi(value);
      else throw std::invalid_argument(key);
    } catch (const std::exception&) {
      throw std::runtime_error("--degrade \"" + spec + "\": expected inplane=K, phases=2, noise=X or shift=N, comma separated.");
    }
  }
  const auto& d = c.degradation;
  if (d.binInPlane < 1 || !std::isfinite(c.noiseTimesSigma) || c.noiseTimesSigma < 0 || d.sliceShift < 0 || d.sliceShift > 16) throw std::runtime_error("--degrade \"" + spec + "\": binning must be at least 1, noise not negative, shift 0 to 16 pixels.");
  return c;
}

} // namespace

int main(int argc, char** argv) {
  std::string data = MOTIONTF_SHARED_DATA "/sunnybrook_scd_sax/final_data";
  std::vector<std::string> patients, ours;
  std::string csvPath = "contour_propagation.csv";
  CLI::App cli{"Expert contours carried through the chain of fields on real series, beside OpenCV and ITK demons"};
  bool noDemons = false;
  cli.add_option("--data", data, "the Sunnybrook final_data folder")->capture_default_str();
  cli.add_option("--patient", patients, "a patient folder name (default: SCD0000101, SCD0000301); repeatable");
  cli.add_option("--ours", ours, "another row of ours, NAME:key=value,... (bench/FlowSettings.h); repeatable");
  cli.add_flag("--no-demons", noDemons, "leave ITK demons out (about 10 s per phase pair)");
  cli.add_option("--csv", csvPath, "where the CSV goes")->capture_default_str();
  std::vector<std::string> degrade;
  cli.add_option("--degrade", degrade,
                 "also run every method on each series made lesser: inplane=K (K x K pixels binned), phases=2 (every other phase left out, "
                 "the contoured ones kept), noise=X (Rician noise of X times the series' own scale added), shift=N (each slice moved by up to N "
                 "pixels per axis, as slices held in different breaths); comma separated, repeatable");
  CLI11_PARSE(cli, argc, argv);
  std::vector<Condition> conditions(1);
  conditions[0].name = "as acquired";
  try {
    for (const auto& d : degrade) conditions.push_back(parseCondition(d));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  }
  if (patients.empty()) patients = {"SCD0000101", "SCD0000301"};

  std::vector<Method> methods;
  methods.push_back({"no motion", "-", [](const Cine4D& c) { Estimate e; e.field = MotionField4D(c.geometry()); return e; }});
  bool inPlaneOnly = false;
  auto addOurs = [&](const std::string& name, const flow::FlowParams& p) {
    const bool planar = inPlaneOnly;
    methods.push_back({name, bench::describeFlowSettings(p) + (planar ? " (through-plane component dropped)" : ""), [p, planar](const Cine4D& c) {
                         auto r = flow::estimateMotion(c, p, Progress::none(), flow::Backend::OpenCL);
                         if (planar) {
                           const auto& D = c.geometry().direction;
                           for (std::size_t i = 0; i < r.field.data.size(); i += 3) {
                             float* u = &r.field.data[i];
                             const double along = D[2] * u[0] + D[5] * u[1] + D[8] * u[2];  // the slice normal is the third column
                             for (int k = 0; k < 3; ++k) u[k] -= float(along * D[size_t(k) * 3 + 2]);
                           }
                         }
                         return Estimate{r.field, r.secondsPerPair * 1000};
                       }});
  };
  addOurs("motiontf **default**", flow::FlowParams{});
  addOurs("motiontf previous default", flow::FlowParams::previousDefault());
  for (const auto& spec : ours) {
    std::string name;
    const auto p = bench::parseFlowSettings(spec, name, &inPlaneOnly);
    addOurs(name, p);
  }
  methods.push_back({"OpenCV Farneback per slice", "pyr 0.5 x3, win 15, 3 it, poly 5/1.2",
                     [](const Cine4D& c) { return perPair(c, bench::opencvFarnebackPerSlice); }});
  methods.push_back({"OpenCV DIS per slice", "PRESET_MEDIUM", [](const Cine4D& c) { return perPair(c, bench::opencvDisPerSlice); }});
  if (!noDemons)
    methods.push_back({"ITK diffeomorphic demons", "single level, sigma 2 voxels, 30 iterations", [](const Cine4D& c) {
                         return perPair(c, [](const flow::Volume& a, const flow::Volume& b) { return bench::itkDiffeomorphicDemons(a, b, 30, 2.0); });
                       }});

  std::ofstream csv(csvPath);
  csv << "patient,condition,method,settings,ms_per_pair,systole_mean_mm,systole_hausdorff_mm,systole_dice,diastole_mean_mm,diastole_hausdorff_mm,diastole_dice,"
         "mean_mm,base_mean_mm,mid_mean_mm,apex_mean_mm,mu_concentration,closure_myo_median_mm,closure_myo_p95_mm,closure_tissue_median_mm,closure_tissue_p95_mm\n";
  std::printf("OpenCL: %s\n", flow::backendDescription().c_str());
  std::map<std::string, std::map<std::string, std::vector<double>>> meanOverPatients;  // [condition][method]
  for (const auto& patient : patients) {
    bench::ContouredStudy acquired;
    try {
      acquired = bench::loadContouredStudy(data, patient);
    } catch (const std::exception& e) {
      std::printf("\n(%s skipped: %s)\n", patient.c_str(), e.what());
      continue;
    }
    const double acquiredSigma = flow::estimateNoise(acquired.cine).sigma;
    for (const auto& condition : conditions) {
      bench::ContouredStudy degraded;
      if (condition.name != "as acquired") {
        bench::Degradation d = condition.degradation;
        d.noiseSigma = condition.noiseTimesSigma * acquiredSigma;
        try {
          degraded = bench::degradeStudy(acquired, d);
        } catch (const std::exception& e) {
          std::printf("\n(%s, %s skipped: %s)\n", patient.c_str(), condition.name.c_str(), e.what());
          continue;
        }
      }
      const bench::ContouredStudy& study = condition.name == "as acquired" ? acquired : degraded;
      const auto& g = study.cine.geometry();
      std::printf("\n## %s, %s: %zu x %zu x %zu x %zu, %.3f x %.3f x %.2f mm, %zu contoured slices\n\n", patient.c_str(), condition.name.c_str(), g.size[0],
                  g.size[1], g.size[2], g.size[3], g.spacingMm[0], g.spacingMm[1], g.spacingMm[2], study.slices.size());
      for (const auto& s : study.slices)
        std::printf("- slice %zu (%s): ED phase %zu, ES phase %zu, outer %s\n", s.slice, s.region.c_str(), s.edPhase, s.esPhase,
                    s.outer.empty() ? "none" : ("at phase " + std::to_string(s.outerPhase)).c_str());
      // Tissue voxels for closure: above the study's noise floor at the first outer-contour phase.
      const std::size_t closurePhase = [&] {
        for (const auto& s : study.slices)
          if (!s.outer.empty()) return s.outerPhase;
        return std::size_t(0);
      }();
      const auto noise = flow::estimateNoise(study.cine);
      const double floor = flow::noiseFloor(noise);
      std::vector<std::size_t> tissue;
      {
        const float* v = study.cine.phase(closurePhase);
        for (std::size_t i = 0; i < g.voxelsPerPhase(); i += 3)
          if (v[i] > floor) tissue.push_back(i);
      }
      const auto myo = bench::myocardiumVoxels(study);
      const auto scale = flow::robustScale(study.cine);
      const double sn = noise.sigma / (scale.high - scale.low);
      std::printf("\nnoise sigma %.2f raw = %.4f of the normalised range (gradient noise variance per in-plane axis %.2e /mm^2); noise floor %.1f; %zu tissue voxels sampled for closure, %zu myocardium voxels\n",
                  noise.sigma, sn, sn * sn / (2 * g.spacingMm[0] * g.spacingMm[0]), floor, tissue.size(), myo.size());

      // I and gI concentrations do not depend on the motion.
      Attributes still(study.cine, nullptr);
      auto concentration = [&](Attributes& a, Attribute which) {
        std::vector<double> c;
        for (const auto& s : study.slices)
          if (!s.outer.empty()) c.push_back(bench::massConcentration(*a.get(which, s.outerPhase), g, s.slice, s.outer));
        return mean(c);
      };
      const double cI = concentration(still, Attribute::I), cGI = concentration(still, Attribute::gI);

      std::printf("\n| method | ms/pair | systole mean / HD / Dice | diastole mean / HD / Dice | **mean** | base | mid | apex | mu concentration | closure myo median / p95 | closure tissue median / p95 |\n");
      std::printf("|---|---|---|---|---|---|---|---|---|---|---|\n");
      std::vector<std::pair<std::string, double>> evConcentrations;  // of the methods whose fields carry an evidence
      for (const auto& m : methods) {
        Estimate est = m.run(study.cine);
        const auto fields = bench::imageAxisFields(est.field);
        std::vector<double> sysM, sysH, sysD, diaM, diaH, diaD;
        std::map<std::string, std::vector<double>> byRegion;
        for (const auto& s : study.slices) {
          const auto es = bench::compareContours(bench::propagate(bench::onSlice(s.edInner, s.slice), s.edPhase, s.esPhase, fields, g), s.esInner, g);
          const auto ed = bench::compareContours(bench::propagate(bench::onSlice(s.esInner, s.slice), s.esPhase, s.edPhase, fields, g), s.edInner, g);
          sysM.push_back(es.meanMm), sysH.push_back(es.hausdorffMm), sysD.push_back(es.dice);
          diaM.push_back(ed.meanMm), diaH.push_back(ed.hausdorffMm), diaD.push_back(ed.dice);
          byRegion[s.region].push_back(es.meanMm), byRegion[s.region].push_back(ed.meanMm);
        }
        const double all = (mean(sysM) + mean(diaM)) / 2;
        meanOverPatients[condition.name][m.name].push_back(all);
        const MotionField4D* fieldPtr = &est.field;
        Attributes attrs(study.cine, [fieldPtr]() -> const MotionField4D& { return *fieldPtr; });
        const double cMu = m.name == "no motion" ? NAN : concentration(attrs, Attribute::mu);
        if (!est.field.evidence.empty()) evConcentrations.emplace_back(m.name, concentration(attrs, Attribute::ev));
        const auto cm = bench::cycleClosureMm(myo, closurePhase, fields, g);
        const auto ct = bench::cycleClosureMm(tissue, closurePhase, fields, g);
        std::printf("| %s | %.0f | %.2f / %.2f / %.3f | %.2f / %.2f / %.3f | **%.2f** | %.2f | %.2f | %.2f | %.2f | %.2f / %.2f | %.2f / %.2f |\n", m.name.c_str(),
                    est.msPerPair, mean(sysM), mean(sysH), mean(sysD), mean(diaM), mean(diaH), mean(diaD), all, mean(byRegion["base"]),
                    mean(byRegion["mid"]), mean(byRegion["apex"]), cMu, percentile(cm, 0.5), percentile(cm, 0.95), percentile(ct, 0.5),
                    percentile(ct, 0.95));
        std::fflush(stdout);
        csv << patient << ",\"" << condition.name << "\",\"" << m.name << "\",\"" << m.settings << "\"," << est.msPerPair << "," << mean(sysM) << "," << mean(sysH) << "," << mean(sysD)
            << "," << mean(diaM) << "," << mean(diaH) << "," << mean(diaD) << "," << all << "," << mean(byRegion["base"]) << "," << mean(byRegion["mid"])
            << "," << mean(byRegion["apex"]) << "," << cMu << "," << percentile(cm, 0.5) << "," << percentile(cm, 0.95) << "," << percentile(ct, 0.5)
            << "," << percentile(ct, 0.95) << "\n";
      }
      std::string ev;
      for (const auto& [name, c] : evConcentrations) {
        char b[160];
        std::snprintf(b, sizeof b, "%s%s %.2f", ev.empty() ? "" : ", ", name.c_str(), c);
        ev += b;
      }
      std::printf("\nMass concentration inside the epicardium (1 = uniform): I %.2f, gI %.2f (mu per method above); ev (the evidence alone): %s\n", cI, cGI,
                  ev.empty() ? "none" : ev.c_str());
      const std::string at = patient + ",\"" + condition.name + "\",";
      csv << at << "\"I\",\"-\",,,,,,,,,,,," << cI << ",,,,\n" << at << "\"gI\",\"-\",,,,,,,,,,,," << cGI << ",,,,\n";
      for (const auto& [name, c] : evConcentrations) csv << at << "\"ev (" << name << ")\",\"-\",,,,,,,,,,,," << c << ",,,,\n";
    }
  }
  std::printf("\n## Mean contour distance over the patients (mm)\n\n| method |");
  for (const auto& c : conditions) std::printf(" %s |", c.name.c_str());
  std::printf("\n|---|");
  for (std::size_t i = 0; i < conditions.size(); ++i) std::printf("---|");
  std::printf("\n");
  for (const auto& m : methods) {
    std::printf("| %s |", m.name.c_str());
    for (const auto& c : conditions) {
      auto& v = meanOverPatients[c.name][m.name];
      if (v.empty()) std::printf(" |");
      else std::printf(" %.3f |", mean(v));
    }
    std::printf("\n");
  }
  std::printf("\nSettings:\n");
  for (const auto& m : methods) std::printf("- %s: %s\n", m.name.c_str(), m.settings.c_str());
  std::printf("\nCSV written to %s\n", csvPath.c_str());
  return 0;
}
