#pragma once
// A ray-cast colour buffer (premultiplied RGBA floats, rows bottom-up) as an
// OpenCV BGR image (rows top-down), for the benchmarks' pictures.
#include <opencv2/core.hpp>

#include <algorithm>
#include <cstddef>
#include <vector>

namespace motiontf::bench {

inline cv::Mat toImage(const std::vector<float>& rgba, int w, int h) {
  cv::Mat m(h, w, CV_8UC3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        m.at<cv::Vec3b>(h - 1 - y, x)[2 - c] = cv::saturate_cast<uchar>(255.0f * std::clamp(rgba[4 * std::size_t(y * w + x) + std::size_t(c)], 0.0f, 1.0f));
  return m;
}

} // namespace motiontf::bench
