#include "mapping/depth_noise.h"

#include <algorithm>
#include <boost/math/distributions/normal.hpp>
#include <cmath>
#include <vector>

#include "core/error.h"

namespace dg::mapping {

namespace {

// RMS of a unit Gaussian over the smallest `fraction` of |x|: with q the fraction's quantile of
// |x| (Phi(q) = (1 + fraction) / 2), E[x^2 | |x| <= q] = 1 - 2 q phi(q) / fraction.
double TrimmedGaussianRms(double fraction) {
  if (fraction >= 1.0) return 1.0;
  const boost::math::normal unit;
  const double q = boost::math::quantile(unit, 0.5 * (1.0 + fraction));
  return std::sqrt(1.0 - 2.0 * q * boost::math::pdf(unit, q) / fraction);
}

}  // namespace

void DepthNoiseEstimateOptions::Check() const {
  auto fail = [](const char* key, const char* want, double value) {
    throw InputError(ErrorContext{"", 0, key},
                     std::string("must be ") + want + ", got " + std::to_string(value));
  };
  if (!(min_depth_m >= 0.0)) fail("min_depth_m", ">= 0", min_depth_m);
  if (!(max_depth_m > min_depth_m)) fail("max_depth_m", "> min_depth_m", max_depth_m);
  if (!(kept_fraction > 0.0 && kept_fraction <= 1.0)) {
    fail("kept_fraction", "in (0, 1]", kept_fraction);
  }
  if (pixel_stride < 1) fail("pixel_stride", ">= 1", pixel_stride);
}

DepthNoiseEstimate EstimateDepthNoise(const cv::Mat& depth_m,
                                      const DepthNoiseEstimateOptions& options) {
  options.Check();
  if (depth_m.type() != CV_32FC1) {
    throw InputError(ErrorContext{"", 0, "depth"}, "must be CV_32FC1 metres");
  }
  const float lo = static_cast<float>(options.min_depth_m);
  const float hi = static_cast<float>(options.max_depth_m);
  // Inverse depth, 0 = invalid.
  auto inv = [&](int r, int c) {
    const float z = depth_m.at<float>(r, c);
    return (z >= lo && z <= hi) ? 1.0f / z : 0.0f;
  };
  std::vector<float> e;
  e.reserve(
      static_cast<std::size_t>(depth_m.total() / (options.pixel_stride * options.pixel_stride)) *
      2);
  for (int r = 1; r + 1 < depth_m.rows; r += options.pixel_stride) {
    for (int c = 1; c + 1 < depth_m.cols; c += options.pixel_stride) {
      const float m = inv(r, c);
      if (m == 0.0f) continue;
      const float z2 = 1.0f / (m * m);
      const float left = inv(r, c - 1), right = inv(r, c + 1);
      if (left != 0.0f && right != 0.0f) e.push_back(std::abs(left - 2.0f * m + right) * z2);
      const float up = inv(r - 1, c), down = inv(r + 1, c);
      if (up != 0.0f && down != 0.0f) e.push_back(std::abs(up - 2.0f * m + down) * z2);
    }
  }
  DepthNoiseEstimate estimate;
  if (e.empty()) return estimate;
  const std::size_t kept = std::max<std::size_t>(
      1,
      static_cast<std::size_t>(std::floor(options.kept_fraction * static_cast<double>(e.size()))));
  std::nth_element(e.begin(), e.begin() + static_cast<std::ptrdiff_t>(kept - 1), e.end());
  double sum_sq = 0.0;
  for (std::size_t i = 0; i < kept; ++i) sum_sq += static_cast<double>(e[i]) * e[i];
  const double rms = std::sqrt(sum_sq / static_cast<double>(kept));
  estimate.sigma_m = rms / (TrimmedGaussianRms(options.kept_fraction) * std::sqrt(6.0));
  estimate.samples = e.size();
  return estimate;
}

double TruncationForNoise(double sigma_m, double voxel_size_m, double min_voxels,
                          double noise_sigmas) {
  return voxel_size_m * std::max(min_voxels, noise_sigmas * sigma_m / voxel_size_m);
}

}  // namespace dg::mapping
