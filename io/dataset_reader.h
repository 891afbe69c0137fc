#pragma once
// One interface for every dataset layout (docs/datasets.md). Readers validate everything they can
// when opened (lists, calibration, poses) and throw InputError naming the file and line; images
// are decoded lazily in Read().

#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/frame.h"
#include "core/trajectory.h"

namespace dg {

enum class DatasetType { kKitti, kTum, kSevenScenes, kPosedDepth };

/// "kitti", "tum", "7scenes", "posed_depth".
const char* DatasetTypeName(DatasetType type);
/// Inverse of DatasetTypeName; throws InputError(key "format") for an unknown name.
DatasetType ParseDatasetType(const std::string& name);

/// Default DatasetOptions::rotation_tolerance (see there).
constexpr double kDatasetRotationTolerance = 1e-3;

/// Options every reader understands; which apply depends on the layout.
struct DatasetOptions {
  /// Intrinsics to use when the folder carries none (TUM/ICL); overrides a preset.
  std::optional<Camera> camera;
  /// Intrinsics preset for TUM/ICL folders without camera.txt: tum_fr1, tum_fr2, tum_fr3, icl_nuim.
  std::string camera_preset;
  /// Max |t_rgb - t_depth| and |t_depth - t_gt| when associating TUM lists by nearest timestamp, s.
  double association_tolerance_s = 0.02;
  /// Tolerance on |R^T R - I| and |det R - 1| for poses read from dataset files; rotations within
  /// it are re-orthonormalised (PoseFrom3x4). Looser than kRotationTolerance because the 7-Scenes
  /// pose files deviate by 1.1e-4 to 2.4e-4 (|det R - 1| up to 3.3e-4, measured on all 500 frames
  /// of 7scenes-redkitchen-500); a wrong or garbled matrix is off by far more than 1e-3.
  double rotation_tolerance = kDatasetRotationTolerance;
  /// Load colour images (when the dataset has them). Grey images are loaded either way.
  bool load_color = true;
  /// KITTI / TUM: pose file to use instead of the folder's poses.txt / groundtruth.txt (any format
  /// of io/trajectory_io.h; KITTI needs one pose per frame, TUM needs timestamps).
  std::string poses_path;
};

/// Static facts about an opened dataset, known without decoding every image.
struct DatasetInfo {
  DatasetType type = DatasetType::kKitti;
  std::string path;  ///< the dataset folder (or manifest file)
  std::size_t num_frames = 0;
  Camera camera;                    ///< camera of depth / left image
  std::optional<StereoRig> stereo;  ///< set for stereo datasets
  bool has_depth = false;           ///< frames carry metric depth
  bool has_color = false;           ///< frames carry colour images
  bool has_poses = false;           ///< frames carry supplied / ground-truth poses
  std::string intrinsics_source;    ///< where the intrinsics came from (file, config, preset name)
  std::string depth_encoding;     ///< e.g. "png16 / 5000", "png16 mm", "stereo"; empty if no depth
  std::string timestamps_source;  ///< e.g. "times.txt", "depth.txt", "frame index * 0.1 s"
  /// TUM/ICL with ground truth: frames left out because no pose lies within the tolerance.
  std::size_t frames_dropped_no_pose = 0;
  /// Facts the user should know (defaults applied, frames dropped), one sentence each.
  std::vector<std::string> notes;
};

class DatasetReader {
 public:
  virtual ~DatasetReader() = default;
  virtual const DatasetInfo& Info() const = 0;
  std::size_t Size() const { return Info().num_frames; }
  /// Decodes frame `index` (0-based). Throws InputError naming the image file when it is missing,
  /// unreadable, truncated, of the wrong type or size. Precondition: index < Size().
  virtual Frame Read(std::size_t index) const = 0;
  /// The supplied / ground-truth poses of all frames (one per frame), if the dataset has them.
  virtual std::optional<Trajectory> Poses() const = 0;
};

/// Detects the layout of `path` (a folder, or a posed-depth manifest .yaml). Throws InputError when
/// the path does not exist or no layout matches (the message lists what was looked for).
DatasetType DetectDatasetType(const std::string& path);

/// Opens `path` with the reader for `type`, or the detected type when `type` is empty.
std::unique_ptr<DatasetReader> OpenDataset(const std::string& path,
                                           const DatasetOptions& options = {},
                                           std::optional<DatasetType> type = std::nullopt);

}  // namespace dg
