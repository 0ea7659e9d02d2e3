// The evaluation report's pictures and heart-visibility tables, through the
// frame pipeline:
// - the attribute combinations of the paper's Figures 3, 8, 9, 10 and 11 as
//   image grids (a row at end-systole, a row at end-diastole) on every
//   contoured real series and on the distractors phantom;
// - heart visibility per design on every phantom scene, by label, phase by
//   phase over the whole cycle: the share of the composited opacity that
//   comes from myocardium, blood pool, static tissue and background;
// - heart visibility on the real series: the share from inside the expert
//   epicardium (the label volume of the outer contours) at every phase that
//   has outer contours.
// Motion comes from our flow (the motion cache). Markdown on stdout, CSV and
// PNG into --out.
//   evaluation_bench [--out DIR] [--data FINAL_DATA] [--size N] [--scene NAME ...] [--patient ID ...]
#include "FramePipeline.h"
#include "HeartModel.h"
#include "MotionCache.h"
#include "MotionEstimation.h"
#include "OpenCLContext.h"
#include "PhantomSimulator.h"
#include "Scene.h"
#include "SunnybrookContours.h"
#include "TfDesign.h"

#include "BenchImages.h"

#include <CLI/CLI.hpp>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>

using namespace motiontf;
using namespace motiontf::render;
namespace fs = std::filesystem;

namespace {

using bench::toImage;

void caption(cv::Mat& img, const std::string& text, int y) {
  cv::putText(img, text, {6, y}, cv::FONT_HERSHEY_SIMPLEX, 0.42, {0, 0, 0}, 3, cv::LINE_AA);
  cv::putText(img, text, {6, y}, cv::FONT_HERSHEY_SIMPLEX, 0.42, {255, 255, 255}, 1, cv::LINE_AA);
}

struct Figure {
  std::string name;
  std::vector<std::string> presets;
};

// The paper's figures by the attribute combinations they compare, and the
// evidence design beside the one it varies.
const std::vector<Figure> kFigures = {
    {"fig3", {"fig3a-intensity", "fig3b-intensity-gradient", "fig3c-motion"}},
    {"fig8", {"fig3a-intensity", "fig3c-motion", "fig8c-motion-times-intensity"}},
    {"fig9", {"fig9-colour-motion", "fig9-colour-motion-times-intensity", "fig9-colour-motion-times-lut"}},
    {"fig10", {"fig10-standard-dvr", "fig10-motion-red-green"}},
    {"fig11", {"fig3b-intensity-gradient", "fig11-motion-gradient"}},
    {"evidence", {"fig8c-motion-times-intensity", "evidence-times-intensity"}},  // ev, beside Figure 8's mu*I
};

struct Study {
  std::string name;
  std::shared_ptr<StudyInputs> inputs;
  std::size_t es = 0, ed = 0;
};

// One grid per figure: designs across, systole above diastole.
void writeGrids(const Study& s, int size, const fs::path& out) {
  FramePipeline pipeline(s.inputs);
  const Camera cam = orbitCamera(s.inputs->grid(), size, size, 30, 25);
  for (const auto& fig : kFigures) {
    std::vector<cv::Mat> rows;
    for (auto [label, phase] : {std::pair{"end-systole", s.es}, std::pair{"end-diastole", s.ed}}) {
      std::vector<cv::Mat> tiles;
      for (const auto& p : fig.presets) {
        const FrameBuffers fb = pipeline.raycast({tf::preset(p), cam, RenderSettings{}}, phase);
        cv::Mat img = toImage(fb.colour, fb.width, fb.height);
        caption(img, p, 16);
        caption(img, std::string(label) + " (phase " + std::to_string(phase) + ")", size - 8);
        tiles.push_back(img);
      }
      cv::Mat row;
      cv::hconcat(tiles, row);
      rows.push_back(row);
    }
    cv::Mat grid;
    cv::vconcat(rows, grid);
    const fs::path file = out / (fig.name + "-" + s.name + ".png");
    cv::imwrite(file.string(), grid);
  }
}

std::vector<std::string> allPresets() {
  std::vector<std::string> v;
  for (const auto& f : kFigures)
    for (const auto& p : f.presets)
      if (std::find(v.begin(), v.end(), p) == v.end()) v.push_back(p);
  return v;
}

// Shares of composited opacity per label at one phase and camera. A frame
// whose opacity adds up to less than a thousandth of its pixels shows
// nothing: its shares are NaN (told apart from a share of 0).
std::map<std::uint8_t, double> shares(FramePipeline& pipeline, StudyInputs& in, const tf::TfDesign& d, const Camera& cam, std::size_t phase,
                                      const std::vector<std::uint8_t>& labels) {
  std::map<std::uint8_t, double> r;
  for (std::uint8_t l : labels) {
    in.setHeartLabel(l);
    const FrameBuffers fb = pipeline.raycast({d, cam, RenderSettings{}}, phase);
    double total = 0, part = 0;
    for (std::size_t i = 0; i < fb.opacity.size(); ++i) total += fb.opacity[i], part += fb.labelOpacity[i];
    r[l] = total >= 1e-3 * double(fb.opacity.size()) ? part / total : std::nan("");
  }
  return r;
}

std::vector<std::string> patientsIn(const fs::path& finalData) {
  std::vector<std::string> v;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(finalData / "dicoms", ec))
    if (e.is_directory()) v.push_back(e.path().filename().string());
  std::sort(v.begin(), v.end());
  return v;
}

