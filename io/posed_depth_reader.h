#pragma once
// Posed-depth datasets (IPS-like sensors that supply depth, colour and a pose per frame),
// described by a YAML manifest (docs/datasets.md "Posed depth"). Depth encodings of
// ALGORITHMS.md §1: linear, inverse, disparity, kinect_raw, float32.

#include <string>
#include <vector>

#include "io/dataset_reader.h"
#include "io/image_io.h"
#include "io/trajectory_io.h"

namespace dg {

/// The manifest's content, paths resolved against the manifest's folder.
struct PosedDepthManifest {
  std::string manifest_path;
  std::string depth_dir;   ///< required
  std::string color_dir;   ///< optional; empty when absent
  Camera camera;           ///< required `intrinsics`
  std::string poses_path;  ///< required: a file, or a folder for matrix4x4_per_file
  /// tum | kitti | kitti_stamped | euroc | matrix4x4_per_file | auto (default: auto = detect)
  std::string pose_format = "auto";
  bool poses_are_world_to_camera = false;  ///< `pose_convention: world_to_camera`
  DepthDecoding depth;                 ///< depth_encoding, depth_scale, baseline_m, invalid_values
  std::string timestamps_path;         ///< optional times file (seconds per line)
  double frame_period_s = 1.0 / 30.0;  ///< used when nothing gives timestamps
};

/// Parses and checks a manifest. Throws InputError(manifest, line, key) for YAML syntax errors, an
/// unknown key (named), a missing required key (named), a value of the wrong type or range, and
/// keys that do not apply to the chosen depth encoding.
PosedDepthManifest ReadPosedDepthManifest(const std::string& manifest_path);

/// The manifest of `path`: the path itself when it names a .yaml / .yml file, else
/// `posed_depth.yaml` or `manifest.yaml` inside the folder; "" when there is none.
std::string FindPosedDepthManifest(const std::string& path);

class PosedDepthReader final : public DatasetReader {
 public:
  /// `path`: the manifest, or a folder holding posed_depth.yaml / manifest.yaml. Validates the
  /// manifest, the image lists, the poses and timestamps, and decodes the first frame.
  explicit PosedDepthReader(const std::string& path, const DatasetOptions& options = {});

  const DatasetInfo& Info() const override { return info_; }
  Frame Read(std::size_t index) const override;
  std::optional<Trajectory> Poses() const override { return poses_; }

  const PosedDepthManifest& Manifest() const { return manifest_; }

 private:
  Frame Decode(std::size_t index) const;

  DatasetOptions options_;
  PosedDepthManifest manifest_;
  DatasetInfo info_;
  std::vector<std::string> depth_paths_;
  std::vector<std::string> color_paths_;
  Trajectory poses_;
  Frame first_frame_;
};

}  // namespace dg
