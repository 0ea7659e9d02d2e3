#pragma once
// The OpenCL ray caster with state: the volume and the design are uploaded
// (and the design compiled into the kernel) once, then each frame only sets
// the camera. raycastOpenCL() in RayCaster.h is the one-shot form.
#include "RayCaster.h"

#include <memory>

namespace motiontf::render {

class OpenCLRayCaster {
public:
  OpenCLRayCaster();   // throws std::runtime_error when no OpenCL device is usable
  ~OpenCLRayCaster();
  OpenCLRayCaster(const OpenCLRayCaster&) = delete;
  OpenCLRayCaster& operator=(const OpenCLRayCaster&) = delete;

  // Uploads what `design` reads (plus I when shading, the displacement and
  // labels when given); the spans need not outlive the call.
  void setInputs(const tf::TfDesign& design, const RenderInputs& in, const RenderSettings& s);
  FrameBuffers render(const Camera& cam);

private:
  struct State;
  std::unique_ptr<State> st_;
};

} // namespace motiontf::render
