// motiontf: the command-line entry points and the standalone window around
// the embeddable viewer (`motiontf`, `motiontf DIR`, `motiontf --demo`).
#include "Allocator.h"
#include "CommandSupport.h"
#include "Commands.h"

#include <CLI/CLI.hpp>

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <limits>

namespace {

// A whole number from `lo` to `hi` written as such ("1e3", "5x" and "-1"
// where `lo` is 0 are refused with `what`, not read as something else).
CLI::Validator wholeNumber(long long lo, long long hi, const std::string& what, const std::string& name) {
  return CLI::Validator(
      [lo, hi, what](std::string& text) {
        long long v = 0;
        const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
        return ec != std::errc() || end != text.data() + text.size() || v < lo || v > hi ? "'" + text + "': " + what : std::string();
      },
      name);
}

// --size W H: two whole numbers of pixels, each 1 to 16384; anything else
// ("abc", "1e3", "5x", a number past int) is refused by the parser in one line.
void addSizeOption(CLI::App* cmd, int& width, int& height, const std::string& help) {
  cmd->add_option_function<std::vector<int>>(
         "--size", [&width, &height](const std::vector<int>& v) { width = v[0], height = v[1]; }, help)
      ->expected(2)
      ->check(wholeNumber(1, 16384, "give the width and height as two whole numbers of pixels, each 1 to 16384", "W H"));
}

// An angle in degrees: a finite number ("nan" or "inf" would reach the
// camera as a matrix that cannot be inverted).
CLI::Validator degrees() {
  return CLI::Validator(
      [](std::string& text) {
        char* end = nullptr;
        const double v = std::strtod(text.c_str(), &end);
        return end != text.c_str() && *end == 0 && std::isfinite(v) ? std::string() : "'" + text + "': give the angle as a number of degrees";
      },
      "DEGREES");
}

} // namespace

