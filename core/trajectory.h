#pragma once
// A time-stamped sequence of camera-to-world poses.

#include <Eigen/StdVector>
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "core/pose.h"
#include "core/time.h"

namespace dg {

struct StampedPose {
  TimeNs t_ns = 0;
  Pose T_w_c = Pose::Identity();
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
};

class Trajectory {
 public:
  void Add(TimeNs t_ns, const Pose& T_w_c) { poses_.push_back({t_ns, T_w_c}); }
  std::size_t size() const { return poses_.size(); }
  bool empty() const { return poses_.empty(); }
  const StampedPose& operator[](std::size_t i) const { return poses_[i]; }
  StampedPose& operator[](std::size_t i) { return poses_[i]; }
  const std::vector<StampedPose, Eigen::aligned_allocator<StampedPose>>& poses() const {
    return poses_;
  }

  /// Index of the pose nearest in time to `t_ns` if it is within `tolerance_ns`. Requires the
  /// timestamps to be sorted (see CheckStrictlyIncreasing).
  std::optional<std::size_t> Nearest(TimeNs t_ns, TimeNs tolerance_ns) const;

  /// Throws InputError naming `file` and the 1-based entry when timestamps are not strictly
  /// increasing (duplicates included). `line_of_entry` maps an entry index to its file line;
  /// when empty, entry i is reported as line i + 1.
  void CheckStrictlyIncreasing(const std::string& file,
                               const std::vector<int>& line_of_entry = {}) const;

  /// Path length in metres (sum of translation differences).
  double LengthM() const;

 private:
  std::vector<StampedPose, Eigen::aligned_allocator<StampedPose>> poses_;
};

}  // namespace dg
