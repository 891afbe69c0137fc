#include "io/posed_depth_reader.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <stdexcept>

#include "core/error.h"
#include "io/sevenscenes_reader.h"

namespace fs = std::filesystem;

namespace dg {

namespace {

const std::vector<std::string> kTopLevelKeys = {"depth_dir",      "color_dir",   "intrinsics",
                                                "poses",          "pose_format", "pose_convention",
                                                "depth_encoding", "depth_scale", "baseline_m",
                                                "invalid_values", "timestamps",  "frame_period_s"};
const std::vector<std::string> kIntrinsicsKeys = {"fx", "fy", "cx", "cy", "width", "height"};
const std::vector<std::string> kPoseFormats = {"auto",          "tum",   "kitti",
                                               "kitti_stamped", "euroc", "matrix4x4_per_file"};
const std::vector<std::string> kDepthExtensions = {".png", ".tif", ".tiff", ".pfm"};
const std::vector<std::string> kColorExtensions = {".png", ".jpg", ".jpeg", ".bmp", ".ppm"};

std::string Join(const std::vector<std::string>& items) {
  std::string s;
  for (const std::string& item : items) s += (s.empty() ? "" : ", ") + item;
  return s;
}

int LineOf(const YAML::Node& node) {
  const YAML::Mark mark = node.Mark();
  return mark.line >= 0 ? mark.line + 1 : 0;
}

// Reads one manifest value with the manifest file, the value's line and the key in every error.
class ManifestValues {
 public:
  explicit ManifestValues(std::string file) : file_(std::move(file)) {}

  [[noreturn]] void Fail(const YAML::Node& node, const std::string& key,
                         const std::string& reason) const {
    throw InputError(ErrorContext{file_, LineOf(node), key}, reason);
  }

  std::string String(const YAML::Node& node, const std::string& key) const {
    if (!node.IsScalar() || node.Scalar().empty()) Fail(node, key, "expected a non-empty string");
    return node.Scalar();
  }

  double Number(const YAML::Node& node, const std::string& key) const {
    if (!node.IsScalar()) Fail(node, key, "expected a number");
    double value = 0.0;
    try {
      value = node.as<double>();
    } catch (const YAML::BadConversion&) {
      Fail(node, key, "expected a number, got '" + node.Scalar() + "'");
    }
    if (!std::isfinite(value)) Fail(node, key, "must be finite, got '" + node.Scalar() + "'");
    return value;
  }

  double Positive(const YAML::Node& node, const std::string& key) const {
    const double value = Number(node, key);
    if (!(value > 0.0)) Fail(node, key, "must be positive, got '" + node.Scalar() + "'");
    return value;
  }

  int PositiveInt(const YAML::Node& node, const std::string& key) const {
    if (!node.IsScalar()) Fail(node, key, "expected a positive integer");
    int value = 0;
    try {
      value = node.as<int>();
    } catch (const YAML::BadConversion&) {
      Fail(node, key, "expected a positive integer, got '" + node.Scalar() + "'");
    }
    if (value <= 0) Fail(node, key, "expected a positive integer, got '" + node.Scalar() + "'");
    return value;
  }

  // The entries of a map node, checked against `known` (unknown and duplicate keys throw).
  std::map<std::string, YAML::Node> Map(const YAML::Node& node, const std::string& prefix,
                                        const std::vector<std::string>& known) const {
    std::map<std::string, YAML::Node> entries;
    for (const auto& entry : node) {
      const std::string key = entry.first.Scalar();
      const std::string full = prefix.empty() ? key : prefix + "." + key;
      if (std::find(known.begin(), known.end(), key) == known.end()) {
        Fail(entry.first, full, "unknown key; expected one of " + Join(known));
      }
      if (entries.count(key)) Fail(entry.first, full, "duplicate key");
      entries[key] = entry.second;
    }
    return entries;
  }

  const std::string& file() const { return file_; }

