#pragma once
// The VTK scene of one viewport: a QVTKOpenGLStereoWidget whose background
// layer shows our composed frame and whose scene layer holds the camera the
// user moves, the volume outline, the text overlay, colour bar, scale bar
// and orientation cube, and VTK's own volume mapper for the standard DVR
// view (paper Fig. 10, top). VTK headers stay in ViewportScene.cpp.
#include "FrameCycle.h"
#include "RayCaster.h"
#include "SessionFile.h"
#include "TfDesign.h"

#include <QImage>
#include <QString>

#include <array>
#include <functional>
#include <memory>
#include <vector>

class QWidget;
class QVTKOpenGLStereoWidget;

namespace motiontf {
struct CineGeometry;
}

namespace motiontf::gui {

class ViewportScene {
public:
  // `cameraMoved` is called whenever the scene's camera changes, `resized`
  // once the render window has taken a new size.
  ViewportScene(QWidget* parent, int index, std::function<void()> cameraMoved, std::function<void()> resized);
  ~ViewportScene();
  ViewportScene(const ViewportScene&) = delete;
  ViewportScene& operator=(const ViewportScene&) = delete;

  QVTKOpenGLStereoWidget* widget() const;
  // Outline, overlays and camera fitted to the study's volume (world mm).
  void setStudy(const render::VolumeGrid& grid);
  // Our camera for the scene's camera, at the window's size (halved when `half`).
  render::Camera camera(bool half) const { return camera(half ? 2 : 1); }
  render::Camera camera(int divisor) const;  // the viewport's size divided by this
  std::array<int, 2> windowSize() const;

  void showFrame(const render::ComposedFrame& f, int fullW, int fullH, const QString& overlay);
  void showMessage(const QString& text);
  const QImage& frame() const { return frame_; }
  void setColourBar(const tf::TfDesign& design);
  // Intensity (in [0,1], the study's grid) through the design's map and curve by vtkSmartVolumeMapper.
  void showStandardDvr(const std::vector<float>& intensity, const CineGeometry& g, const tf::TfDesign& design, const QString& overlay);

  // setCameraState and copyCameraFrom change the camera without calling
  // `cameraMoved`; azimuth, resetCamera and lookAlong call it.
  SessionCamera cameraState() const;
  void setCameraState(const SessionCamera& c);
  void copyCameraFrom(const ViewportScene& other);
  void azimuth(double degrees);
  void resetCamera();
  // Looks at `centre` along `look` (unit) with `up`, keeping the distance.
  void lookAlong(const std::array<double, 3>& centre, const std::array<double, 3>& look, const std::array<double, 3>& up);
  std::array<double, 3> viewDirection() const;
  std::array<double, 3> cameraPosition() const;

private:
  void warmUp();
  struct Vtk;
  std::unique_ptr<Vtk> vtk_;
  QImage frame_;
};

} // namespace motiontf::gui
