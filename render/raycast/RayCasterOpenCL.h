#pragma once
// The OpenCL ray caster with state: the volume and the design are uploaded
// (and the design compiled into the kernel) once, then each frame only sets
// the camera. raycastOpenCL() in RayCaster.h is the one-shot form.
#include "RayCaster.h"

#include <memory>
#include <string>
#include <vector>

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
  // The same in two steps, so that a design edit uploads nothing: the
  // volumes (the attributes in `uses`, which every design to come must stay
  // within), then each design and its settings. setDesign refuses
  // (std::invalid_argument) a design that reads an attribute not uploaded.
  void setVolumes(const RenderInputs& in, unsigned uses);
  void setDesign(const tf::TfDesign& design, const RenderSettings& s);
  FrameBuffers render(const Camera& cam);
  // When on (interactive use; off by default), a design whose kernel was not
  // built yet renders at once through one resident kernel that reads its
  // expressions as programs, while its own kernel is built in the
  // background; the first frame after that build uses it. When off, a new
  // design's kernel is built in setDesign.
  void setInterpretWhileBuilding(bool on);
  bool interpreting() const;  // the frames come from the interpreter now
  // Each work-group casts a block of side x side tiles of 8 x 8 pixels
  // (raycast.cl). 0, the default, lets the device decide: 2 on a CPU, 1 on
  // a GPU. The image does not depend on it.
  void setTilesPerGroupSide(int side);

private:
  void chooseProgram(const tf::TfDesign& design);
  void startBuild(const std::string& name, const std::string& source);
  void adoptBuiltProgram();
  void programArgs(std::vector<int>& q) const;
  struct State;
  std::unique_ptr<State> st_;
};

} // namespace motiontf::render