std::size_t mostCommon(const std::vector<std::size_t>& v) {
  std::map<std::size_t, int> n;
  for (auto x : v) ++n[x];
  std::size_t best = 0;
  int count = -1;
  for (auto [k, c] : n)
    if (c > count) best = k, count = c;
  return best;
}

} // namespace

int main(int argc, char** argv) {
  fs::path out = "docs/evaluation", data = fs::path(MOTIONTF_SHARED_DATA) / "sunnybrook_scd_sax" / "final_data";
  int size = 320;
  std::vector<std::string> scenes, patients;
  CLI::App cli{"The evaluation report's figure grids and heart-visibility tables (make evaluation)"};
  cli.add_option("--out", out, "where the images and CSVs go")->capture_default_str();
  cli.add_option("--data", data, "the Sunnybrook final_data folder")->capture_default_str();
  cli.add_option("--size", size, "image size in pixels")->check(CLI::Range(64, 4096))->capture_default_str();
  cli.add_option("--scene", scenes, "a phantom scene (default: all six); repeatable");
  cli.add_option("--patient", patients, "a patient folder name (default: every one under --data); repeatable");
  CLI11_PARSE(cli, argc, argv);
  if (scenes.empty()) scenes = {"clean", "noisy", "distractors", "strain-intensity", "through-plane", "hard"};
  if (patients.empty()) patients = patientsIn(data);
  fs::create_directories(out);
  const std::vector<std::string> presets = allPresets();

  // ---- Real series: grids at the contoured end-systole and end-diastole, and visibility inside the epicardium.
  std::ofstream realCsv(out / "real_visibility.csv");
  realCsv << "patient,design,phase,phase_kind,epicardium_share,epicardium_volume_share\n";
  std::printf("## Heart visibility on real series: share of composited opacity from inside the expert epicardium\n\n"
              "Pose 30/25, %d x %d. The label volume holds the contoured slices' outer contours at the phase they were drawn; "
              "heart on slices without an outer contour counts against the design. *Volume share*: the labelled voxels' share of the "
              "voxels with any intensity, what a design that weighs every voxel alike would score.\n\n",
              size, size);
  std::printf("| patient | phase | volume share | %s |\n|---|---|---|", [&] {
    std::string s;
    for (const auto& p : presets) s += (s.empty() ? "" : " | ") + p;
    return s;
  }().c_str());
  for (std::size_t k = 0; k < presets.size(); ++k) std::printf("---|");
  std::printf("\n");
  for (const auto& patient : patients) {
    auto cs = std::make_shared<bench::ContouredStudy>();
    try {
      *cs = bench::loadContouredStudy(data, patient);
    } catch (const std::exception& e) {
      std::printf("| %s | (not evaluated: %s) |\n", patient.c_str(), e.what());
      continue;
    }
    auto inputs = std::make_shared<StudyInputs>(cs->cine, cs);
    auto motion = std::make_shared<const flow::MotionResult>(flow::cachedMotion(cs->cine, flow::FlowParams{}));
    inputs->setMotion(std::shared_ptr<const MotionField4D>(motion, &motion->field));
    const std::size_t nt = cs->cine.geometry().size[3], n = cs->cine.geometry().voxelsPerPhase();
    std::vector<std::size_t> esList, edList;
    for (const auto& sl : cs->slices) esList.push_back(sl.esPhase), edList.push_back(sl.edPhase);
    Study st{patient, inputs, mostCommon(esList), mostCommon(edList)};
    // Phases with outer contours, and their label volumes.
    auto labels = std::make_shared<std::vector<std::vector<std::uint8_t>>>(nt);
    std::vector<std::size_t> contoured;
    for (std::size_t t = 0; t < nt; ++t) {
      (*labels)[t] = bench::epicardiumLabels(*cs, t);
      if (std::any_of((*labels)[t].begin(), (*labels)[t].end(), [](std::uint8_t v) { return v != 0; })) contoured.push_back(t);
    }
    inputs->setLabels([labels](std::size_t t) { return (*labels)[t].data(); }, 1);
    writeGrids(st, size, out);
    FramePipeline pipeline(inputs);
    const Camera cam = orbitCamera(inputs->grid(), size, size, 30, 25);
    for (std::size_t t : contoured) {
      const float* v = cs->cine.phase(t);
      std::size_t any = 0, inside = 0;
      for (std::size_t i = 0; i < n; ++i)
        if (v[i] > 0) ++any, inside += (*labels)[t][i] != 0;
      const double volumeShare = any ? double(inside) / double(any) : 0;
      const char* kind = t == st.es ? "end-systole" : t == st.ed ? "end-diastole" : "other";
      std::printf("| %s | %zu (%s) | %.3f |", patient.c_str(), t, kind, volumeShare);
      for (const auto& p : presets) {
        const double s = shares(pipeline, *inputs, tf::preset(p), cam, t, {1})[1];
        if (std::isnan(s)) std::printf(" blank |");
        else std::printf(" %.3f |", s);
        realCsv << patient << "," << p << "," << t << "," << kind << "," << s << "," << volumeShare << "\n";
      }
      std::printf("\n");
      std::fflush(stdout);
    }
  }

  // ---- Phantoms: visibility by label, phase by phase; grids on the distractors scene.
  std::ofstream csv(out / "phantom_visibility.csv");
  csv << "scene,design,phase,myocardium_share,blood_pool_share,static_tissue_share,background_share\n";
  std::printf("\n## Heart visibility on the phantoms, by label, over the whole cycle\n\n"
              "Share of composited opacity from myocardium, pose 30/25, %d x %d, every phase: the mean over the cycle, and the least and most "
              "with their phases (a design that pulses at end-diastole or end-systole shows as a wide range). Blood pool, static tissue and "
              "background: means over the cycle. *Blank*: phases whose frame shows nothing (opacity summing to under a thousandth of the "
              "pixels), left out of the shares. Per phase in `phantom_visibility.csv`, plotted in `phantom_visibility.png`.\n\n"
              "| scene | design | myocardium mean | least (phase) | most (phase) | blood pool | static tissue | background | blank phases |\n"
              "|---|---|---|---|---|---|---|---|---|\n",
              size, size);
  const int visSize = std::min(size, 256);
  for (const auto& scene : scenes) {
    auto ph = std::make_shared<const phantom::PhantomResult>(phantom::simulatePhantom(phantom::loadScene(scene)));
    auto inputs = std::make_shared<StudyInputs>(ph->image, ph);
    auto motion = std::make_shared<const flow::MotionResult>(flow::cachedMotion(ph->image, flow::FlowParams{}));
    inputs->setMotion(std::shared_ptr<const MotionField4D>(motion, &motion->field));
    inputs->setLabels([ph](std::size_t t) { return ph->labelsOf(t); }, phantom::Myocardium);
    const std::size_t nt = ph->image.geometry().size[3], n = ph->image.geometry().voxelsPerPhase();
    if (scene == "distractors") {
      // End-diastole: the phase of the largest blood pool; end-systole: the smallest.
      std::size_t es = 0, ed = 0, lo = SIZE_MAX, hi = 0;
      for (std::size_t t = 0; t < nt; ++t) {
        const auto* l = ph->labelsOf(t);
        const std::size_t pool = std::size_t(std::count(l, l + n, std::uint8_t(phantom::BloodPool)));
        if (pool < lo) lo = pool, es = t;
        if (pool > hi) hi = pool, ed = t;
      }
      writeGrids({"phantom-distractors", inputs, es, ed}, size, out);
    }
    FramePipeline pipeline(inputs);
    const Camera cam = orbitCamera(inputs->grid(), visSize, visSize, 30, 25);
    for (const auto& p : presets) {
      const tf::TfDesign d = tf::preset(p);
      double sum[4] = {}, least = 2, most = -1;
      std::size_t leastAt = 0, mostAt = 0, blank = 0;
      for (std::size_t t = 0; t < nt; ++t) {
        auto s = shares(pipeline, *inputs, d, cam, t, {phantom::Myocardium, phantom::BloodPool, phantom::StaticTissue});
        const double bg = std::max(0.0, 1 - s[phantom::Myocardium] - s[phantom::BloodPool] - s[phantom::StaticTissue]);
        csv << scene << "," << p << "," << t << "," << s[phantom::Myocardium] << "," << s[phantom::BloodPool] << "," << s[phantom::StaticTissue] << ","
            << (std::isnan(s[phantom::Myocardium]) ? std::nan("") : bg) << "\n";
        if (std::isnan(s[phantom::Myocardium])) {
          ++blank;
          continue;
        }
        sum[0] += s[phantom::Myocardium], sum[1] += s[phantom::BloodPool], sum[2] += s[phantom::StaticTissue], sum[3] += bg;
        if (s[phantom::Myocardium] < least) least = s[phantom::Myocardium], leastAt = t;
        if (s[phantom::Myocardium] > most) most = s[phantom::Myocardium], mostAt = t;
      }
      const double T = double(nt - blank);
      if (blank == nt) {
        std::printf("| %s | %s | - | - | - | - | - | - | %zu of %zu |\n", scene.c_str(), p.c_str(), blank, nt);
        continue;
      }
      std::printf("| %s | %s | **%.3f** | %.3f (%zu) | %.3f (%zu) | %.3f | %.3f | %.3f | %zu of %zu |\n", scene.c_str(), p.c_str(), sum[0] / T, least, leastAt, most,
                  mostAt, sum[1] / T, sum[2] / T, sum[3] / T, blank, nt);
      std::fflush(stdout);
    }
  }
  std::printf("\nCSV and images written to %s\n", out.string().c_str());
  return 0;
}
