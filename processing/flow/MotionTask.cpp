#include "MotionTask.h"

#include "Allocator.h"

#include <chrono>

namespace motiontf::flow {

MotionTask::MotionTask(const Cine4D& cine, FlowParams params, MotionCache cache, std::function<void()> onDone, std::function<void()> onStart)
    : progress_([this](double f, const std::string& what) {
        fraction_.store(f);
        std::lock_guard lock(mutex_);
        status_ = what;
      }) {
  future_ = std::async(std::launch::async, [this, &cine, params, cache, onDone = std::move(onDone), onStart = std::move(onStart)]() {
    struct Notify {
      const std::function<void()>& f;
      ~Notify() {
        if (f) f();
      }
    } notify{onDone};
    if (onStart) onStart();
    auto result = cachedMotionStoredInBackground(cine, params, progress_, &fromCache_, cache);
    releaseFreedMemory();  // the flow's working buffers, kept in the heap while it ran
    return result;
  });
}

MotionTask::~MotionTask() {
  if (future_.valid()) {
    progress_.cancel();
    future_.wait();
  }
}

std::string MotionTask::status() const {
  std::lock_guard lock(mutex_);
  return status_;
}

bool MotionTask::done() const { return future_.wait_for(std::chrono::seconds(0)) == std::future_status::ready; }

std::shared_ptr<const MotionResult> MotionTask::result() { return future_.get(); }

} // namespace motiontf::flow
