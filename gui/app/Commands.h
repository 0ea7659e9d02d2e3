#pragma once
#include <array>
#include <filesystem>
#include <string>
#include <vector>

namespace motiontf::app {

struct InfoArgs {
  std::filesystem::path path;
  bool json = false;
  bool load = false;          // also load the selected cine and describe the 4D image
  std::string series;         // UID or number; default: the best cine stack
};

struct PhantomArgs {
  std::string scene;          // a scene file or a built-in scene name
  std::filesystem::path out;
};

struct FlowArgs {
  std::string input;          // a study folder, a scene file or a built-in scene name
  std::filesystem::path out;
  int levels = 2, iterations = 3, throughPlaneIterations = 1;  // FlowParams defaults
  std::array<int, 3> window{0, 0, 3};  // in-plane 0: windowMm in the study's pixels
  double windowMm = 17.5;
  bool windowMmGiven = false;
  double smoothness = 1e-3;
  int sweeps = 6;
  bool finestSolvesZ = false;  // FlowParams::finestInPlane off
  bool reference = false, noCache = false;
};

struct RenderArgs {
  std::string input;               // a study folder, a scene file or a built-in scene name
  std::string design = "fig8c-motion-times-intensity";  // a preset name or a design .json
  std::filesystem::path out, motionOut, cineOut;   // cineOut: a folder of composed PNGs, one per phase
  int history = 4;
  bool noChain = false;
  std::size_t phase = 0;
  int width = 512, height = 512;
  double azimuth = 30, elevation = 25, step = 0.5;
  bool parallel = false, pre = false, shading = false, reference = false;
};

struct ExportArgs {
  std::string input;                 // a study folder, a scene file or a built-in scene name
  std::vector<std::string> designs;  // preset names or design files: 1, 2 or 4
  std::filesystem::path out;         // the format by its extension (a folder: PNG frames)
  int width = 1280, height = 720;
  int beats = 1, history = 4;
  double fps = 0, slowdown = 1, azimuth = 30, elevation = 25;
  std::string note;
  std::vector<std::string> hide;     // annotations left out: phase, design, colourbar, scalebar, label, mark
  bool noChain = false;
};

struct ProcessArgs {
  std::string input;                 // a study folder, a scene file or a built-in scene name
  std::vector<std::string> designs;  // preset names or design files: one loop each
  std::filesystem::path out;         // the study's output folder
  std::string name;                  // how summary.json names the input (default: its folder name)
  std::string format = "mp4";        // mp4, webm, apng, dcm or png (a folder of frames)
  int width = 512, height = 512;
  int beats = 1, history = 4;
  double azimuth = 30, elevation = 25;
  bool noChain = false;
};

struct BatchArgs {
  std::vector<std::filesystem::path> roots;  // folders searched for studies
  std::vector<std::string> designs;
  std::filesystem::path out;
  int jobs = 1;
  std::string format = "mp4";
  int width = 512, height = 512, beats = 1;
  bool noChain = false;
  bool list = false;                 // print the studies found (JSON) and stop
};

struct SummariseArgs {
  std::filesystem::path out;         // a cohort's output folder
};

struct WindowArgs {
  std::string study;                 // a folder or scene to open
  bool demo = false;
  std::filesystem::path demoImage;   // without a display: where the demo comparison goes
  int quitAfterMs = 0;               // for scripted runs: close after this long
  std::string screenshot;            // ... saving the window here first (and, beside it, each viewport's own
                                     // frame as NAME-viewport-I.png and their places as NAME.json)
  bool quitWhenReady = false;        // close as soon as the study, its motion and every viewport's frame are
                                     // there (pausing playback so that all are captured at one phase);
                                     // --quit-after-ms is then the deadline (exit 3 when not ready by it)
  std::string saveSession;           // ... saving the session (study, layout, designs, cameras) here first
};

struct PacsArgs {
  std::string action;                // echo, find, get, store
  std::string node;                  // a configured node by name (PacsNodes.h)
  std::string host, calledAet, aet;  // override the node's host and AE title, and ours
  int port = 0, timeoutSeconds = 0;
  std::string dateFrom, dateTo, modality, description;  // find
  std::string uid;                   // get: a Study or Series Instance UID
  std::filesystem::path out;         // get: the study store
  bool anonymise = false;            // get: de-identify on the way in
  std::filesystem::path mapping;     // get --anonymise: the UID mapping kept between retrievals
  bool move = false;                 // get: C-MOVE to our own storage SCP instead of C-GET
  int localPort = 0;                 // our storage SCP's port for C-MOVE
  std::vector<std::filesystem::path> files;  // store
  bool json = false;                 // find
};

struct AnonymiseArgs {
  std::filesystem::path in, out, mapping;
};

// Each returns the process exit code: 0 fine, 2 input refused.
int runInfo(const InfoArgs& args);
int runPhantom(const PhantomArgs& args);
int runRender(const RenderArgs& args);
int runExport(const ExportArgs& args);
int runProcess(const ProcessArgs& args);  // exit codes: Cohort.h
int runBatch(const BatchArgs& args);
int runSummarise(const SummariseArgs& args);
int runWindow(const WindowArgs& args);
int runFlow(const FlowArgs& args);
int runDevice();
int runPacs(const PacsArgs& args);
int runAnonymise(const AnonymiseArgs& args);

} // namespace motiontf::app
