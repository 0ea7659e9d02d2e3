#pragma once
// Study motion in a background thread: progress (fraction, "phase i of n")
// can be read at any time, cancel() stops it at the next phase, and
// `onDone` (when given) is called from the task's thread once it has
// finished, however it finished. Motion it computes goes into the cache in
// the background (cachedMotionStoredInBackground): the result is there at
// once.
#include "MotionCache.h"

#include <atomic>
#include <functional>
#include <memory>
#include <future>
#include <mutex>
#include <string>

namespace motiontf::flow {

class MotionTask {
public:
  // `cine` is read by the task thread: it must outlive the task. `onStart`
  // (when given) runs first on the task's thread, before any work: a front
  // end lowers that thread's priority there, and the threads it starts
  // inherit it.
  MotionTask(const Cine4D& cine, FlowParams params, MotionCache cache = MotionCache(), std::function<void()> onDone = {},
             std::function<void()> onStart = {});
  ~MotionTask();  // cancels and waits
  MotionTask(const MotionTask&) = delete;

  double fraction() const { return fraction_.load(); }
  std::string status() const;
  void cancel() { progress_.cancel(); }
  bool done() const;
  // Waits; rethrows Cancelled or the error that stopped it.
  std::shared_ptr<const MotionResult> result();
  bool fromCache() const { return fromCache_; }

private:
  Progress progress_;
  std::atomic<double> fraction_{0};
  mutable std::mutex mutex_;
  std::string status_ = "waiting";
  bool fromCache_ = false;
  std::future<std::shared_ptr<const MotionResult>> future_;
};

} // namespace motiontf::flow
