#pragma once
// A per-frame estimate of the depth noise of a depth image (docs/mapping.md "RFusion: lambda
// follows the noise"; ALGORITHMS.md §5 "tie it to the measurement variance").
//
// On a plane, inverse depth is an affine function of the pixel coordinates, so its second
// difference along a row or column, (1/z_{u-1} - 2/z_u + 1/z_{u+1}), vanishes; on smooth surfaces
// it is small. With independent depth noise sigma_z per pixel, e = z_u^2 times that second
// difference has standard deviation sqrt(6) sigma_z at the pixel's own depth. Depth edges and
// creases give large |e| on a few pixels, so the estimate is robust: the root mean square of the
// smallest `kept_fraction` of |e| over the image, divided by what that trimmed RMS is for a
// Gaussian of unit sigma, and by sqrt(6). It pools the noise over the pixels the frame
// integrates, at their depths.

#include <cstddef>
#include <opencv2/core/mat.hpp>

namespace dg::mapping {

struct DepthNoiseEstimateOptions {
  double min_depth_m = 0.1;    ///< depths below are invalid, metres
  double max_depth_m = 10.0;   ///< depths above are invalid, metres
  double kept_fraction = 0.8;  ///< share of the smallest |e| kept by the trimmed RMS, (0, 1]
  int pixel_stride = 2;        ///< use every n-th row and column as stencil centres (>= 1)
  void Check() const;          ///< throws InputError naming the key
};

struct DepthNoiseEstimate {
  double sigma_m = 0.0;     ///< estimated depth noise sigma, metres (0 with no samples)
  std::size_t samples = 0;  ///< second differences used
};

/// depth_m: CV_32FC1, metres, NaN / 0 / outside [min, max] invalid. Runs in O(pixels / stride^2).
DepthNoiseEstimate EstimateDepthNoise(const cv::Mat& depth_m,
                                      const DepthNoiseEstimateOptions& options);

/// The truncation distance mu for depth noise sigma_m **[choice]** (docs/mapping.md "Truncation
/// from the noise"): max(min_voxels, noise_sigmas * sigma_m / voxel) voxels, so that the band
/// holds the noise (ALGORITHMS.md §2, §5: noise beyond mu is clamped and no prior acts on it).
/// Defaults 4 voxels and 6 sigma: the noise-room truncation sweep (docs/experiments.md) had
/// clean and Kinect depth best at 4 voxels and stereo noise (1.4 voxels median) at 12.
double TruncationForNoise(double sigma_m, double voxel_size_m, double min_voxels = 4.0,
                          double noise_sigmas = 6.0);

}  // namespace dg::mapping
