// The queue of the last n frames (Compose.h): what a front end that makes
// frames one after another composes through.
#include "Compose.h"

namespace motiontf::render {

Composer::Composer(ComposeSettings s, Backend backend) : settings_(std::move(s)), backend_(composeOnOpenCL(backend) ? Backend::OpenCL : Backend::Reference) {
  settings_.validate();
}

Composer::~Composer() = default;

void Composer::reset() {
  frames_.clear();
  reverse_.clear();
  haveLast_ = false;
  ++resets_;
}

bool FrameKey::follows(const FrameKey& last) const {
  return study == last.study && design == last.design && camera == last.camera && phases == last.phases && phases > 0 && phase == (last.phase + 1) % phases;
}

std::vector<float> Composer::push(FrameBuffers frame, const FrameKey& key) {
  const bool sameSize = frames_.empty() || (frames_.front().width == frame.width && frames_.front().height == frame.height);
  if (haveLast_ && (!key.follows(last_) || !sameSize)) reset();
  last_ = key;
  haveLast_ = true;
  ReverseBuffer rev = reverseMotion(frame, settings_.kdeRadiusPx, backend_);
  frames_.push_front(std::move(frame));
  reverse_.push_front(std::move(rev));
  while (frames_.size() > std::size_t(settings_.history)) frames_.pop_back(), reverse_.pop_back();
  std::vector<const FrameBuffers*> f;
  std::vector<const ReverseBuffer*> r;
  for (std::size_t i = 0; i < frames_.size(); ++i) f.push_back(&frames_[i]), r.push_back(&reverse_[i]);
  return composeChain(f, r, settings_, backend_);
}

} // namespace motiontf::render
