#include "FrameWorker.h"
#include "ThreadPriority.h"

#include <chrono>

namespace motiontf::gui {

FrameWorker::~FrameWorker() { wait(); }

void FrameWorker::wait() {
  if (inFlight_.valid()) inFlight_.wait();
}

void FrameWorker::setStudy(std::shared_ptr<render::StudyInputs> study, const render::ComposeSettings& compose) {
  wait();
  inFlight_ = {};
  study_ = std::move(study);
  pipeline_ = study_ ? std::make_unique<render::FramePipeline>(study_, Backend::Auto, compose) : nullptr;
  if (pipeline_) pipeline_->setInteractive(true);
  complete_ = false;
}

void FrameWorker::setComposeSettings(const render::ComposeSettings& compose) {
  wait();
  if (pipeline_) pipeline_->setComposeSettings(compose);
  complete_ = false;
}

bool FrameWorker::start(FrameJob job) {
  if (busy() || !pipeline_) return false;
  render::FramePipeline* p = pipeline_.get();
  inFlight_ = std::async(std::launch::async, [p, job = std::move(job)]() {
    lowerThisThreadPriority();
    FrameResult r;
    r.job = job;
    const auto t0 = std::chrono::steady_clock::now();
    try {
      if (job.kind == FrameJob::Kind::Fill) {
        p->fillCycle(job.view, job.phase);
        if (const render::ComposedFrame* c = p->cycle().cached(job.phase)) r.frame = *c;
      } else {
        r.frame = p->frame(job.view, job.phase, job.kind == FrameJob::Kind::ShowWithHistory);
      }
      r.fallback = p->fallbackReason();
      r.cycleComplete = p->cycle().complete();
      r.fullHistory = p->cycle().fullHistory();
    } catch (const std::exception& e) {
      r.error = e.what();
    }
    r.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return r;
  });
  return true;
}

std::optional<FrameResult> FrameWorker::take() {
  if (!inFlight_.valid() || inFlight_.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return std::nullopt;
  FrameResult r = inFlight_.get();
  complete_ = r.cycleComplete;
  return r;
}

} // namespace motiontf::gui
