#pragma once
// The features a keyframe keeps for place recognition and loop verification (issue 6): the left
// image's keypoints and ORB descriptors, each with its 3-D point in the keyframe's camera frame
// when stereo / depth gave one, and the landmark it was associated with, if any.

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>
#include <vector>

#include "core/ids.h"

namespace dg::tracking {

struct KeyframeFeatures {
  std::vector<cv::KeyPoint> keypoints;  ///< left image, pixels (octave = pyramid level)
  cv::Mat descriptors;                  ///< CV_8UC1, one 32-byte ORB row per keypoint
  /// 3-D point per keypoint in the keyframe's camera frame, metres; NaN when it has none.
  std::vector<Eigen::Vector3d> points_c;
  /// Landmark per keypoint; invalid (default-constructed) when it has none.
  std::vector<LandmarkId> landmarks;

  std::size_t size() const { return keypoints.size(); }
  bool empty() const { return keypoints.empty(); }
};

}  // namespace dg::tracking
