#include "FlowPeers.h"

#include <itkDiffeomorphicDemonsRegistrationFilter.h>
#include <itkImage.h>
#include <itkVector.h>
#include <opencv2/core.hpp>
#include <opencv2/video/tracking.hpp>

#include <algorithm>

namespace motiontf::bench {
namespace {

using Img = itk::Image<float, 3>;
using Field = itk::Image<itk::Vector<float, 3>, 3>;

Img::Pointer toItk(const flow::Volume& v) {
  auto img = Img::New();
  Img::SizeType s;
  Img::SpacingType sp;
  for (int d = 0; d < 3; ++d) s[d] = v.size[size_t(d)], sp[d] = v.spacingMm[size_t(d)];
  img->SetRegions(Img::RegionType(s));
  img->SetSpacing(sp);
  img->Allocate();
  std::copy(v.data.begin(), v.data.end(), img->GetBufferPointer());
  return img;
}

cv::Mat slice8(const flow::Volume& v, size_t z) {
  cv::Mat m(int(v.size[1]), int(v.size[0]), CV_8UC1);
  const float* src = v.data.data() + z * v.size[0] * v.size[1];
  for (int y = 0; y < m.rows; ++y)
    for (int x = 0; x < m.cols; ++x) m.at<unsigned char>(y, x) = (unsigned char)std::clamp(src[size_t(y) * v.size[0] + size_t(x)] * 255.0f + 0.5f, 0.0f, 255.0f);
  return m;
}

template <typename FlowFn>
std::vector<float> perSlice(const flow::Volume& I, const flow::Volume& J, FlowFn fn) {
  std::vector<float> out(3 * I.count(), 0.0f);
  for (size_t z = 0; z < I.size[2]; ++z) {
    cv::Mat a = slice8(I, z), b = slice8(J, z), f;
    fn(a, b, f);
    for (int y = 0; y < f.rows; ++y)
      for (int x = 0; x < f.cols; ++x) {
        const auto p = f.at<cv::Point2f>(y, x);
        const size_t i = (z * I.size[1] + size_t(y)) * I.size[0] + size_t(x);
        out[3 * i] = p.x * float(I.spacingMm[0]);
        out[3 * i + 1] = p.y * float(I.spacingMm[1]);
      }
  }
  return out;
}

} // namespace

std::vector<float> itkDiffeomorphicDemons(const flow::Volume& I, const flow::Volume& J, int iterations, double sigmaVoxels) {
  using Demons = itk::DiffeomorphicDemonsRegistrationFilter<Img, Img, Field>;
  auto demons = Demons::New();
  demons->SetFixedImage(toItk(I));
  demons->SetMovingImage(toItk(J));
  demons->SetNumberOfIterations(iterations);
  demons->SetStandardDeviations(sigmaVoxels);
  demons->SetUseImageSpacing(true);
  demons->Update();
  const Field* f = demons->GetOutput();
  std::vector<float> out(3 * I.count());
  for (size_t i = 0; i < I.count(); ++i)
    for (int k = 0; k < 3; ++k) out[3 * i + size_t(k)] = f->GetBufferPointer()[i][k];
  return out;
}

std::vector<float> opencvFarnebackPerSlice(const flow::Volume& I, const flow::Volume& J) {
  return perSlice(I, J, [](const cv::Mat& a, const cv::Mat& b, cv::Mat& f) { cv::calcOpticalFlowFarneback(a, b, f, 0.5, 3, 15, 3, 5, 1.2, 0); });
}

std::vector<float> opencvDisPerSlice(const flow::Volume& I, const flow::Volume& J) {
  auto dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
  return perSlice(I, J, [&](const cv::Mat& a, const cv::Mat& b, cv::Mat& f) { dis->calc(a, b, f); });
}

} // namespace motiontf::bench
