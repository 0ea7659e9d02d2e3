#include "ViewportScene.h"

#include "Cine4D.h"

#include <QVTKOpenGLStereoWidget.h>

#include <vtkActor.h>
#include <vtkAnnotatedCubeActor.h>
#include <vtkAxisActor2D.h>
#include <vtkCallbackCommand.h>
#include <vtkCamera.h>
#include <vtkColorTransferFunction.h>
#include <vtkFloatArray.h>
#include <vtkGenericOpenGLRenderWindow.h>
#include <vtkImageActor.h>
#include <vtkImageData.h>
#include <vtkImageMapper3D.h>
#include <vtkInteractorStyleTrackballCamera.h>
#include <vtkLegendScaleActor.h>
#include <vtkMatrix4x4.h>
#include <vtkNew.h>
#include <vtkOrientationMarkerWidget.h>
#include <vtkOutlineSource.h>
#include <vtkPiecewiseFunction.h>
#include <vtkPointData.h>
#include <vtkPolyDataMapper.h>
#include <vtkProperty.h>
#include <vtkRenderWindowInteractor.h>
#include <vtkRenderer.h>
#include <vtkScalarBarActor.h>
#include <vtkSmartVolumeMapper.h>
#include <vtkTextActor.h>
#include <vtkTextProperty.h>
#include <vtkVolume.h>
#include <vtkVolumeProperty.h>

#include <QOpenGLWindow>
#include <QTimer>

#include <algorithm>
#include <cstring>

