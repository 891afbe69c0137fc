#include "tracking/dense_stereo.h"

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace dg::tracking {

void DenseStereoOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (max_disparity_px < 16) fail("dense.max_disparity_px", "must be >= 16");
  if (block_size_px < 1 || block_size_px % 2 == 0) fail("dense.block_size_px", "must be odd, >= 1");
  if (downscale < 1 || downscale > 8) fail("dense.downscale", "must be 1..8");
  if (uniqueness_ratio < 0 || uniqueness_ratio > 100)
    fail("dense.uniqueness_ratio", "must be 0..100");
  if (speckle_window_px < 0) fail("dense.speckle_window_px", "must be >= 0");
  if (speckle_range_px < 0) fail("dense.speckle_range_px", "must be >= 0");
  if (!std::isfinite(disparity_offset_px) || std::abs(disparity_offset_px) > 10.0)
    fail("dense.disparity_offset_px", "must be within [-10, 10]");
}

namespace {

// SGBM disparity as CV_16S (16 x pixels), invalid < 0.
cv::Mat Sgbm(const cv::Mat& left, const cv::Mat& right, int num_disparities,
             const DenseStereoOptions& o) {
  const int b = o.block_size_px;
  cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(
      0, num_disparities, b, 8 * b * b, 32 * b * b, /*disp12MaxDiff=*/-1, /*preFilterCap=*/63,
      o.uniqueness_ratio, /*speckleWindowSize=*/0, /*speckleRange=*/0, cv::StereoSGBM::MODE_SGBM);
  cv::Mat d;
  sgbm->compute(left, right, d);
  return d;
}

}  // namespace

cv::Mat ComputeDisparity(const cv::Mat& left_full, const cv::Mat& right_full,
                         const DenseStereoOptions& o) {
  o.Check();
  CV_Assert(left_full.type() == CV_8UC1 && right_full.type() == CV_8UC1 &&
            left_full.size() == right_full.size());
  cv::Mat left = left_full, right = right_full;
  if (o.downscale > 1) {
    cv::resize(left_full, left, cv::Size(), 1.0 / o.downscale, 1.0 / o.downscale, cv::INTER_AREA);
    cv::resize(right_full, right, cv::Size(), 1.0 / o.downscale, 1.0 / o.downscale, cv::INTER_AREA);
  }
  const int num = ((o.max_disparity_px + o.downscale - 1) / o.downscale + 15) / 16 * 16;
  cv::Mat d16 = Sgbm(left, right, num, o);
  if (o.speckle_window_px > 0) {
    cv::filterSpeckles(d16, -16, o.speckle_window_px / (o.downscale * o.downscale),
                       16 * o.speckle_range_px);
  }
  cv::Mat disp(left.size(), CV_32FC1);
  for (int v = 0; v < disp.rows; ++v) {
    const short* s = d16.ptr<short>(v);
    float* d = disp.ptr<float>(v);
    for (int u = 0; u < disp.cols; ++u) d[u] = s[u] > 0 ? s[u] / 16.0f : NAN;
  }
  if (o.lr_max_difference_px >= 0.0) {
    // Right disparity from the mirrored pair: flip(right) is a left image for flip(left).
    cv::Mat lf, rf;
    cv::flip(left, lf, 1);
    cv::flip(right, rf, 1);
    cv::Mat r16f = Sgbm(rf, lf, num, o), r16;
    cv::flip(r16f, r16, 1);
    for (int v = 0; v < disp.rows; ++v) {
      float* d = disp.ptr<float>(v);
      const short* r = r16.ptr<short>(v);
      for (int u = 0; u < disp.cols; ++u) {
        if (!std::isfinite(d[u])) continue;
        const int ur = static_cast<int>(std::lround(u - d[u]));
        if (ur < 0 || r[ur] <= 0 || std::abs(r[ur] / 16.0 - d[u]) > o.lr_max_difference_px) {
          d[u] = NAN;
        }
      }
    }
  }
  cv::Mat out = disp;
  if (o.downscale > 1) {
    cv::resize(disp, out, left_full.size(), 0, 0, cv::INTER_NEAREST);
    out *= static_cast<double>(o.downscale);
  }
  if (o.disparity_offset_px != 0.0) {
    const auto offset = static_cast<float>(o.disparity_offset_px);
    for (int v = 0; v < out.rows; ++v) {
      float* d = out.ptr<float>(v);
      for (int u = 0; u < out.cols; ++u) {
        if (!std::isfinite(d[u])) continue;
        d[u] -= offset;
        if (!(d[u] > 0.0f)) d[u] = NAN;
      }
    }
  }
  return out;
}

cv::Mat DisparityToDepth(const cv::Mat& disparity, const StereoRig& rig) {
  CV_Assert(disparity.type() == CV_32FC1);
  cv::Mat depth(disparity.size(), CV_32FC1);
  const double fb = rig.left.fx * rig.baseline_m;
  for (int v = 0; v < depth.rows; ++v) {
    const float* d = disparity.ptr<float>(v);
    float* z = depth.ptr<float>(v);
    for (int u = 0; u < depth.cols; ++u)
      z[u] = std::isfinite(d[u]) && d[u] > 0.0f ? static_cast<float>(fb / d[u]) : NAN;
  }
  return depth;
}

}  // namespace dg::tracking
