#pragma once
// Sparse stereo: left ORB keypoints matched along the rows of a rectified pair (descriptor
// distance, disparity range, then sub-pixel refinement of the right column by SAD block matching
// with a parabola fit), and 3-D points in the left camera (z = fx B / d, ALGORITHMS.md §1). RGB-D:
// the depth image gives z and a virtual right column u_r = u_l - fx B_v / z.

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <vector>

#include "core/camera.h"
#include "tracking/features.h"

namespace dg::tracking {

struct StereoMatchOptions {
  /// Accepted disparity range, pixels (d = u_left - u_right).
  double min_disparity_px = 1.0;
  double max_disparity_px = 160.0;
  /// Max row difference of a candidate, pixels, multiplied by the keypoint's pyramid scale.
  double max_row_difference_px = 2.0;
  /// Max Hamming distance of a stereo match (of 256 bits).
  int max_descriptor_distance = 80;
  /// Best / second-best distance must be below this ratio (candidates > 2 px apart).
  double ratio = 0.9;
  /// Sub-pixel refinement: SAD window half size and search half range, pixels (0 = off).
  int refine_window_half_px = 5;
  int refine_search_px = 3;
  /// Refinement moving the match more than this is rejected as a bad match, pixels.
  double max_refine_shift_px = 2.0;
  /// Points farther than this are dropped, metres (0 = keep all).
  double max_depth_m = 0.0;
  /// Measured minus true disparity of the rectified pair, pixels: subtracted from every match
  /// (and its right column moved by it). A rig whose rectification leaves the right image shifted
  /// along the rows (a yaw error between the cameras of this many pixels over fx) has a
  /// disparity error that is the same at every depth, so the depth error grows as z^2 and far
  /// points bias the scale of the motion (docs/tracking.md "Far-field stereo").
  double disparity_offset_px = 0.0;

  void Check() const;
};

/// Per left keypoint: the right column (NaN when unmatched) and the 3-D point in the left camera
/// (NaN when unmatched).
struct StereoPoints {
  std::vector<double> u_right;       ///< pixels; NaN = no stereo match
  std::vector<Eigen::Vector3d> p_c;  ///< left camera frame, metres
  std::size_t matched = 0;           ///< count of finite entries
};

/// Matches left to right keypoints of a rectified pair (docs/frames.md: the right camera at
/// +B along x, so u_right = u_left - d). `left` / `right` are the full-resolution grey images.
StereoPoints MatchStereo(const Features& left_features, const Features& right_features,
                         const cv::Mat& left, const cv::Mat& right, const StereoRig& rig,
                         const StereoMatchOptions& options);

/// RGB-D: z from `depth` (CV_32FC1 metres, NaN invalid) at the rounded keypoint; the virtual right
/// column u_r = u - fx B_v / z with `virtual_baseline_m` (so that the pose cost has one form).
StereoPoints PointsFromDepth(const Features& features, const cv::Mat& depth, const Camera& camera,
                             double virtual_baseline_m, double min_depth_m, double max_depth_m);

/// Sub-pixel right column: SAD of a (2h+1)^2 window around (u_left, v) in `left` against the
/// right image at integer columns round(u_right0) +- search, then a parabola through the minimum
/// and its neighbours. Returns NaN when the window leaves an image or the minimum is at the edge.
double RefineRightColumn(const cv::Mat& left, const cv::Mat& right, double u_left, double v,
                         double u_right0, int window_half_px, int search_px);

}  // namespace dg::tracking