namespace motiontf::gui {

struct ViewportScene::Vtk {
  QVTKOpenGLStereoWidget* view = nullptr;
  std::string colourBarKey;  // what the colour bar shows (rebuilt only when it changes)
  vtkNew<vtkGenericOpenGLRenderWindow> window;
  vtkNew<vtkRenderer> background, scene;
  vtkNew<vtkImageData> imageData;
  vtkNew<vtkImageActor> image;
  vtkNew<vtkTextActor> overlay;
  vtkNew<vtkActor> outline;
  vtkNew<vtkOutlineSource> outlineSource;
  vtkNew<vtkScalarBarActor> colourBar;
  vtkNew<vtkColorTransferFunction> colourBarMap;
  vtkNew<vtkLegendScaleActor> scaleBar;
  vtkNew<vtkOrientationMarkerWidget> orientation;
  vtkNew<vtkImageData> dvrImage;
  vtkNew<vtkSmartVolumeMapper> dvrMapper;
  vtkNew<vtkVolume> dvrVolume;
  vtkNew<vtkVolumeProperty> dvrProperty;
  std::vector<float> dvrData;
  std::function<void()> moved, resized;
  bool ours = false;  // camera changes we make ourselves (fitting the background) are not moves
  bool warm = false;  // warmUp() has run
  QObject guard;      // the context of queued calls to this scene: they die with it, not with the widget
  vtkCamera* camera() const { return scene->GetActiveCamera(); }
};

ViewportScene::ViewportScene(QWidget* parent, int index, std::function<void()> cameraMoved, std::function<void()> resized)
    : vtk_(std::make_unique<Vtk>()) {
  Vtk& v = *vtk_;
  v.moved = std::move(cameraMoved);
  v.resized = std::move(resized);
  v.view = new QVTKOpenGLStereoWidget(parent);
  v.view->setObjectName(QString("viewport%1").arg(index));
  v.view->setRenderWindow(v.window);
  v.window->SetNumberOfLayers(2);
  // No multisampling: the frame is our ray-cast image, and on a software
  // rasteriser (Mesa llvmpipe) 8 samples double the time to show it.
  v.window->SetMultiSamples(0);
  v.background->SetLayer(0);
  v.background->SetBackground(0, 0, 0);
  v.background->InteractiveOff();
  v.scene->SetLayer(1);
  v.scene->SetPreserveColorBuffer(1);  // draw the outline and text over our frame
  v.window->AddRenderer(v.background);
  v.window->AddRenderer(v.scene);
  v.imageData->SetDimensions(1, 1, 1);
  v.imageData->AllocateScalars(VTK_UNSIGNED_CHAR, 4);
  v.image->GetMapper()->SetInputData(v.imageData);
  v.image->ForceOpaqueOn();  // the frame is RGBA for its upload, but opaque: no translucent pass
  v.background->AddActor(v.image);
  vtkNew<vtkPolyDataMapper> om;
  om->SetInputConnection(v.outlineSource->GetOutputPort());
  v.outline->SetMapper(om);
  v.outline->GetProperty()->SetColor(0.35, 0.35, 0.35);
  v.outline->SetVisibility(false);
  v.scene->AddActor(v.outline);
  v.overlay->GetTextProperty()->SetFontSize(12);
  v.overlay->GetTextProperty()->SetColor(1, 1, 1);
  v.overlay->SetPosition(8, 8);
  v.scene->AddActor2D(v.overlay);
  v.colourBar->SetLookupTable(v.colourBarMap);
  v.colourBar->SetNumberOfLabels(3);
  v.colourBar->SetMaximumWidthInPixels(60);
  v.colourBar->SetPosition(0.88, 0.1);
  v.colourBar->SetWidth(0.1), v.colourBar->SetHeight(0.5);
  v.colourBar->GetLabelTextProperty()->SetFontSize(10);
  v.colourBar->GetTitleTextProperty()->SetFontSize(11);
  v.colourBar->SetVisibility(false);
  v.scene->AddActor2D(v.colourBar);
  v.scaleBar->AllAxesOff();
  v.scaleBar->BottomAxisVisibilityOn();  // a ruler along the bottom, labelled in mm (world distance)
  v.scaleBar->SetLabelModeToDistance();
  v.scaleBar->LegendVisibilityOff();
  // Above the overlay's three lines of text (12 pt from 8 px up), its labels
  // (drawn below the ruler) clear of them; three labels (the ends and the
  // middle), which fit a quarter of the window without running together.
  v.scaleBar->SetBottomBorderOffset(84);
  v.scaleBar->GetBottomAxis()->SetFontFactor(1.0);
  v.scaleBar->GetBottomAxis()->AdjustLabelsOff();
  v.scaleBar->GetBottomAxis()->SetNumberOfLabels(3);
  v.scaleBar->GetBottomAxis()->SetLabelFormat("%.0f mm");
  v.scaleBar->SetVisibility(false);
  v.scene->AddViewProp(v.scaleBar);
  vtkNew<vtkAnnotatedCubeActor> cube;  // patient LPS: +x left, +y posterior, +z superior
  cube->SetXPlusFaceText("L"), cube->SetXMinusFaceText("R");
  cube->SetYPlusFaceText("P"), cube->SetYMinusFaceText("A");
  cube->SetZPlusFaceText("S"), cube->SetZMinusFaceText("I");
  cube->SetFaceTextScale(0.6);
  // The letters' outlines are lines, which a software rasteriser draws at a
  // cost of 1-2 ms a frame: filled letters, light on a dark cube, read as
  // well without them (VTK's default faces and letters are both white).
  // The axes in the colours 3D Slicer gives them: left-right red,
  // anterior-posterior green, superior-inferior blue.
  cube->SetTextEdgesVisibility(0);
  cube->GetCubeProperty()->SetColor(0.22, 0.22, 0.25);
  cube->GetXPlusFaceProperty()->SetColor(1.0, 0.5, 0.5), cube->GetXMinusFaceProperty()->SetColor(1.0, 0.5, 0.5);
  cube->GetYPlusFaceProperty()->SetColor(0.5, 1.0, 0.5), cube->GetYMinusFaceProperty()->SetColor(0.5, 1.0, 0.5);
  cube->GetZPlusFaceProperty()->SetColor(0.55, 0.7, 1.0), cube->GetZMinusFaceProperty()->SetColor(0.55, 0.7, 1.0);
  v.orientation->SetOrientationMarker(cube);
  v.orientation->SetInteractor(v.window->GetInteractor());
  v.orientation->SetViewport(0.0, 0.78, 0.18, 1.0);
  v.orientation->SetCurrentRenderer(v.scene);
  v.dvrVolume->SetMapper(v.dvrMapper);
  v.dvrVolume->SetProperty(v.dvrProperty);
  v.dvrVolume->SetVisibility(false);
  v.dvrMapper->SetRequestedRenderModeToGPU();
  v.scene->AddVolume(v.dvrVolume);
  vtkNew<vtkInteractorStyleTrackballCamera> style;
  v.window->GetInteractor()->SetInteractorStyle(style);
  // Our frame follows VTK's camera: tell the owner whenever it moves.
  auto cb = vtkSmartPointer<vtkCallbackCommand>::New();
  cb->SetClientData(vtk_.get());
  cb->SetCallback([](vtkObject*, unsigned long, void* client, void*) {
    auto* self = static_cast<Vtk*>(client);
    if (!self->ours && self->moved) self->moved();
  });
  v.camera()->AddObserver(vtkCommand::ModifiedEvent, cb);
  // The render window takes its new size in its own resize event, after
  // the widgets' layout has run: a frame asked for before it would use the old size.
  auto resizedCb = vtkSmartPointer<vtkCallbackCommand>::New();
  resizedCb->SetClientData(vtk_.get());
  resizedCb->SetCallback([](vtkObject*, unsigned long, void* client, void*) {
    auto* self = static_cast<Vtk*>(client);
    if (self->resized) self->resized();
  });
  v.window->AddObserver(vtkCommand::WindowResizeEvent, resizedCb);
  // Once the widget has its GL context (its first frame on screen), draw
  // every kind of prop a study's frame shows: see warmUp().
  QObject::connect(v.view->embeddedOpenGLWindow(), &QOpenGLWindow::frameSwapped, &v.guard, [this] {
    if (!vtk_->warm) QTimer::singleShot(0, &vtk_->guard, [this] { warmUp(); });
  });
}

void ViewportScene::warmUp() {
  // A GL context compiles a program for each kind of prop the first time it
  // draws one; through llvmpipe the outline, image, text, colour bar, scale
  // bar and orientation cube of a study's first frame cost 30-60 ms on the
  // GUI thread. The empty viewport draws each once, hidden again before the
  // widget next paints, so that opening a study does not wait for them.
  Vtk& v = *vtk_;
  if (v.warm) return;
  v.warm = true;
  const bool hadStudy = v.outline->GetVisibility();
  if (v.colourBarKey.empty()) v.colourBarMap->AddRGBPoint(0, 0, 0, 0), v.colourBarMap->AddRGBPoint(1, 1, 1, 1);
  v.ours = true;
  if (!hadStudy) v.outlineSource->SetBounds(0, 1, 0, 1, 0, 1);
  const bool hadImage = v.image->GetVisibility();
  if (!hadStudy) {
    // The image at the window's size: the first texture of a frame's size
    // costs llvmpipe 6-9 ms more than the ones after it.
    const auto [w, h] = windowSize();
    v.imageData->SetDimensions(w, h, 1);
    v.imageData->SetSpacing(1, 1, 1);
    v.imageData->AllocateScalars(VTK_UNSIGNED_CHAR, 4);
    std::memset(v.imageData->GetScalarPointer(), 0, size_t(w) * size_t(h) * 4);
    v.imageData->Modified();
  }
  v.outline->SetVisibility(true);
  v.image->SetVisibility(true);
  v.colourBar->SetVisibility(true);
  v.scaleBar->SetVisibility(true);
  vtkRenderWindowInteractor* in = v.window->GetInteractor();
  in->EnableRenderOff();
  v.orientation->SetEnabled(1);
  v.orientation->InteractiveOff();
  in->EnableRenderOn();
  v.window->Render();
  if (!hadStudy) {
    v.outline->SetVisibility(false);
    v.colourBar->SetVisibility(false);
    v.scaleBar->SetVisibility(false);
    v.orientation->SetEnabled(0);
    v.image->SetVisibility(hadImage);
    if (v.colourBarKey.empty()) v.colourBarMap->RemoveAllPoints();
    v.window->Render();
  }
  v.ours = false;
}

ViewportScene::~ViewportScene() { vtk_->camera()->RemoveAllObservers(); }

QVTKOpenGLStereoWidget* ViewportScene::widget() const { return vtk_->view; }

void ViewportScene::setStudy(const render::VolumeGrid& grid) {
  Vtk& v = *vtk_;
  double lo[3] = {1e30, 1e30, 1e30}, hi[3] = {-1e30, -1e30, -1e30};
  for (int k = 0; k < 8; ++k)
    for (int r = 0; r < 3; ++r) {
      double p = grid.originMm[size_t(r)];
      for (int a = 0; a < 3; ++a) p += grid.direction[size_t(3 * r + a)] * (((k >> a) & 1) ? double(grid.size[size_t(a)] - 1) * grid.spacingMm[size_t(a)] : 0.0);
      lo[r] = std::min(lo[r], p), hi[r] = std::max(hi[r], p);
    }
  frame_ = QImage();
  v.ours = true;
  // Nothing of the study before stays on screen until this one's first frame.
  const bool showedOne = v.image->GetVisibility() || v.dvrVolume->GetVisibility();
  v.image->SetVisibility(false);
  v.dvrVolume->SetVisibility(false);
  v.outlineSource->SetBounds(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]);
  v.outline->SetVisibility(true);
  v.scene->ResetCamera(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]);
  v.colourBar->SetVisibility(true);
  v.scaleBar->SetVisibility(true);
  v.orientation->SetEnabled(1);
  // VTK 9.1's SetInteractive renders the window there and then (30-60 ms
  // through llvmpipe on the GUI thread); the frame shown next renders it anyway.
  vtkRenderWindowInteractor* in = v.window->GetInteractor();
  in->EnableRenderOff();
  v.orientation->InteractiveOff();
  in->EnableRenderOn();
  // VTK's own mapper renders in world space through the volume's matrix.
  vtkNew<vtkMatrix4x4> m;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) m->SetElement(r, c, grid.direction[size_t(3 * r + c)]);
    m->SetElement(r, 3, grid.originMm[size_t(r)]);
  }
  v.dvrVolume->SetUserMatrix(m);
  v.ours = false;
  // A frame of the study before was on screen: the empty box at once, not
  // that frame until this study's first.
  if (showedOne) v.window->Render();
}