 private:
  std::string file_;
};

std::string ResolvePath(const std::string& manifest, const std::string& value) {
  const fs::path p(value);
  return p.is_absolute() ? p.string() : (fs::path(manifest).parent_path() / p).string();
}

bool HasYamlExtension(const std::string& path) {
  const std::string ext = fs::path(path).extension().string();
  return ext == ".yaml" || ext == ".yml";
}

}  // namespace

std::string FindPosedDepthManifest(const std::string& path) {
  std::error_code ec;
  if (fs::is_regular_file(path, ec)) return HasYamlExtension(path) ? path : std::string();
  if (fs::is_directory(path, ec)) {
    for (const char* name : {"posed_depth.yaml", "manifest.yaml"}) {
      const fs::path candidate = fs::path(path) / name;
      if (fs::is_regular_file(candidate, ec)) return candidate.string();
    }
  }
  return {};
}

PosedDepthManifest ReadPosedDepthManifest(const std::string& manifest_path) {
  std::error_code ec;
  if (!fs::is_regular_file(manifest_path, ec)) {
    throw InputError(manifest_path, "manifest file is missing");
  }
  YAML::Node root;
  try {
    root = YAML::LoadFile(manifest_path);
  } catch (const YAML::ParserException& e) {
    throw InputError(manifest_path, e.mark.line + 1, "YAML syntax error: " + e.msg);
  } catch (const YAML::Exception& e) {
    throw InputError(manifest_path, std::string("cannot read manifest: ") + e.what());
  }
  if (root.IsNull()) throw InputError(manifest_path, "manifest is empty");
  if (!root.IsMap()) throw InputError(manifest_path, LineOf(root), "expected a map of keys");

  const ManifestValues values(manifest_path);
  const std::map<std::string, YAML::Node> keys = values.Map(root, "", kTopLevelKeys);
  auto required = [&](const std::string& key) -> const YAML::Node& {
    const auto it = keys.find(key);
    if (it == keys.end()) {
      throw InputError(ErrorContext{manifest_path, 0, key}, "required key is missing");
    }
    return it->second;
  };
  auto optional = [&](const std::string& key) -> const YAML::Node* {
    const auto it = keys.find(key);
    return it == keys.end() ? nullptr : &it->second;
  };

  PosedDepthManifest m;
  m.manifest_path = manifest_path;
  m.depth_dir = ResolvePath(manifest_path, values.String(required("depth_dir"), "depth_dir"));
  if (const YAML::Node* n = optional("color_dir")) {
    m.color_dir = ResolvePath(manifest_path, values.String(*n, "color_dir"));
  }

  const YAML::Node& intrinsics = required("intrinsics");
  if (!intrinsics.IsMap()) {
    values.Fail(intrinsics, "intrinsics", "expected a map {fx, fy, cx, cy, width, height}");
  }
  const auto k = values.Map(intrinsics, "intrinsics", kIntrinsicsKeys);
  auto intrinsic = [&](const std::string& key) -> const YAML::Node& {
    const auto it = k.find(key);
    if (it == k.end()) {
      throw InputError(ErrorContext{manifest_path, LineOf(intrinsics), "intrinsics." + key},
                       "required key is missing");
    }
    return it->second;
  };
  m.camera.fx = values.Positive(intrinsic("fx"), "intrinsics.fx");
  m.camera.fy = values.Positive(intrinsic("fy"), "intrinsics.fy");
  m.camera.cx = values.Number(intrinsic("cx"), "intrinsics.cx");
  m.camera.cy = values.Number(intrinsic("cy"), "intrinsics.cy");
  m.camera.width = values.PositiveInt(intrinsic("width"), "intrinsics.width");
  m.camera.height = values.PositiveInt(intrinsic("height"), "intrinsics.height");

  m.poses_path = ResolvePath(manifest_path, values.String(required("poses"), "poses"));
  if (const YAML::Node* n = optional("pose_format")) {
    m.pose_format = values.String(*n, "pose_format");
    if (std::find(kPoseFormats.begin(), kPoseFormats.end(), m.pose_format) == kPoseFormats.end()) {
      values.Fail(*n, "pose_format",
                  "unknown value '" + m.pose_format + "'; expected one of " + Join(kPoseFormats));
    }
  }
  if (const YAML::Node* n = optional("pose_convention")) {
    const std::string convention = values.String(*n, "pose_convention");
    if (convention != "camera_to_world" && convention != "world_to_camera") {
      values.Fail(
          *n, "pose_convention",
          "unknown value '" + convention + "'; expected camera_to_world or world_to_camera");
    }
    m.poses_are_world_to_camera = convention == "world_to_camera";
  }

  const YAML::Node& encoding_node = required("depth_encoding");
  const std::string encoding = values.String(encoding_node, "depth_encoding");
  if (!ParseDepthEncoding(encoding, &m.depth.encoding)) {
    values.Fail(encoding_node, "depth_encoding",
                "unknown value '" + encoding +
                    "'; expected linear, inverse, disparity, kinect_raw or float32");
  }
  const DepthEncoding e = m.depth.encoding;
  const bool needs_scale =
      e == DepthEncoding::kLinear || e == DepthEncoding::kInverse || e == DepthEncoding::kDisparity;
  if (const YAML::Node* n = optional("depth_scale")) {
    if (e == DepthEncoding::kKinectRaw) {
      values.Fail(*n, "depth_scale", "does not apply to depth_encoding kinect_raw (fixed formula)");
    }
    m.depth.scale = values.Positive(*n, "depth_scale");
  } else if (needs_scale) {
    throw InputError(ErrorContext{manifest_path, LineOf(encoding_node), "depth_scale"},
                     "required for depth_encoding " + encoding + " (s in ALGORITHMS.md §1)");
  }
  if (const YAML::Node* n = optional("baseline_m")) {
    if (e != DepthEncoding::kDisparity) {
      values.Fail(*n, "baseline_m", "only applies to depth_encoding disparity");
    }
    m.depth.baseline_m = values.Positive(*n, "baseline_m");
  } else if (e == DepthEncoding::kDisparity) {
    throw InputError(ErrorContext{manifest_path, LineOf(encoding_node), "baseline_m"},
                     "required for depth_encoding disparity (z = fx * B / (s * v))");
  }
  m.depth.fx = m.camera.fx;
  if (const YAML::Node* n = optional("invalid_values")) {
    if (n->IsScalar()) {
      m.depth.invalid_values.push_back(values.Number(*n, "invalid_values"));
    } else if (n->IsSequence()) {
      for (const YAML::Node& v : *n)
        m.depth.invalid_values.push_back(values.Number(v, "invalid_values"));
    } else {
      values.Fail(*n, "invalid_values", "expected a number or a list of numbers");
    }
  }
  if (const YAML::Node* n = optional("timestamps")) {
    m.timestamps_path = ResolvePath(manifest_path, values.String(*n, "timestamps"));
  }
  if (const YAML::Node* n = optional("frame_period_s")) {
    m.frame_period_s = values.Positive(*n, "frame_period_s");
  }
  return m;
}

PosedDepthReader::PosedDepthReader(const std::string& path, const DatasetOptions& options)
    : options_(options) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path, "dataset path is missing");
  const std::string manifest_path = FindPosedDepthManifest(path);
  if (manifest_path.empty()) {
    throw InputError(path,
                     "no posed-depth manifest (a .yaml / .yml file, or posed_depth.yaml or "
                     "manifest.yaml in the folder)");
  }
  manifest_ = ReadPosedDepthManifest(manifest_path);
  const PosedDepthManifest& m = manifest_;
  info_.type = DatasetType::kPosedDepth;
  info_.path = manifest_path;

  // Images.
  if (!fs::is_directory(m.depth_dir, ec)) {
    throw InputError(ErrorContext{m.depth_dir, 0, "depth_dir"}, "depth folder is missing");
  }
  depth_paths_ = ListFiles(m.depth_dir, kDepthExtensions);
  if (depth_paths_.empty()) {
    throw InputError(m.depth_dir, "no depth images (" + Join(kDepthExtensions) + ")");
  }
  const std::size_t n = depth_paths_.size();
  if (!m.color_dir.empty()) {
    if (!fs::is_directory(m.color_dir, ec)) {
      throw InputError(ErrorContext{m.color_dir, 0, "color_dir"}, "colour folder is missing");
    }
    color_paths_ = ListFiles(m.color_dir, kColorExtensions);
    if (color_paths_.size() != n) {
      throw InputError(m.color_dir, "has " + std::to_string(color_paths_.size()) +
                                        " colour images but " + m.depth_dir + " has " +
                                        std::to_string(n) + " depth images");
    }
  }
  info_.num_frames = n;

  // Poses (one per depth image, in order) and timestamps.
  bool stamped = false;
  bool times_consumed = false;
  if (m.pose_format == "matrix4x4_per_file") {
    if (!fs::is_directory(m.poses_path, ec)) {
      throw InputError(ErrorContext{m.poses_path, 0, "poses"},
                       "pose folder is missing (pose_format matrix4x4_per_file needs a folder)");
    }
    for (const std::string& file : ListFiles(m.poses_path, {".txt"})) {
      poses_.Add(0, ReadPoseMatrix4x4File(file, options.rotation_tolerance));
    }
  } else {
    if (!fs::is_regular_file(m.poses_path, ec)) {
      throw InputError(ErrorContext{m.poses_path, 0, "poses"}, "pose file is missing");
    }
    TrajectoryReadOptions read_options;
    read_options.format = ParseTrajectoryFormat(m.pose_format);
    read_options.rotation_tolerance = options.rotation_tolerance;
    read_options.frame_period_s = m.frame_period_s;
    TrajectoryFileInfo file_info;
    // A plain KITTI file takes its times from the `timestamps` file.
    if ((read_options.format == TrajectoryFormat::kKitti ||
         (read_options.format == TrajectoryFormat::kAuto &&
          DetectTrajectoryFormat(m.poses_path) == TrajectoryFormat::kKitti)) &&
        !m.timestamps_path.empty()) {
      read_options.times_path = m.timestamps_path;
      times_consumed = true;
    }
    poses_ = ReadTrajectory(m.poses_path, read_options, &file_info);
    stamped = file_info.has_timestamps;
  }
  if (poses_.size() != n) {
    throw InputError(m.poses_path, "has " + std::to_string(poses_.size()) + " poses but " +
                                       m.depth_dir + " has " + std::to_string(n) + " depth images");
  }
  if (m.poses_are_world_to_camera) {
    for (std::size_t i = 0; i < n; ++i) poses_[i].T_w_c = poses_[i].T_w_c.inverse();
  }
  if (times_consumed) {
    info_.timestamps_source = fs::path(m.timestamps_path).filename().string();
  } else if (!m.timestamps_path.empty()) {
    const std::vector<TimeNs> times = ReadTimesFile(m.timestamps_path);
    if (times.size() != n) {
      throw InputError(m.timestamps_path, "has " + std::to_string(times.size()) + " times but " +
                                              m.depth_dir + " has " + std::to_string(n) +
                                              " depth images");
    }
    for (std::size_t i = 0; i < n; ++i) poses_[i].t_ns = times[i];
    info_.timestamps_source = fs::path(m.timestamps_path).filename().string();
  } else if (stamped) {
    info_.timestamps_source = fs::path(m.poses_path).filename().string();
  } else {
    for (std::size_t i = 0; i < n; ++i) {
      poses_[i].t_ns = SecondsToNs(static_cast<double>(i) * m.frame_period_s);
    }
    char text[64];
    std::snprintf(text, sizeof(text), "frame index * %g s", m.frame_period_s);
    info_.timestamps_source = text;
    info_.notes.push_back(std::string("no timestamps in the manifest or pose file: ") + text);
  }

  info_.camera = m.camera;
  info_.camera.Check(manifest_path + ": intrinsics");
  info_.intrinsics_source = "manifest";
  info_.has_poses = true;
  info_.has_depth = true;
  info_.depth_encoding = DescribeDepthDecoding(m.depth);
  first_frame_ = Decode(0);
  info_.has_color = !first_frame_.color.empty();
}

Frame PosedDepthReader::Decode(std::size_t index) const {
  Frame frame;
  frame.id = FrameId(static_cast<std::int64_t>(index));
  frame.t_ns = poses_[index].t_ns;
  frame.T_w_c = poses_[index].T_w_c;
  const std::string& depth_path = depth_paths_[index];
  frame.source = depth_path;
  const cv::Mat raw = ReadImageUnchanged(depth_path);
  const Camera& c = info_.camera;
  RequireImageSize(raw, c.width, c.height, depth_path, "depth image",
                   "intrinsics of " + manifest_.manifest_path);
  frame.depth = DecodeDepth(raw, manifest_.depth, depth_path);
  if (!color_paths_.empty()) {
    const std::string& color_path = color_paths_[index];
    ReadColorOfDepthFrame(color_path, depth_path, c, options_.load_color, "colour image", &frame);
  }
  return frame;
}

Frame PosedDepthReader::Read(std::size_t index) const {
  if (index >= info_.num_frames) {
    throw std::out_of_range("PosedDepthReader::Read: frame " + std::to_string(index) + " of " +
                            std::to_string(info_.num_frames));
  }
  return index == 0 ? CloneFrame(first_frame_) : Decode(index);
}

}  // namespace dg
