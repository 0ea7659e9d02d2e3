#include "WindowGrab.h"

#include <QVTKOpenGLStereoWidget.h>

#include <QPainter>
#include <QWidget>

namespace motiontf::gui {

QImage grabWindow(QWidget& window) {
  QImage shot = window.grab().toImage();  // in device pixels, with the window's device pixel ratio
  QPainter painter(&shot);                // in the window's logical coordinates
  for (QVTKOpenGLStereoWidget* view : window.findChildren<QVTKOpenGLStereoWidget*>()) {
    if (!view->isVisibleTo(&window) || view->width() <= 0 || view->height() <= 0) continue;
    const QImage framebuffer = view->grabFramebuffer();
    if (framebuffer.isNull()) continue;
    painter.drawImage(QRect(view->mapTo(&window, QPoint(0, 0)), view->size()), framebuffer);
  }
  return shot;
}

} // namespace motiontf::gui