std::array<int, 2> ViewportScene::windowSize() const {
  const int* sz = vtk_->window->GetSize();
  return {std::max(1, sz[0]), std::max(1, sz[1])};
}

render::Camera ViewportScene::camera(int divisor) const {
  Vtk& v = *vtk_;
  const auto [fullW, fullH] = windowSize();
  divisor = std::max(1, divisor);
  const int w = std::max(1, fullW / divisor), h = std::max(1, fullH / divisor);
  v.ours = true;
  v.scene->ResetCameraClippingRange();
  v.ours = false;
  render::Camera c;
  c.width = w, c.height = h;
  vtkMatrix4x4* view = v.camera()->GetViewTransformMatrix();
  vtkMatrix4x4* proj = v.camera()->GetProjectionTransformMatrix(double(w) / h, -1, 1);
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) c.view[size_t(4 * r + k)] = view->GetElement(r, k), c.projection[size_t(4 * r + k)] = proj->GetElement(r, k);
  return c;
}

void ViewportScene::setColourBar(const tf::TfDesign& design) {
  Vtk& v = *vtk_;
  std::string key = design.colour.text() + "|" + design.colourMap.name();
  for (const auto& p : design.colourMap.points())
    for (double c : p) key += "," + std::to_string(c);
  if (key == v.colourBarKey) return;
  v.colourBarKey = key;
  v.colourBarMap->RemoveAllPoints();
  for (const auto& p : design.colourMap.points()) v.colourBarMap->AddRGBPoint(p[0], p[1], p[2], p[3]);
  v.colourBar->SetTitle(design.colour.text().c_str());
}

