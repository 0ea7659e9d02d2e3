#pragma once
// The one path that makes a frame, for every front end (the viewer, the
// command line, export, the benchmarks, the tests):
//
//   study ──▶ attributes in [0,1] ──▶ frame volumes ──▶ ray cast ──▶ compose ──▶ image
//             (Attributes::normalised)                  (OpenCL or the reference)
//
// StudyInputs is what a study gives every frame: its attributes, motion and
// labels. It is shared by all the pipelines on one study and may be used
// from several threads. FramePipeline is one view's path (a viewport, a
// command): its backend, its ray caster (uploads kept while the design and
// phase stay) and its cycle of frames (FrameCycle.h). One thread at a time.
#include "Backend.h"
#include "Compose.h"
#include "FrameCycle.h"
#include "FrameVolumes.h"
#include "RayCaster.h"
#include "TfDesign.h"

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>

namespace motiontf::render {

class OpenCLRayCaster;

class StudyInputs {
public:
  // `cine` must outlive this unless `keepAlive` owns it.
  explicit StudyInputs(const Cine4D& cine, std::shared_ptr<const void> keepAlive = nullptr);
  ~StudyInputs();
  StudyInputs(const StudyInputs&) = delete;
  StudyInputs& operator=(const StudyInputs&) = delete;

  const Cine4D& cine() const { return cine_; }
  VolumeGrid grid() const;
  std::size_t phases() const;
  // The motion field, once there is one (set once; the attributes built on it stay).
  void setMotion(std::shared_ptr<const MotionField4D> motion);
  std::shared_ptr<const MotionField4D> motion() const;
  // Labels per phase (voxels of the study's grid) for the heart-visibility share.
  void setLabels(std::function<const std::uint8_t*(std::size_t phase)> labelsOf, std::uint8_t heartLabel);
  void setHeartLabel(std::uint8_t heartLabel);
  std::uint8_t heartLabel() const;
  bool hasLabels() const;
  Attributes& attributes() { return *attributes_; }

  // A phase's volumes: the attributes in `uses`, the displacement when there
  // is motion and `withMotion`, and the labels when set.
  FrameVolumes volumes(std::size_t phase, AttributeSet uses, bool withMotion = true);

private:
  const Cine4D& cine_;
  std::shared_ptr<const void> keepAlive_;
  mutable std::mutex mutex_;
  std::shared_ptr<const MotionField4D> motion_;
  std::function<const std::uint8_t*(std::size_t)> labelsOf_;
  std::uint8_t heartLabel_ = 1;
  std::unique_ptr<Attributes> attributes_;
};

// What a frame needs besides the phase: the design, the camera, the ray-cast settings.
struct View {
  tf::TfDesign design;
  Camera camera;
  RenderSettings settings;
};

class FramePipeline {
public:
  explicit FramePipeline(std::shared_ptr<StudyInputs> study, Backend backend = Backend::Auto, ComposeSettings compose = {});
  ~FramePipeline();
  FramePipeline(const FramePipeline&) = delete;
  FramePipeline& operator=(const FramePipeline&) = delete;

  StudyInputs& study() { return *study_; }
  std::string backendDescription() const;             // the device, or "double-precision reference"
  // Why the CPU reference took over from the OpenCL device (Auto only),
  // or empty while the device does the work it was given.
  const std::string& fallbackReason() const { return fellBack_; }
  void setComposeSettings(ComposeSettings s);         // the cycle starts again
  // Interactive use (the viewer): a design whose kernel is not built yet is
  // cast by the ray caster's interpreter meanwhile (OpenCLRayCaster).
  void setInteractive(bool on);

  // One phase's colour + motion buffers (and the labels' share when the study has labels).
  FrameBuffers raycast(const View& view, std::size_t phase);

  // The composed frame at `phase`, from this view's cycle (raw frames while
  // the study has no motion: a chain without it blends in place): the phase is cast
  // when missing and, with `castHistory`, the phases of its history too
  // (the command line; the viewer leaves that to fillCycle).
  ComposedFrame frame(const View& view, std::size_t phase, bool castHistory = true);
  // The same in floating point (premultiplied RGBA, rows bottom-up), cast as frame() does.
  std::vector<float> composedRgba(const View& view, std::size_t phase, int* history = nullptr);
  // One step of background work for `view`: casts the next phase the cycle
  // is missing, counting from `fromPhase`. False when nothing is missing.
  bool fillCycle(const View& view, std::size_t fromPhase);
  const FrameCycle& cycle() const { return cycle_; }

  // The KDE window for a camera: the compose settings' radius, else our
  // flow's in-plane window projected (paper §5.2.1), fixed per study and view.
  double kdeRadius(const Camera& cam) const;
  // Identity text of a camera: view and projection matrices and size.
  static std::string cameraKey(const Camera& cam);

private:
  void selectCycle(const View& view);
  FrameBuffers raycastOnDevice(const View& view, std::size_t phase, AttributeSet uses);
  // Casts the phases from `back` before `phase` up to it that the cycle lacks.
  void castMissing(const View& view, std::size_t phase, int back);

  // On the device, else the reference: an OpenCL error the device gives
  // (short of memory, a kernel that will not build) hands the pipeline over
  // to the reference for good, where the backend was Auto.
  template <class OnDevice, class OnHost>
  auto onDeviceOrReference(Backend& which, OnDevice onDevice, OnHost onHost);
  // `work` on this view's cycle; where the OpenCL compose fails it, the
  // cycle starts again with the reference compose and `work` runs again.
  template <class Work>
  auto composing(const View& view, Work work);

  std::shared_ptr<StudyInputs> study_;
  bool automatic_;
  std::string fellBack_;
  Backend rayCast_, compose_;
  ComposeSettings settings_;
  std::unique_ptr<OpenCLRayCaster> caster_;
  std::string volumeKey_, designKey_;  // what the caster holds: phase, attributes, motion; design and settings
  FrameCycle cycle_;
};

} // namespace motiontf::render
