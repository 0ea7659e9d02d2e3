#pragma once
// A picture of a window as it is seen, its viewports included. QWidget::grab
// paints the widgets but not the GL surfaces VTK draws into (each viewport
// is a native GL window in a container), which come out in the window's
// background colour; here each visible viewport's own framebuffer (the
// composed frame with its overlays) is drawn in at its place.
#include <QImage>

class QWidget;

namespace motiontf::gui {

QImage grabWindow(QWidget& window);

} // namespace motiontf::gui
