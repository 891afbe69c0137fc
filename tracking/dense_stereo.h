#pragma once
// Dense depth for fusion from a rectified pair (issue 5): OpenCV StereoSGBM, a left-right
// consistency check (the right disparity from the mirrored pair), OpenCV's speckle filter, and an
// optional reduced resolution. Depth z = fx B / d (ALGORITHMS.md §1), NaN where invalid
// (docs/frames.md).

#include <opencv2/core/mat.hpp>

#include "core/camera.h"

namespace dg::tracking {

struct DenseStereoOptions {
  /// Disparity search range at full resolution, pixels (rounded up to a multiple of 16 after the
  /// downscale).
  int max_disparity_px = 128;
  /// SGBM matching block edge (odd), pixels at the working resolution.
  int block_size_px = 5;
  /// Working resolution = full / downscale (1 = full, 2 = half, ...); disparities are returned
  /// at full resolution (upsampled nearest, values multiplied by downscale).
  int downscale = 1;
  /// SGBM uniqueness margin, percent.
  int uniqueness_ratio = 10;
  /// Left-right check: |d_left(u) - d_right(u - d_left(u))| above this is invalid, pixels at the
  /// working resolution (< 0 = no check).
  double lr_max_difference_px = 1.0;
  /// Speckle filter: blobs smaller than this many pixels whose disparity varies by at most
  /// `speckle_range_px` are removed (0 = off).
  int speckle_window_px = 100;
  int speckle_range_px = 2;
  /// Measured minus true disparity of the rig, pixels (full resolution): subtracted from every
  /// valid disparity; one that falls to 0 or below becomes invalid. The same calibration value as
  /// StereoMatchOptions::disparity_offset_px: a constant disparity error makes depth wrong by
  /// z^2 / (fB) times it, which the far half of a fused map would keep.
  double disparity_offset_px = 0.0;

  void Check() const;
};

/// Left disparity (CV_32FC1, pixels at full resolution, NaN = invalid) of a rectified pair of
/// CV_8UC1 images of equal size.
cv::Mat ComputeDisparity(const cv::Mat& left, const cv::Mat& right,
                         const DenseStereoOptions& options);

/// Depth (CV_32FC1 metres, NaN = invalid) from a left disparity map: z = fx B / d.
cv::Mat DisparityToDepth(const cv::Mat& disparity, const StereoRig& rig);

}  // namespace dg::tracking
