#include "FramePipeline.h"

#include "LucasKanade3D.h"
#include "OpenCLContext.h"
#include "RayCasterOpenCL.h"

#include <sstream>
#include <stdexcept>

namespace motiontf::render {

// ---- StudyInputs -------------------------------------------------------------

StudyInputs::StudyInputs(const Cine4D& cine, std::shared_ptr<const void> keepAlive) : cine_(cine), keepAlive_(std::move(keepAlive)) {
  attributes_ = std::make_unique<Attributes>(cine_, [this]() -> const MotionField4D& {
    std::lock_guard lock(mutex_);
    if (!motion_) throw std::logic_error("mu, gmu or ev asked for before the study's motion was computed");
    return *motion_;
  });
}

StudyInputs::~StudyInputs() = default;

VolumeGrid StudyInputs::grid() const { return cine_.geometry().grid(); }
std::size_t StudyInputs::phases() const { return cine_.geometry().size[3]; }

void StudyInputs::setMotion(std::shared_ptr<const MotionField4D> motion) {
  std::lock_guard lock(mutex_);
  if (motion_ && motion && motion_ != motion) throw std::logic_error("the study's motion is set once");
  if (motion && motion->data.size() != cine_.geometry().voxelsPerPhase() * phases() * 3)
    throw std::invalid_argument("the motion field does not match the study's grid");
  motion_ = std::move(motion);
}

std::shared_ptr<const MotionField4D> StudyInputs::motion() const {
  std::lock_guard lock(mutex_);
  return motion_;
}

void StudyInputs::setLabels(std::function<const std::uint8_t*(std::size_t)> labelsOf, std::uint8_t heartLabel) {
  std::lock_guard lock(mutex_);
  labelsOf_ = std::move(labelsOf);
  heartLabel_ = heartLabel;
}

void StudyInputs::setHeartLabel(std::uint8_t heartLabel) {
  std::lock_guard lock(mutex_);
  heartLabel_ = heartLabel;
}

std::uint8_t StudyInputs::heartLabel() const {
  std::lock_guard lock(mutex_);
  return heartLabel_;
}

bool StudyInputs::hasLabels() const {
  std::lock_guard lock(mutex_);
  return bool(labelsOf_);
}

FrameVolumes StudyInputs::volumes(std::size_t phase, AttributeSet uses, bool withMotion) {
  if (phase >= phases()) throw std::out_of_range("phase " + std::to_string(phase) + " is beyond the study's " + std::to_string(phases()) + " phases");
  const auto m = motion();
  FrameVolumes f = frameVolumes(*attributes_, cine_.geometry(), phase, uses, withMotion ? m.get() : nullptr);
  std::lock_guard lock(mutex_);
  if (labelsOf_) {
    const std::uint8_t* l = labelsOf_(phase);
    if (l) f.labels.assign(l, l + cine_.geometry().voxelsPerPhase());
    f.heartLabel = heartLabel_;
  }
  return f;
}

// ---- FramePipeline -------------------------------------------------------------

namespace {

Backend resolveRayCast(Backend b) {
  if (b == Backend::OpenCL && !ocl::Context::shared()) throw std::runtime_error("ray cast: no OpenCL device (" + ocl::Context::unavailableReason() + ")");
  return b == Backend::Reference || (b == Backend::Auto && !ocl::Context::shared()) ? Backend::Reference : Backend::OpenCL;
}

std::string settingsKey(const RenderSettings& s) {
  std::ostringstream o;
  o.precision(17);
  o << s.stepFraction << "/" << int(s.classification) << "/" << s.shading << "/" << s.opacityUnitMm << "/" << s.earlyTermination << "/" << s.emptySpaceSkipping;
  return o.str();
}

} // namespace

FramePipeline::FramePipeline(std::shared_ptr<StudyInputs> study, Backend backend, ComposeSettings compose)
    : study_(std::move(study)), automatic_(backend == Backend::Auto), rayCast_(resolveRayCast(backend)), compose_(composeOnOpenCL(backend) ? Backend::OpenCL : Backend::Reference),
      settings_(std::move(compose)) {
  if (!study_) throw std::invalid_argument("FramePipeline: no study");
  settings_.validate();
}

FramePipeline::~FramePipeline() = default;

void FramePipeline::setInteractive(bool on) {
  if (rayCast_ != Backend::OpenCL) return;
  if (!caster_) caster_ = std::make_unique<OpenCLRayCaster>();
  caster_->setInterpretWhileBuilding(on);  // starts building the interpreter
}

std::string FramePipeline::backendDescription() const {
  return rayCast_ == Backend::OpenCL ? ocl::Context::shared()->info().name : std::string("double-precision reference");
}

void FramePipeline::setComposeSettings(ComposeSettings s) {
  s.validate();
  settings_ = std::move(s);
  cycle_ = FrameCycle();
}

template <class OnDevice, class OnHost>
auto FramePipeline::onDeviceOrReference(Backend& which, OnDevice onDevice, OnHost onHost) {
  if (which == Backend::OpenCL) {
    try {
      return onDevice();
    } catch (const ocl::OpenCLError& e) {
      if (!automatic_) throw;
      if (fellBack_.empty()) fellBack_ = e.what();  // the first failure is the one said
      which = Backend::Reference;
    }
  }
  return onHost();
}

FrameBuffers FramePipeline::raycast(const View& view, std::size_t phase) {
  const AttributeSet uses = view.design.attributes() | (view.settings.shading ? AttributeSet(tf::UsesI) : 0u);
  const auto motion = study_->motion();
  if ((uses & kMotionAttributes) && !motion)
    throw std::invalid_argument("the design '" + view.design.name + "' reads motion (mu, gmu or ev), but no motion was computed for this study; compute the flow first");
  return onDeviceOrReference(
      rayCast_, [&] { return raycastOnDevice(view, phase, uses); },
      [&] {
        caster_.reset();  // after a fallback, the device's buffers go
        const FrameVolumes fv = study_->volumes(phase, uses);
        return raycastReference(view.design, fv.inputs(), view.camera, view.settings);
      });
}

FrameBuffers FramePipeline::raycastOnDevice(const View& view, std::size_t phase, AttributeSet uses) {
  const auto motion = study_->motion();
  // The volumes stay on the device while only the design changes and reads
  // the same attributes (curve, colour map and most expression edits).
  const std::string volumeKey =
      std::to_string(phase) + "|" + std::to_string(uses) + "|" + (motion ? "motion" : "-") + "|" + std::to_string(study_->heartLabel());
  const std::string designKey = view.design.key() + "|" + settingsKey(view.settings);
  if (!caster_) caster_ = std::make_unique<OpenCLRayCaster>();  // not interactive unless setInteractive made it
  if (volumeKey != volumeKey_) {
    volumeKey_.clear(), designKey_.clear();  // a failed upload leaves nothing half-valid behind
    const FrameVolumes fv = study_->volumes(phase, uses);
    caster_->setVolumes(fv.inputs(), uses);
    volumeKey_ = volumeKey;
  }
  if (designKey != designKey_) {
    designKey_.clear();
    caster_->setDesign(view.design, view.settings);
    designKey_ = designKey;
  }
  return caster_->render(view.camera);
}

std::string FramePipeline::cameraKey(const Camera& cam) {
  std::ostringstream o;
  o.precision(9);
  o << cam.width << "x" << cam.height;
  for (double v : cam.view) o << "," << v;
  o << ";";
  for (double v : cam.projection) o << "," << v;
  return o.str();
}

double FramePipeline::kdeRadius(const Camera& cam) const {
  if (settings_.kdeRadiusPx > 0) return settings_.kdeRadiusPx;
  return kdeRadiusForFlowWindow(cam, study_->grid(), flow::FlowParams{}.windowVoxelsFor(study_->grid().spacingMm));
}

void FramePipeline::selectCycle(const View& view) {
  const auto motion = study_->motion();
  std::ostringstream key;
  key << study_->cine().seriesInstanceUid << "|" << view.design.key() << "|" << settingsKey(view.settings) << "|" << cameraKey(view.camera) << "|"
      << (motion ? "motion" : "no motion") << "|" << settings_.chain << "/" << settings_.history << "/" << settings_.holdEmpty << "/" << study_->heartLabel()
      << "|compose " << int(compose_);
  for (double w : settings_.weights) key << "," << w;
  if (key.str() == cycle_.key()) return;
  ComposeSettings s = settings_;
  s.kdeRadiusPx = kdeRadius(view.camera);
  if (!motion) s.chain = false;  // without motion the chain would blend the frames in place: ghosts
  cycle_.reset(key.str(), study_->phases(), s, compose_);
}

void FramePipeline::castMissing(const View& view, std::size_t phase, int back) {
  const std::size_t T = study_->phases();
  if (phase >= T) throw std::out_of_range("phase " + std::to_string(phase) + " is beyond the study's " + std::to_string(T) + " phases");
  for (int k = back; k >= 0; --k) {
    const std::size_t p = (phase + T - std::size_t(k) % T) % T;
    if (!cycle_.hasBuffers(p)) cycle_.put(p, raycast(view, p));
  }
}

template <class Work>
auto FramePipeline::composing(const View& view, Work work) {
  // The compose backend is part of the cycle's key: after a fallback the
  // cycle starts again, its frames cast anew.
  const auto inCycle = [&] {
    selectCycle(view);
    return work();
  };
  return onDeviceOrReference(compose_, inCycle, inCycle);
}

ComposedFrame FramePipeline::frame(const View& view, std::size_t phase, bool castHistory) {
  return composing(view, [&] {
    if (!cycle_.cached(phase)) castMissing(view, phase, castHistory ? cycle_.fullHistory() - 1 : 0);
    return *cycle_.compose(phase);
  });
}

std::vector<float> FramePipeline::composedRgba(const View& view, std::size_t phase, int* history) {
  return composing(view, [&] {
    castMissing(view, phase, cycle_.fullHistory() - 1);
    return cycle_.composeRgba(phase, history);
  });
}

bool FramePipeline::fillCycle(const View& view, std::size_t fromPhase) {
  return composing(view, [&] {
    const auto next = cycle_.nextToRender(fromPhase);
    if (!next) return false;
    cycle_.put(*next, raycast(view, *next));
    cycle_.makeReverse(*next);  // one phase's share of the work, not the whole history's at once
    // Compose what just got its full history, so that playback finds it ready.
    const std::size_t T = study_->phases();
    for (int j = 0; j < cycle_.fullHistory(); ++j) {
      const std::size_t p = (*next + std::size_t(j)) % T;
      if (!cycle_.cached(p) && cycle_.historyAvailable(p) == cycle_.fullHistory()) (void)cycle_.compose(p);
    }
    return true;
  });
}

} // namespace motiontf::render
