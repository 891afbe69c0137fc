#pragma once
// One interface for every dataset layout (docs/datasets.md). Readers validate everything they can
// when opened (lists, calibration, poses) and throw InputError naming the file and line; images
// are decoded lazily in Read().

#include <cstddef>
#include <memory>
#include <optional>
#include <string>

#include "core/camera.h"
#include "core/frame.h"
#include "core/trajectory.h"

namespace dg {

enum class DatasetType { kKitti, kTum, kSevenScenes, kPosedDepth };

/// "kitti", "tum", "7scenes", "posed_depth".
const char* DatasetTypeName(DatasetType type);
/// Inverse of DatasetTypeName; throws InputError(key "format") for an unknown name.
DatasetType ParseDatasetType(const std::string& name);

/// Options every reader understands; which apply depends on the layout.
struct DatasetOptions {
  /// Intrinsics to use when the folder carries none (TUM/ICL); overrides a preset.
  std::optional<Camera> camera;
  /// Intrinsics preset for TUM/ICL folders without camera.txt: tum_fr1, tum_fr2, tum_fr3, icl_nuim.
  std::string camera_preset;
  /// Max |t_rgb - t_depth| and |t_depth - t_gt| when associating TUM lists by nearest timestamp, s.
  double association_tolerance_s = 0.02;
  /// Tolerance on |R^T R - I| for poses and calibration read from files.
  double rotation_tolerance = kRotationTolerance;
  /// Load colour images (when the dataset has them).
  bool load_color = true;
};

/// Static facts about an opened dataset, known without decoding every image.
struct DatasetInfo {
  DatasetType type = DatasetType::kKitti;
  std::string path;                  ///< the dataset folder (or manifest file)
  std::size_t num_frames = 0;
  Camera camera;                     ///< camera of depth / left image
  std::optional<StereoRig> stereo;   ///< set for stereo datasets
  bool has_depth = false;            ///< frames carry metric depth
  bool has_color = false;            ///< frames carry colour images
  bool has_poses = false;            ///< frames carry supplied / ground-truth poses
  std::string intrinsics_source;     ///< where the intrinsics came from (file, config, preset name)
  std::string depth_encoding;        ///< e.g. "png16 / 5000", "png16 mm", "stereo"; empty if no depth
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
