#include "io/dataset_reader.h"

#include <filesystem>
#include <regex>

#include "core/error.h"
#include "io/kitti_reader.h"
#include "io/posed_depth_reader.h"
#include "io/sevenscenes_reader.h"
#include "io/tum_reader.h"

namespace fs = std::filesystem;

namespace dg {

const char* DatasetTypeName(DatasetType type) {
  switch (type) {
    case DatasetType::kKitti:
      return "kitti";
    case DatasetType::kTum:
      return "tum";
    case DatasetType::kSevenScenes:
      return "7scenes";
    case DatasetType::kPosedDepth:
      return "posed_depth";
  }
  return "?";
}

DatasetType ParseDatasetType(const std::string& name) {
  for (DatasetType type : {DatasetType::kKitti, DatasetType::kTum, DatasetType::kSevenScenes,
                           DatasetType::kPosedDepth}) {
    if (name == DatasetTypeName(type)) return type;
  }
  throw InputError(
      ErrorContext{"", 0, "format"},
      "unknown dataset format '" + name + "'; expected kitti, tum, 7scenes or posed_depth");
}

namespace {

bool IsDir(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec);
}

bool IsFile(const fs::path& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}

bool HasSevenScenesPose(const fs::path& folder) {
  if (IsFile(folder / "frame-000000.pose.txt") || IsFile(folder / "camera-intrinsics.txt")) {
    return true;
  }
  static const std::regex kPose(R"(frame-\d+\.pose\.txt)");
  std::error_code ec;
  for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
    if (std::regex_match(it->path().filename().string(), kPose)) return true;
  }
  return false;
}

}  // namespace

DatasetType DetectDatasetType(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path, "dataset path does not exist");
  const fs::path p(path);
  if (IsFile(p)) {
    if (!FindPosedDepthManifest(path).empty()) return DatasetType::kPosedDepth;
    throw InputError(path, "not a dataset folder, nor a posed-depth manifest (.yaml / .yml)");
  }
  if (!FindPosedDepthManifest(path).empty()) return DatasetType::kPosedDepth;
  // KITTI: calib.txt and a left image folder (the reader names a missing right one).
  if (IsFile(p / "calib.txt") &&
      (IsDir(p / "image_0") || IsDir(p / "image_2") || IsDir(p / "image_l"))) {
    return DatasetType::kKitti;
  }
  if ((IsFile(p / "rgb.txt") && IsFile(p / "depth.txt")) || IsFile(p / "associations.txt")) {
    return DatasetType::kTum;
  }
  if (HasSevenScenesPose(p)) return DatasetType::kSevenScenes;
  throw InputError(path,
                   "no known dataset layout: looked for posed_depth.yaml / manifest.yaml "
                   "(posed_depth), calib.txt + image_0|image_2|image_l/ (kitti), rgb.txt + "
                   "depth.txt or associations.txt (tum), frame-*.pose.txt or "
                   "camera-intrinsics.txt (7scenes)");
}

std::unique_ptr<DatasetReader> OpenDataset(const std::string& path, const DatasetOptions& options,
                                           std::optional<DatasetType> type) {
  const DatasetType resolved = type ? *type : DetectDatasetType(path);
  switch (resolved) {
    case DatasetType::kKitti:
      return std::make_unique<KittiReader>(path, options);
    case DatasetType::kTum:
      return std::make_unique<TumReader>(path, options);
    case DatasetType::kSevenScenes:
      return std::make_unique<SevenScenesReader>(path, options);
    case DatasetType::kPosedDepth:
      return std::make_unique<PosedDepthReader>(path, options);
  }
  throw InputError(path, "unknown dataset type");
}

}  // namespace dg