int main(int argc, char** argv) {
  motiontf::tuneAllocatorForLargeBlocks();
  CLI::App app{"motiontf: motion-moderated volume rendering of 4D cardiac MRI"};
  app.set_version_flag("--version", "motiontf " MOTIONTF_VERSION);
  app.require_subcommand(0, 1);
  motiontf::app::WindowArgs window;
  app.add_option("study", window.study, "open this study folder or phantom scene in the window");
  app.add_flag("--demo", window.demo, "open the built-in phantom with a 2 x 2 comparison of I, gI, mu, mu*I, playing "
                                      "(without a display: render that comparison to an image)");
  app.add_option("--demo-image", window.demoImage, "without a display: where --demo writes its image (default motiontf-demo.png)");
  app.add_option("--quit-after-ms", window.quitAfterMs, "close the window after this many milliseconds (scripted runs)");
  app.add_option("--screenshot", window.screenshot, "with --quit-after-ms: save the window to this PNG first (with each "
                                                    "viewport's own frame and their places beside it)");
  app.add_option("--save-session", window.saveSession, "with --quit-after-ms: save the session to this file first, as File > Save session does");
    app.add_flag("--quit-when-ready", window.quitWhenReady, "with --quit-after-ms as the deadline: close once the study, its "
                                                          "motion and every viewport's frame are shown (exit 3 if not by then)");

  motiontf::app::InfoArgs info;
  auto* infoCmd = app.add_subcommand("info", "List the DICOM series under a folder (or one file) with their cine geometry");
  bool device = false;
  infoCmd->add_option("path", info.path, "study folder or DICOM file")->check(CLI::ExistingPath);
  infoCmd->add_flag("--device", device, "print the OpenCL device that computes motion (or why the CPU reference is used)");
  infoCmd->add_flag("--json", info.json, "print JSON instead of a table");
  infoCmd->add_flag("--load", info.load, "also load the selected cine stack and describe the 4D image");
  infoCmd->add_option("--series", info.series, "series UID or number to load, or a stack of single-slice series by its range (100-111) (default: the best cine stack)");

  motiontf::app::PhantomArgs phantom;
  auto* phantomCmd = app.add_subcommand("phantom", "Simulate a beating-heart phantom with known motion and write it as a DICOM cine plus truth (.mha)");
  phantomCmd->add_option("scene", phantom.scene, "scene JSON file, or a built-in scene: clean, noisy, strain-intensity, distractors, through-plane, hard")->required();
  phantomCmd->add_option("--out", phantom.out, "output folder (must not exist or be empty)")->required();

  motiontf::app::FlowArgs flow;
  auto* flowCmd = app.add_subcommand("flow", "Compute 3D motion between consecutive phases and write it as MetaImage (.mha) files");
  flowCmd->add_option("input", flow.input, "study folder, scene file or built-in scene name")->required();
  flowCmd->add_option("--out", flow.out, "output folder (must not exist or be empty)")->required();
  flowCmd->add_option("--levels", flow.levels, "pyramid levels")->capture_default_str();
  flowCmd->add_option("--iterations", flow.iterations, "iterations per level")->capture_default_str();
  flowCmd->add_option("--through-plane-iterations", flow.throughPlaneIterations,
                      "at most this many at a level that solves the through-plane component on a thick-slice grid (0: --iterations)")
      ->capture_default_str();
  flowCmd->add_option("--window", flow.window, "window in voxels per axis (x y z, odd; 0 in-plane: --window-mm in the study's pixels)")->capture_default_str();
  auto* windowMm = flowCmd->add_option("--window-mm", flow.windowMm, "in-plane window width in mm, where --window gives 0")->capture_default_str();
  flowCmd->add_option("--smoothness", flow.smoothness, "weight of the combined local-global smoothness term (0: plain Lucas-Kanade)")->capture_default_str();
  flowCmd->add_option("--sweeps", flow.sweeps, "smoothness sweeps per pyramid level")->capture_default_str();
  flowCmd->add_flag("--finest-solves-z", flow.finestSolvesZ,
                    "the finest level of a thick-slice grid solves the through-plane component too (by default it keeps the coarse level's, "
                    "found with windows of three slices: docs/BENCHMARKS.md)");
  flowCmd->add_flag("--reference", flow.reference, "use the double-precision CPU reference (implies --no-cache)");
  flowCmd->add_flag("--no-cache", flow.noCache, "neither read nor write the motion cache");

  motiontf::app::RenderArgs render;
  auto* renderCmd = app.add_subcommand("render", "Ray-cast one phase with a transfer-function design and write it as PNG");
  renderCmd->add_option("input", render.input, "study folder, scene file or built-in scene name")->required();
  renderCmd->add_option("--out", render.out, "the PNG to write (one phase)");
  renderCmd->add_option("--cine", render.cineOut, "instead: a folder to write the whole cycle into, composed through the chain of flow");
  renderCmd->add_option("--history", render.history, "chain of flow: frames in the queue (1-16)")->capture_default_str();
  renderCmd->add_flag("--no-chain", render.noChain, "write the raw colour buffers, not the composed frames");
  renderCmd->add_option("--design", render.design, "a preset name (see resources/presets) or a design .json")->capture_default_str();
  renderCmd->add_option("--phase", render.phase, "cardiac phase (0-based)")
      ->capture_default_str()
      ->check(wholeNumber(0, std::numeric_limits<long long>::max(), "give the phase as a whole number, 0 for the first", "PHASE"));
  addSizeOption(renderCmd, render.width, render.height, "width and height in pixels (default 512 512)");
  renderCmd->add_option("--azimuth", render.azimuth, "camera azimuth in degrees")->capture_default_str()->check(degrees());
  renderCmd->add_option("--elevation", render.elevation, "camera elevation in degrees")->capture_default_str()->check(degrees());
  renderCmd->add_option("--step", render.step, "ray step as a fraction of the smallest voxel spacing")->capture_default_str();
  renderCmd->add_flag("--parallel", render.parallel, "parallel instead of perspective projection");
  renderCmd->add_flag("--pre", render.pre, "pre-classification (the default is post-classification)");
  renderCmd->add_flag("--shading", render.shading, "gradient-based Phong shading on I");
  renderCmd->add_flag("--reference", render.reference, "use the double-precision CPU reference caster");
  renderCmd->add_option("--motion-out", render.motionOut, "also write the motion buffer (pixels per frame) as .mha");

  motiontf::app::ExportArgs exportArgs;
  auto* exportCmd = app.add_subcommand("export", "Export an annotated cine loop of 1, 2 or 4 designs: MP4, WebM, animated PNG, PNG frames or DICOM");
  exportCmd->add_option("input", exportArgs.input, "study folder, scene file or built-in scene name")->required();
  exportCmd->add_option("--design", exportArgs.designs, "a preset name or a design .json; give it 2 or 4 times for a side-by-side loop")->required();
  exportCmd->add_option("--out", exportArgs.out, "*.mp4 (H.264), *.webm (VP9), *.apng (a browser loop), *.dcm (DICOM secondary capture) or a folder (PNG frames)")->required();
  addSizeOption(exportCmd, exportArgs.width, exportArgs.height, "width and height of the loop in pixels (default 1280 720)");
  exportCmd->add_option("--beats", exportArgs.beats, "cardiac cycles in the loop")->capture_default_str();
  auto* fpsOpt = exportCmd->add_option("--fps", exportArgs.fps, "frames per second (fractions allowed; default: real time)");
  exportCmd->add_option("--slowdown", exportArgs.slowdown, "real time slowed down by this factor")->excludes(fpsOpt);
  exportCmd->add_option("--history", exportArgs.history, "chain of flow: frames composed (1-16)")->capture_default_str();
  exportCmd->add_flag("--no-chain", exportArgs.noChain, "raw frames, not composed through the chain of flow");
  exportCmd->add_option("--azimuth", exportArgs.azimuth, "camera azimuth in degrees")->capture_default_str()->check(degrees());
  exportCmd->add_option("--elevation", exportArgs.elevation, "camera elevation in degrees")->capture_default_str()->check(degrees());
  exportCmd->add_option("--note", exportArgs.note, "a free-text note burned into every frame");
  exportCmd->add_option("--hide", exportArgs.hide, "annotations to leave out: phase, design, colourbar, scalebar, label, mark, all")->delimiter(',');

  motiontf::app::ProcessArgs process;
  auto* processCmd = app.add_subcommand("process", "One study of a cohort, idempotently: motion (or the cached motion), one annotated loop per design "
                                                   "and summary.json into --out. Exit 0 done (or already up to date), 2 bad input, 3 internal failure, "
                                                   "130 cancelled");
  processCmd->add_option("input", process.input, "study folder, scene file or built-in scene name")->required();
  processCmd->add_option("--design", process.designs, "a preset name or a design .json; one loop per design")->required();
  processCmd->add_option("--out", process.out, "the study's output folder (replaced as a whole when inputs or parameters changed)")->required();
  processCmd->add_option("--name", process.name, "how summary.json names the input (default: its folder name; withheld if it repeats the patient's identity)");
  processCmd->add_option("--format", process.format, "mp4, webm, apng, dcm (DICOM secondary capture) or png (a folder of frames)")->capture_default_str();
  addSizeOption(processCmd, process.width, process.height, "width and height of the loops in pixels (default 512 512)");
  processCmd->add_option("--beats", process.beats, "cardiac cycles per loop")->capture_default_str();
  processCmd->add_option("--history", process.history, "chain of flow: frames composed (1-16)")->capture_default_str();
  processCmd->add_flag("--no-chain", process.noChain, "raw frames, not composed through the chain of flow");
  processCmd->add_option("--azimuth", process.azimuth, "camera azimuth in degrees")->capture_default_str()->check(degrees());
  processCmd->add_option("--elevation", process.elevation, "camera elevation in degrees")->capture_default_str()->check(degrees());

  motiontf::app::BatchArgs batch;
  auto* batchCmd = app.add_subcommand("batch", "Every cine study below some folders through `process`, N at a time, into OUT/<study label>, "
                                               "with OUT/summary.csv at the end. Exit 0 all done, 1 some failed, 130 cancelled");
  batchCmd->add_option("folders", batch.roots, "folders to search for studies (a study: the topmost folder holding DICOM files)")->required()->check(CLI::ExistingDirectory);
  batchCmd->add_option("--design", batch.designs, "a preset name or a design .json; one loop per design");
  batchCmd->add_option("--out", batch.out, "the cohort's output folder");
  batchCmd->add_option("--jobs", batch.jobs, "studies at a time")->capture_default_str();
  batchCmd->add_option("--format", batch.format, "as for process")->capture_default_str();
  addSizeOption(batchCmd, batch.width, batch.height, "width and height of the loops in pixels (default 512 512)");
  batchCmd->add_option("--beats", batch.beats, "cardiac cycles per loop")->capture_default_str();
  batchCmd->add_flag("--no-chain", batch.noChain, "raw frames, not composed through the chain of flow");
  batchCmd->add_flag("--list", batch.list, "print the studies found, with their labels, as JSON, and stop (for workflow engines)");

  motiontf::app::SummariseArgs summarise;
  auto* summariseCmd = app.add_subcommand("summarise", "Write OUT/summary.csv from the summary.json of every study folder in OUT");
  summariseCmd->add_option("out", summarise.out, "a cohort's output folder")->required();

  motiontf::app::PacsArgs pacs;
  auto* pacsCmd = app.add_subcommand("pacs", "Talk to a PACS node: echo, find, get (retrieve into a study store) or store");
  pacsCmd->add_option("action", pacs.action, "echo, find, get or store")->required()->check(CLI::IsMember({"echo", "find", "get", "store"}));
  std::vector<std::string> pacsOperands;
  pacsCmd->add_option("operands", pacsOperands, "get: the Study or Series Instance UID; store: DICOM files or folders");
  pacsCmd->add_option("--node", pacs.node, "a node named in the PACS node list (~/.config/motiontf/pacs-nodes.json)");
  pacsCmd->add_option("--host", pacs.host, "the node's host name or address");
  pacsCmd->add_option("--port", pacs.port, "the node's DICOM port")->check(CLI::Range(1, 65535));
  pacsCmd->add_option("--called-aet", pacs.calledAet, "the node's AE title");
  pacsCmd->add_option("--aet", pacs.aet, "our AE title (default MOTIONTF)");
  pacsCmd->add_option("--timeout", pacs.timeoutSeconds, "seconds to wait for the node at each step (default 30)")->check(CLI::Range(1, 3600));
  pacsCmd->add_option("--date-from", pacs.dateFrom, "find: studies on or after this date (YYYYMMDD)");
  pacsCmd->add_option("--date-to", pacs.dateTo, "find: studies on or before this date (YYYYMMDD)");
  pacsCmd->add_option("--modality", pacs.modality, "find: e.g. MR");
  pacsCmd->add_option("--description", pacs.description, "find: text the study description contains");
  pacsCmd->add_flag("--json", pacs.json, "find: print JSON instead of a table");
  pacsCmd->add_option("--out", pacs.out, "get: the study store (the study lands in a folder named by its pseudonymous label)");
  pacsCmd->add_flag("--move", pacs.move, "get: by C-MOVE to our own storage SCP (for nodes that only move; the node must know our AE title and port)");
  pacsCmd->add_option("--local-port", pacs.localPort, "get --move: the port our storage SCP listens on")->check(CLI::Range(1, 65535));
  pacsCmd->add_flag("--anonymise", pacs.anonymise, "get: de-identify every instance on its way in (DICOM PS3.15 basic profile)");
  pacsCmd->add_option("--mapping", pacs.mapping,
                      "get --anonymise: keep the UID mapping in this file (read if it exists), so that retrievals of one study agree; it re-identifies: keep it private and outside the store");

  motiontf::app::AnonymiseArgs anonymise;
  auto* anonymiseCmd = app.add_subcommand("anonymise", "Write a de-identified copy of a study (DICOM PS3.15 Annex E basic profile)");
  anonymiseCmd->add_option("input", anonymise.in, "study folder or DICOM file")->required()->check(CLI::ExistingPath);
  anonymiseCmd->add_option("--out", anonymise.out, "output folder (must not exist or be empty)")->required();
  anonymiseCmd->add_option("--mapping", anonymise.mapping, "keep the UID mapping in this file (read if it exists), so that runs agree; "
                                                             "it re-identifies the data: keep it private (patients' names and IDs "
                                                             "are not written in it, only keyed hashes of the IDs)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version end well; a command line that could not be
    // parsed is bad input, exit status 2 as every command documents.
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  try {
    if (*infoCmd && device) return motiontf::app::runDevice();
    if (*infoCmd && info.path.empty()) {
      std::cerr << "motiontf info: give a study folder or file, or --device\n";
      return 2;
    }
    if (*infoCmd) return motiontf::app::runInfo(info);
    if (*flowCmd) {
      if (flow.reference) flow.noCache = true;
      flow.windowMmGiven = windowMm->count() > 0;
      return motiontf::app::runFlow(flow);
    }
    if (*phantomCmd) return motiontf::app::runPhantom(phantom);
    if (*renderCmd) return motiontf::app::runRender(render);
    if (*exportCmd) return motiontf::app::runExport(exportArgs);
    if (*processCmd) return motiontf::app::runProcess(process);
    if (*batchCmd) return motiontf::app::runBatch(batch);
    if (*summariseCmd) return motiontf::app::runSummarise(summarise);
    if (*pacsCmd) {
      if (pacs.action == "store") pacs.files.assign(pacsOperands.begin(), pacsOperands.end());
      else if (pacs.action == "get" && pacsOperands.size() == 1) pacs.uid = pacsOperands.front();
      else if (!pacsOperands.empty()) {
        std::cerr << "motiontf pacs " << pacs.action << ": " << (pacs.action == "get" ? "give one UID" : "takes no operands") << "\n";
        return 2;
      }
      return motiontf::app::runPacs(pacs);
    }
    if (*anonymiseCmd) return motiontf::app::runAnonymise(anonymise);
    return motiontf::app::runWindow(window);
  } catch (const std::exception& e) {
    motiontf::app::endProgressLine();
    std::cerr << "motiontf: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
