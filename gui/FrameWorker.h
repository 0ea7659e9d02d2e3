#pragma once
// One viewport's frames, made off the GUI thread through the frame pipeline
// (render/pipeline): one job in flight at a time. A job either shows a
// phase (composed from the history its cycle holds, or casting the history
// first when playing) or fills the cycle in the background, one phase per
// job, once the camera rests. No Qt, no VTK.
#include "FramePipeline.h"

#include <cstdint>
#include <future>
#include <memory>
#include <optional>
#include <string>

namespace motiontf::gui {

struct FrameJob {
  render::View view;
  std::size_t phase = 0;
  enum class Kind { Show, ShowWithHistory, Fill } kind = Kind::Show;
  int fullW = 1, fullH = 1;  // the viewport's size (the view may be at half of it)
  std::uint64_t serial = 0;  // the viewer's request number (increasing)
};

struct FrameResult {
  FrameJob job;
  std::optional<render::ComposedFrame> frame;  // Show: the frame; Fill: the job's phase when it is now composed in full
  bool cycleComplete = false;
  int fullHistory = 1;
  std::string error;                           // one sentence when the frame could not be made
  std::string fallback;                        // why the CPU reference makes the frames instead of the OpenCL device, if it does
  double ms = 0;                               // the job's time in the worker (cast, compose)
};

class FrameWorker {
public:
  FrameWorker() = default;
  ~FrameWorker();
  FrameWorker(const FrameWorker&) = delete;
  FrameWorker& operator=(const FrameWorker&) = delete;

  // A new study, or new compose settings: waits for the job in flight.
  void setStudy(std::shared_ptr<render::StudyInputs> study, const render::ComposeSettings& compose);
  void setComposeSettings(const render::ComposeSettings& compose);
  bool hasStudy() const { return pipeline_ != nullptr; }

  bool busy() const { return inFlight_.valid(); }
  bool start(FrameJob job);             // false when busy or without a study
  std::optional<FrameResult> take();    // the finished job, once
  void wait();
  // Between jobs: whether the cycle of the last view is complete.
  bool cycleComplete() const { return complete_; }

private:
  std::shared_ptr<render::StudyInputs> study_;
  std::unique_ptr<render::FramePipeline> pipeline_;
  std::future<FrameResult> inFlight_;
  bool complete_ = false;
};

} // namespace motiontf::gui