void ViewportScene::showFrame(const render::ComposedFrame& f, int fullW, int fullH, const QString& overlay) {
  Vtk& v = *vtk_;
  const int w = f.width, h = f.height;
  v.dvrVolume->SetVisibility(false);
  v.image->SetVisibility(true);
  // The VTK image (rows bottom-up) in the background layer, as RGBA: a
  // software rasteriser takes four-byte texels as they are and converts
  // three-byte ones first. Its buffer stays while the frame's size does.
  const int* dims = v.imageData->GetDimensions();
  if (dims[0] != w || dims[1] != h) {
    v.imageData->SetDimensions(w, h, 1);
    v.imageData->AllocateScalars(VTK_UNSIGNED_CHAR, 4);
  }
  v.imageData->SetSpacing(double(fullW) / w, double(fullH) / h, 1);  // a half-resolution frame fills the viewport too
  auto* px = static_cast<unsigned char*>(v.imageData->GetScalarPointer());
  frame_ = QImage(f.rgb.data(), w, h, 3 * w, QImage::Format_RGB888).copy();
  for (int y = 0; y < h; ++y) {
    const unsigned char* src = f.rgb.data() + 3 * size_t(h - 1 - y) * size_t(w);
    unsigned char* dst = px + 4 * size_t(y) * size_t(w);
    for (int x = 0; x < w; ++x, src += 3, dst += 4) dst[0] = src[0], dst[1] = src[1], dst[2] = src[2], dst[3] = 255;
  }
  v.imageData->Modified();
  // A frame of the viewport's size lies texel on pixel, where nearest
  // sampling shows exactly what linear would, for less; a reduced preview
  // is interpolated.
  v.image->SetInterpolate(w < fullW || h < fullH);
  v.background->ResetCamera();
  vtkCamera* bc = v.background->GetActiveCamera();
  bc->ParallelProjectionOn();
  const double sx = double(fullW) / w, sy = double(fullH) / h;
  bc->SetFocalPoint(0.5 * (w - 1) * sx, 0.5 * (h - 1) * sy, 0);
  bc->SetPosition(0.5 * (w - 1) * sx, 0.5 * (h - 1) * sy, 1000);
  bc->SetViewUp(0, 1, 0);
  bc->SetParallelScale(0.5 * h * sy);
  v.background->ResetCameraClippingRange();
  v.overlay->SetInput(overlay.toUtf8().constData());
  v.window->Render();
}

