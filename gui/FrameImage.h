#pragma once
// A ray-cast colour buffer (premultiplied RGBA over black, rows bottom-up) as
// an RGB QImage (top row first): what the viewer shows and the tools save.
#include <QImage>

#include <vector>

namespace motiontf::gui {

QImage frameToImage(const std::vector<float>& rgba, int width, int height);

} // namespace motiontf::gui
