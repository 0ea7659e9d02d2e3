#include "FrameImage.h"

#include <algorithm>
#include <cmath>

namespace motiontf::gui {

QImage frameToImage(const std::vector<float>& rgba, int w, int h) {
  QImage img(w, h, QImage::Format_RGB888);
  for (int y = 0; y < h; ++y) {
    uchar* line = img.scanLine(h - 1 - y);
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        line[3 * x + c] = static_cast<uchar>(std::lround(255.0f * std::clamp(rgba[4 * size_t(y * w + x) + size_t(c)], 0.0f, 1.0f)));
  }
  return img;
}

} // namespace motiontf::gui
