#include "BackgroundWork.h"

#include "ImportError.h"
#include "OpenCLContext.h"
#include "ThreadPriority.h"

#include <algorithm>
#include <chrono>

namespace motiontf::gui {

BackgroundWork::BackgroundWork(QObject* parent) : QObject(parent) {
  progressTimer_ = new QTimer(this);
  progressTimer_->setObjectName("progress");
  progressTimer_->setInterval(50);
  connect(progressTimer_, &QTimer::timeout, this, [this] {
    // A cancelled load that ended is let go (with whatever it had read) at
    // the next tick, not when the next study opens.
    if (!abandoned_.empty()) pruneAbandoned();
    if (load_.valid()) {
      std::lock_guard lock(*loadMutex_);
      emit progress(loadStatus_->first, QString::fromStdString(loadStatus_->second));
    } else if (motion_) {
      emit progress(motion_->fraction(), tr("Motion: %1").arg(QString::fromStdString(motion_->status())));
    } else if (abandoned_.empty()) {
      progressTimer_->stop();
    }
  });
}

BackgroundWork::~BackgroundWork() {
  cancel();
  if (load_.valid()) load_.wait();
  for (auto& f : abandoned_) f.wait();
  motion_.reset();  // waits for its thread
}

void BackgroundWork::pruneAbandoned() {
  abandoned_.erase(std::remove_if(abandoned_.begin(), abandoned_.end(),
                                  [](const std::future<LoadedInput>& f) { return f.wait_for(std::chrono::seconds(0)) == std::future_status::ready; }),
                   abandoned_.end());
}

void BackgroundWork::load(const std::string& input) {
  // A load under way is cancelled and left to wind down on its own thread
  // (a step of it, such as allocating a large phantom, can take a second):
  // the GUI thread never waits for it. Its result, if any, is dropped.
  if (loadProgress_) loadProgress_->cancel();
  if (load_.valid()) abandoned_.push_back(std::move(load_));
  pruneAbandoned();
  loadStatus_ = std::make_shared<std::pair<double, std::string>>(0.0, "opening");
  loadMutex_ = std::make_shared<std::mutex>();
  auto status = loadStatus_;
  auto mutex = loadMutex_;
  loadProgress_ = std::make_shared<Progress>([status, mutex](double f, const std::string& what) {
    std::lock_guard lock(*mutex);
    *status = {f, what};
  });
  auto progress = loadProgress_;
  const unsigned generation = ++loadGeneration_;
  load_ = std::async(std::launch::async, [this, input, progress, generation] {
    struct Notify {
      BackgroundWork* self;
      unsigned generation;
      ~Notify() { QMetaObject::invokeMethod(self, [s = self, g = generation] { s->finishLoad(g); }, Qt::QueuedConnection); }
    } notify{this, generation};
    lowerThisThreadPriority();
    // The OpenCL device opens beside the load (loading its driver and
    // compiler takes tens of ms), and is open before `notify` tells the GUI
    // thread: the study's frame pipeline, made there, then finds it open.
    // Opened here, its worker threads start below the GUI thread's priority.
    auto device = std::async(std::launch::async, [] {
      lowerThisThreadPriority();
      ocl::Context::shared();
    });
    struct DeviceOpen {
      std::future<void>& f;
      ~DeviceOpen() { f.wait(); }  // also when the load throws; declared after `notify`, so it runs first
    } deviceOpen{device};
    return loadStudyOrScene(input, *progress, false);  // the viewer shows the study, not the phantom's truth
  });
  progressTimer_->start();
}

void BackgroundWork::finishLoad(unsigned generation) {
  pruneAbandoned();
  if (generation != loadGeneration_ || !load_.valid()) return;
  try {
    auto in = std::make_shared<LoadedInput>(load_.get());
    emit loaded(std::move(in));
  } catch (const Cancelled&) {
    emit loadCancelled();
  } catch (const std::exception& e) {
    emit loadFailed(QString::fromUtf8(e.what()));
  }
}

void BackgroundWork::computeMotion(std::shared_ptr<const Cine4D> cine) {
  dropMotion();
  motionCine_ = std::move(cine);
  const unsigned generation = ++motionGeneration_;
  motion_ = std::make_unique<flow::MotionTask>(
      *motionCine_, flow::FlowParams{}, flow::MotionCache(),
      [this, generation] { QMetaObject::invokeMethod(this, [this, generation] { finishMotion(generation); }, Qt::QueuedConnection); },
      [] { lowerThisThreadPriority(); });
  progressTimer_->start();
}

void BackgroundWork::finishMotion(unsigned generation) {
  if (generation != motionGeneration_ || !motion_) return;
  auto task = std::move(motion_);
  try {
    auto m = task->result();
    const bool cached = task->fromCache();
    task.reset();
    emit motionReady(std::move(m), cached);
  } catch (const Cancelled&) {
    emit motionCancelled();
  } catch (const std::exception& e) {
    emit motionFailed(QString::fromUtf8(e.what()));
  }
}

void BackgroundWork::cancel() {
  cancelLoad();
  cancelMotion();
}
void BackgroundWork::cancelLoad() {
  if (loadProgress_) loadProgress_->cancel();
}
void BackgroundWork::cancelMotion() {
  if (motion_) motion_->cancel();
}

void BackgroundWork::dropMotion() {
  ++motionGeneration_;
  motion_.reset();  // cancels and waits
  motionCine_.reset();
}

} // namespace motiontf::gui
