#pragma once
// Microsoft 7-Scenes / tsdf-fusion folder (docs/datasets.md "7-Scenes"): frame-XXXXXX.color.jpg
// (or .png), frame-XXXXXX.depth.png (uint16 mm, 0 and 65535 invalid), frame-XXXXXX.pose.txt (4x4
// camera-to-world) and camera-intrinsics.txt (3x3 K).

#include <string>
#include <vector>

#include "io/dataset_reader.h"

namespace dg {

/// Reads a 4x4 camera-to-world matrix written as 4 lines of 4 numbers. Throws InputError(path,
/// line) for a malformed line, NaN / inf, a last row other than 0 0 0 1 (within 1e-6) or a
/// rotation that is not orthonormal within `rotation_tolerance`.
Pose ReadPoseMatrix4x4File(const std::string& path, double rotation_tolerance = kRotationTolerance);

/// Reads a 3x3 intrinsic matrix K (3 lines of 3 numbers, no skew, last row 0 0 1). Width and
/// height are left 0. Throws InputError(path, line) when malformed.
Camera ReadIntrinsicMatrix3x3File(const std::string& path);

class SevenScenesReader final : public DatasetReader {
 public:
  /// Validates the frame numbering, every pose file and the intrinsics, and decodes frame 0.
  explicit SevenScenesReader(const std::string& folder, const DatasetOptions& options = {});

  const DatasetInfo& Info() const override { return info_; }
  Frame Read(std::size_t index) const override;
  std::optional<Trajectory> Poses() const override { return poses_; }

 private:
  // Decodes frame `index`; `raw_depth`, when given, is its already decoded depth file.
  Frame Decode(std::size_t index, cv::Mat raw_depth = cv::Mat()) const;

  DatasetOptions options_;
  DatasetInfo info_;
  std::vector<std::string> depth_paths_;
  std::vector<std::string> color_paths_;  // empty when the folder has no colour images
  Trajectory poses_;
  Frame first_frame_;
};

}  // namespace dg