void ViewportScene::showMessage(const QString& text) {
  // In place of a frame: none of another design or study stays beneath it.
  frame_ = QImage();
  vtk_->image->SetVisibility(false);
  vtk_->dvrVolume->SetVisibility(false);
  vtk_->overlay->SetInput(text.toUtf8().constData());
  vtk_->window->Render();
}

void ViewportScene::showStandardDvr(const std::vector<float>& intensity, const CineGeometry& g, const tf::TfDesign& design, const QString& overlay) {
  Vtk& v = *vtk_;
  v.dvrData = intensity;
  v.dvrImage->SetDimensions(int(g.size[0]), int(g.size[1]), int(g.size[2]));
  v.dvrImage->SetSpacing(g.spacingMm.data());
  v.dvrImage->SetOrigin(0, 0, 0);
  vtkNew<vtkFloatArray> arr;
  arr->SetArray(v.dvrData.data(), vtkIdType(v.dvrData.size()), 1);
  v.dvrImage->GetPointData()->SetScalars(arr);
  v.dvrMapper->SetInputData(v.dvrImage);
  vtkNew<vtkColorTransferFunction> ctf;
  for (const auto& p : design.colourMap.points()) ctf->AddRGBPoint(p[0], p[1], p[2], p[3]);
  vtkNew<vtkPiecewiseFunction> otf;
  for (const auto& p : design.curve.points()) otf->AddPoint(p.first, p.second);
  v.dvrProperty->SetColor(ctf);
  v.dvrProperty->SetScalarOpacity(otf);
  v.dvrProperty->SetInterpolationTypeToLinear();
  v.dvrProperty->SetScalarOpacityUnitDistance(1.0);
  v.dvrVolume->SetVisibility(true);
  v.image->SetVisibility(false);
  v.overlay->SetInput(overlay.toUtf8().constData());
  v.ours = true;
  v.scene->ResetCameraClippingRange();
  v.ours = false;
  v.window->Render();
}

SessionCamera ViewportScene::cameraState() const {
  SessionCamera s;
  vtkCamera* c = vtk_->camera();
  c->GetPosition(s.position.data()), c->GetFocalPoint(s.focalPoint.data()), c->GetViewUp(s.viewUp.data());
  s.viewAngle = c->GetViewAngle();
  return s;
}

void ViewportScene::setCameraState(const SessionCamera& s) {
  vtkCamera* c = vtk_->camera();
  vtk_->ours = true;
  c->SetPosition(s.position.data());
  c->SetFocalPoint(s.focalPoint.data());
  c->SetViewUp(s.viewUp.data());
  c->SetViewAngle(s.viewAngle);
  vtk_->ours = false;
}

void ViewportScene::copyCameraFrom(const ViewportScene& other) {
  vtk_->ours = true;
  vtk_->camera()->DeepCopy(other.vtk_->camera());
  vtk_->ours = false;
}

void ViewportScene::azimuth(double degrees) {
  vtk_->camera()->Azimuth(degrees);
  vtk_->camera()->OrthogonalizeViewUp();
}

void ViewportScene::resetCamera() { vtk_->scene->ResetCamera(); }

void ViewportScene::lookAlong(const std::array<double, 3>& centre, const std::array<double, 3>& look, const std::array<double, 3>& up) {
  vtkCamera* c = vtk_->camera();
  const double dist = c->GetDistance();
  c->SetFocalPoint(centre.data());
  c->SetPosition(centre[0] - dist * look[0], centre[1] - dist * look[1], centre[2] - dist * look[2]);
  c->SetViewUp(up.data());
}

std::array<double, 3> ViewportScene::viewDirection() const {
  std::array<double, 3> d{};
  vtk_->camera()->GetDirectionOfProjection(d.data());
  return d;
}

std::array<double, 3> ViewportScene::cameraPosition() const {
  std::array<double, 3> p{};
  vtk_->camera()->GetPosition(p.data());
  return p;
}

} // namespace motiontf::gui
