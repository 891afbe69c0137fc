#pragma once
// KITTI odometry sequence folder (docs/datasets.md "KITTI"): a rectified stereo pair in
// image_0/ image_1/ (or image_2/ image_3/, or image_l/ image_r/), calib.txt, optional times.txt
// and poses.txt. Depth comes later from stereo matching (ALGORITHMS.md §1).

#include <string>
#include <vector>

#include "io/dataset_reader.h"

namespace dg {

/// The rectified pair described by calib.txt. `left_index` is 0 for image_0/1 (and image_l/r,
/// P0 / P1) or 2 for image_2/3 (P2 / P3). Lines may carry "P0:" labels or not (then line k is
/// Pk). Intrinsics come from P_left, the baseline is B = (P_left[0,3] - P_right[0,3]) / fx
/// (ALGORITHMS.md §1: B = -P1[0,3] / P1[0,0] when P0[0,3] = 0). Width and height are left 0.
/// `left_offset_c0` (optional) receives the left camera's centre offset from camera 0 expressed
/// in camera 0 (zero for P0). Throws InputError(path, line) for missing or malformed matrices,
/// NaN / inf, a matrix that is not a rectified pinhole projection, or a baseline <= 0.
StereoRig ReadKittiCalibration(const std::string& path, int left_index,
                               Eigen::Vector3d* left_offset_c0 = nullptr);

class KittiReader final : public DatasetReader {
 public:
  /// Validates the folder, calib.txt, times.txt and the poses, and decodes the first pair.
  explicit KittiReader(const std::string& folder, const DatasetOptions& options = {});

  const DatasetInfo& Info() const override { return info_; }
  Frame Read(std::size_t index) const override;
  std::optional<Trajectory> Poses() const override { return poses_; }

 private:
  Frame Decode(std::size_t index) const;

  DatasetOptions options_;
  DatasetInfo info_;
  std::vector<std::string> left_paths_;
  std::vector<std::string> right_paths_;
  std::vector<TimeNs> times_ns_;
  std::optional<Trajectory> poses_;  // one per frame, t_ns = frame time
  Frame first_frame_;                // decoded at open time; Read(0) hands out a copy
};

}  // namespace dg
