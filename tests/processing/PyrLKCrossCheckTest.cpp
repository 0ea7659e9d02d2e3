// A peer no one here wrote: on a real 2D pair (one Sunnybrook slice, two
// consecutive phases, nz = 1), our dense flow sampled at corner points agrees
// with OpenCV's sparse pyramidal Lucas-Kanade (cv::calcOpticalFlowPyrLK).
#include "CineLoader.h"
#include "LucasKanade3D.h"
#include "MotionEstimation.h"
#include "TestData.h"

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

using namespace motiontf;

TEST(PyrLKCrossCheck, RealSunnybrookSliceAtCorners) {
  const auto dir = test::sunnybrook("SCD0000101");
  MOTIONTF_REQUIRE_PATH(dir);
  Cine4D cine = dicom::loadCineFromPath(dir);
  const auto& g = cine.geometry();
  const size_t z = 6, t = 3, nx = g.size[0], ny = g.size[1];
  const auto scale = flow::robustScale(cine);
  flow::Volume I, J;
  I.size = J.size = {nx, ny, 1};
  I.spacingMm = J.spacingMm = g.spacingMm;
  for (size_t i = 0; i < nx * ny; ++i) {
    I.data.push_back(float((cine.phase(t)[z * nx * ny + i] - scale.low) / (scale.high - scale.low)));
    J.data.push_back(float((cine.phase(t + 1)[z * nx * ny + i] - scale.low) / (scale.high - scale.low)));
  }
  flow::FlowParams p;
  p.windowVoxels = {13, 13, 1};
  const auto ours = flow::lucasKanade3D(I, J, p);

  cv::Mat a(int(ny), int(nx), CV_32F, I.data.data()), b(int(ny), int(nx), CV_32F, J.data.data());
  cv::Mat a8, b8;
  a.convertTo(a8, CV_8U, 255.0);
  b.convertTo(b8, CV_8U, 255.0);
  std::vector<cv::Point2f> corners, tracked;
  cv::goodFeaturesToTrack(a8, corners, 200, 0.05, 5.0);
  ASSERT_GT(corners.size(), 30u);
  std::vector<unsigned char> status;
  std::vector<float> err;
  cv::calcOpticalFlowPyrLK(a8, b8, corners, tracked, status, err, cv::Size(13, 13), 2,
                           cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.001));
  // At corners that move (OpenCV's motion over 0.3 px): most corners of a
  // slice sit in still tissue, where any flow that stays near 0, an all-zero
  // field included, would agree. There a zero field must disagree.
  std::vector<double> diff, zero;
  for (size_t k = 0; k < corners.size(); ++k) {
    if (!status[k]) continue;
    const int x = int(std::lround(corners[k].x)), y = int(std::lround(corners[k].y));
    if (x < 8 || y < 8 || x >= int(nx) - 8 || y >= int(ny) - 8) continue;
    const size_t i = size_t(y) * nx + size_t(x);
    if (ours.confidence[i] <= 0) continue;
    // Ours in mm at the voxel nearest the corner; OpenCV in pixels at the sub-pixel corner.
    const double ux = ours.displacementMm[3 * i] / g.spacingMm[0], uy = ours.displacementMm[3 * i + 1] / g.spacingMm[1];
    const double cx = tracked[k].x - corners[k].x, cy = tracked[k].y - corners[k].y;
    if (std::hypot(cx, cy) <= 0.3) continue;
    diff.push_back(std::hypot(ux - cx, uy - cy));
    zero.push_back(std::hypot(cx, cy));
  }
  ASSERT_GT(diff.size(), 20u);
  std::sort(diff.begin(), diff.end());
  std::sort(zero.begin(), zero.end());
  const double median = diff[diff.size() / 2], zeroMedian = zero[zero.size() / 2];
  std::printf("PyrLK cross-check: %zu moving corners, |ours - OpenCV| median %.3f px, 75th %.3f px; a zero field's median %.3f px\n", diff.size(), median,
              diff[diff.size() * 3 / 4], zeroMedian);
  EXPECT_LT(median, 0.1);
  EXPECT_LT(median, 0.3 * zeroMedian);
}
