#pragma once
// Progress reporting and cooperative cancellation for long work (import,
// flow, rendering, export). Lives in the lowest library so every stage above
// can report through the same interface; it knows nothing of Qt.
#include <atomic>
#include <functional>
#include <stdexcept>
#include <string>

namespace motiontf {

// Thrown from inside long work when the user cancelled; callers catch it and
// leave their outputs untouched.
class Cancelled : public std::runtime_error {
public:
  Cancelled() : std::runtime_error("cancelled by the user") {}
};

class Progress {
public:
  using Callback = std::function<void(double fraction, const std::string& what)>;

  Progress() = default;
  explicit Progress(Callback cb) : callback_(std::move(cb)) {}
  // A part of `parent`'s work: its fractions [0, 1] are reported to the
  // parent as [from, to], and cancelling the parent cancels it. It must not
  // outlive the parent.
  Progress(Progress& parent, double from, double to)
      : callback_([&parent, from, to](double f, const std::string& what) { parent.report(from + f * (to - from), what); }), parent_(&parent) {}

  // fraction in [0,1]; `what` says which part runs ("slice 3 of 12").
  void report(double fraction, const std::string& what) {
    if (callback_) callback_(fraction < 0 ? 0 : (fraction > 1 ? 1 : fraction), what);
  }
  void cancel() { cancelled_.store(true); }
  bool cancelled() const { return cancelled_.load() || (parent_ && parent_->cancelled()); }
  // Called at safe points: throws Cancelled when cancel() was requested.
  void checkCancelled() const {
    if (cancelled()) throw Cancelled();
  }

  // A progress that ignores reports and is never cancelled.
  static Progress& none() {
    static thread_local Progress p;
    p.cancelled_.store(false);
    return p;
  }

private:
  Callback callback_;
  Progress* parent_ = nullptr;
  std::atomic<bool> cancelled_{false};
};

} // namespace motiontf
