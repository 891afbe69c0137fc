#pragma once
// One sensor frame as a reader yields it (DESIGN.md "One frame's path", step 1).

#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>

#include "core/ids.h"
#include "core/pose.h"
#include "core/time.h"

namespace dg {

struct Frame {
  FrameId id;                 ///< 0-based index in the sequence
  TimeNs t_ns = 0;            ///< capture time, ns
  cv::Mat gray;               ///< CV_8UC1, left image for stereo; empty if absent
  cv::Mat gray_right;         ///< CV_8UC1, right image of a rectified pair; empty if not stereo
  cv::Mat color;              ///< CV_8UC3 BGR; empty if absent
  cv::Mat depth;              ///< CV_32FC1 metric depth in metres, NaN = invalid; empty if absent
  std::optional<Pose> T_w_c;  ///< pose supplied by the dataset (camera to world), if any
  std::string source;         ///< path of the main image file, for error messages

  bool HasDepth() const { return !depth.empty(); }
  bool IsStereo() const { return !gray.empty() && !gray_right.empty(); }
};

}  // namespace dg
