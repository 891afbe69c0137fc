#include "io/tum_reader.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>

#include "core/error.h"
#include "io/image_io.h"
#include "io/text_file.h"
#include "io/trajectory_io.h"

namespace fs = std::filesystem;

namespace dg {

namespace {

// TUM RGB-D / ICL-NUIM depth PNGs: z = v / 5000 m, 0 = no measurement (ALGORITHMS.md §1).
constexpr double kTumDepthFactor = 5000.0;

struct Preset {
  const char* name;
  Camera camera;
};

// Published calibrations of the TUM RGB-D Kinects (ROS default for the depth-registered images of
// fr1 / fr2 / fr3) and of ICL-NUIM. All 640x480.
const Preset kPresets[] = {
    {"tum_fr1", {517.3, 516.5, 318.6, 255.3, 640, 480}},
    {"tum_fr2", {520.9, 521.0, 325.1, 249.7, 640, 480}},
    {"tum_fr3", {535.4, 539.2, 320.1, 247.6, 640, 480}},
    // ICL-NUIM publishes fy = -480.0: its renderer's y axis points up. The TUM-format depth and RGB
    // images are stored top row first like any camera image, so in the OpenCV frame (y down) of
    // docs/frames.md the focal length is +480.0.
    {"icl_nuim", {481.20, 480.00, 319.50, 239.50, 640, 480}},
};

std::string PresetNames() {
  std::string names;
  for (const Preset& p : kPresets) names += std::string(names.empty() ? "" : ", ") + p.name;
  return names;
}

std::string Resolve(const std::string& folder, const std::string& relative) {
  const fs::path p(relative);
  return p.is_absolute() ? p.string() : (fs::path(folder) / p).string();
}

// Listed images are decoded lazily, but a missing one is found at open time (a stat per file).
void RequireListedFile(const std::string& path, const std::string& list, int line) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    throw InputError(path,
                     "image file is missing (listed in " + list + ":" + std::to_string(line) + ")");
  }
}

std::string FormatSeconds(double s) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%g", s);
  return buffer;
}

Camera ReadCameraTxt(const std::string& path) {
  const std::vector<TextLine> lines = ReadTextLines(path);
  if (lines.empty())
    throw InputError(path, "no intrinsics line (expected 'fx fy cx cy width height')");
  if (lines.size() > 1) {
    throw InputError(path, lines[1].number, "expected a single line 'fx fy cx cy width height'");
  }
  const TextLine& line = lines[0];
  RequireFieldCount(path, line, 6);
  Camera c;
  c.fx = ParseDouble(path, line, 0);
  c.fy = ParseDouble(path, line, 1);
  c.cx = ParseDouble(path, line, 2);
  c.cy = ParseDouble(path, line, 3);
  c.width = static_cast<int>(ParseInt(path, line, 4));
  c.height = static_cast<int>(ParseInt(path, line, 5));
  c.Check(path + ":" + std::to_string(line.number));
  return c;
}

cv::Mat ReadTumDepth(const std::string& path) {
  const cv::Mat raw = ReadImageUnchanged(path);
  if (raw.type() != CV_16UC1) {
    throw InputError(path, "expected a 16-bit single-channel depth PNG (TUM: z = v / 5000), got " +
                               DescribeMatType(raw.type()));
  }
  DepthDecoding decoding;
  decoding.scale = 1.0 / kTumDepthFactor;
  return DecodeDepth(raw, decoding, path);
}

}  // namespace

std::optional<Camera> TumCameraPreset(const std::string& name) {
  for (const Preset& p : kPresets) {
    if (name == p.name) return p.camera;
  }
  return std::nullopt;
}

std::vector<TumListEntry> ReadTumList(const std::string& path) {
  std::vector<TumListEntry> entries;
  for (const TextLine& line : ReadTextLines(path)) {
    RequireFieldCount(path, line, 2);
    TumListEntry e;
    e.t_ns = ParseSecondsToNs(line.tokens[0], path, line.number, "field 1 (time)");
    e.path = line.tokens[1];
    e.line = line.number;
    if (!entries.empty() && e.t_ns <= entries.back().t_ns) {
      throw InputError(path, line.number,
                       e.t_ns == entries.back().t_ns
                           ? "duplicate timestamp"
                           : "timestamps are not increasing (earlier than the previous line)");
    }
    entries.push_back(std::move(e));
  }
  if (entries.empty()) throw InputError(path, "no entries (empty or only comments)");
  return entries;
}

std::vector<std::pair<std::size_t, std::size_t>> AssociateByTime(const std::vector<TumListEntry>& a,
                                                                 const std::vector<TumListEntry>& b,
                                                                 TimeNs tolerance_ns) {
  struct Candidate {
    TimeNs dt;
    std::size_t ia, ib;
  };
  std::vector<Candidate> candidates;
  std::size_t start = 0;
  for (std::size_t ib = 0; ib < b.size(); ++ib) {
    while (start < a.size() && a[start].t_ns < b[ib].t_ns - tolerance_ns) ++start;
    for (std::size_t ia = start; ia < a.size() && a[ia].t_ns <= b[ib].t_ns + tolerance_ns; ++ia) {
      candidates.push_back({std::llabs(a[ia].t_ns - b[ib].t_ns), ia, ib});
    }
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const Candidate& x, const Candidate& y) { return x.dt < y.dt; });
  std::vector<bool> used_a(a.size(), false), used_b(b.size(), false);
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  for (const Candidate& c : candidates) {
    if (used_a[c.ia] || used_b[c.ib]) continue;
    used_a[c.ia] = used_b[c.ib] = true;
    pairs.emplace_back(c.ia, c.ib);
  }
  std::sort(pairs.begin(), pairs.end(),
            [](const auto& x, const auto& y) { return x.second < y.second; });
  return pairs;
}

TumReader::TumReader(const std::string& folder, const DatasetOptions& options) : options_(options) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw InputError(folder, "dataset folder is missing");
  info_.type = DatasetType::kTum;
  info_.path = folder;
  const double tolerance_s = options.association_tolerance_s;
  if (!(tolerance_s >= 0.0 && std::isfinite(tolerance_s))) {
    throw InputError(ErrorContext{"", 0, "association_tolerance_s"}, "must be finite and >= 0");
  }
  const TimeNs tolerance_ns = SecondsToNs(tolerance_s);

  // Frames: associations.txt, or rgb.txt + depth.txt associated by nearest timestamp.
  const std::string associations_path = (fs::path(folder) / "associations.txt").string();
  if (fs::exists(associations_path, ec)) {
    const std::vector<TextLine> lines = ReadTextLines(associations_path);
    for (const TextLine& line : lines) {
      RequireFieldCount(associations_path, line, 4);
      Item item;
      // The rgb time is validated but not used: the frame is stamped with its depth time.
      ParseSecondsToNs(line.tokens[0], associations_path, line.number, "field 1 (rgb time)");
      item.t_ns =
          ParseSecondsToNs(line.tokens[2], associations_path, line.number, "field 3 (depth time)");
      item.rgb_path = Resolve(folder, line.tokens[1]);
      item.depth_path = Resolve(folder, line.tokens[3]);
      RequireListedFile(item.rgb_path, associations_path, line.number);
      RequireListedFile(item.depth_path, associations_path, line.number);
      if (!items_.empty() && item.t_ns <= items_.back().t_ns) {
        throw InputError(
            associations_path, line.number,
            item.t_ns == items_.back().t_ns
                ? "duplicate depth timestamp"
                : "depth timestamps are not increasing (earlier than the previous line)");
      }
      items_.push_back(std::move(item));
    }
    if (items_.empty()) throw InputError(associations_path, "no entries (empty or only comments)");
    info_.timestamps_source = "associations.txt (depth times)";
  } else {
    const std::string rgb_txt = (fs::path(folder) / "rgb.txt").string();
    const std::string depth_txt = (fs::path(folder) / "depth.txt").string();
    const std::vector<TumListEntry> rgb = ReadTumList(rgb_txt);
    const std::vector<TumListEntry> depth = ReadTumList(depth_txt);
    for (const auto& [i_rgb, i_depth] : AssociateByTime(rgb, depth, tolerance_ns)) {
      items_.push_back({depth[i_depth].t_ns, Resolve(folder, rgb[i_rgb].path),
                        Resolve(folder, depth[i_depth].path)});
      RequireListedFile(items_.back().rgb_path, rgb_txt, rgb[i_rgb].line);
      RequireListedFile(items_.back().depth_path, depth_txt, depth[i_depth].line);
    }
    if (items_.empty()) {
      throw InputError(depth_txt, "no depth image has an rgb image within " +
                                      FormatSeconds(tolerance_s) + " s (rgb.txt)");
    }
    if (items_.size() < depth.size()) {
      info_.notes.push_back(std::to_string(depth.size() - items_.size()) +
                            " depth images have no rgb image within " + FormatSeconds(tolerance_s) +
                            " s and are left out");
    }
    info_.timestamps_source = "depth.txt";
  }

  // Ground truth: keep the frames that have a pose within the tolerance.
  std::string gt_path = options.poses_path;
  if (gt_path.empty() && fs::exists(fs::path(folder) / "groundtruth.txt", ec)) {
    gt_path = (fs::path(folder) / "groundtruth.txt").string();
  }
  if (!gt_path.empty()) {
    TrajectoryReadOptions read_options;
    read_options.rotation_tolerance = options.rotation_tolerance;
    TrajectoryFileInfo file_info;
    const Trajectory gt = ReadTrajectory(gt_path, read_options, &file_info);
    if (!file_info.has_timestamps) {
      throw InputError(gt_path,
                       "ground truth needs timestamps to be associated with the frames "
                       "(TUM, EuRoC or timestamped KITTI format)");
    }
    std::vector<Item> kept;
    Trajectory poses;
    for (Item& item : items_) {
      if (const auto k = gt.Nearest(item.t_ns, tolerance_ns)) {
        poses.Add(item.t_ns, gt[*k].T_w_c);
        kept.push_back(std::move(item));
      }
    }
    info_.frames_dropped_no_pose = items_.size() - kept.size();
    if (kept.empty()) {
      throw InputError(
          gt_path, "no frame has a ground-truth pose within " + FormatSeconds(tolerance_s) + " s");
    }
    if (info_.frames_dropped_no_pose > 0) {
      info_.notes.push_back(std::to_string(info_.frames_dropped_no_pose) +
                            " frames have no ground-truth pose within " +
                            FormatSeconds(tolerance_s) + " s and are left out");
    }
    items_ = std::move(kept);
    poses_ = std::move(poses);
    info_.has_poses = true;
  }
  info_.num_frames = items_.size();

  // Intrinsics: camera.txt, else the configured camera, else a preset.
  const std::string camera_txt = (fs::path(folder) / "camera.txt").string();
  if (fs::exists(camera_txt, ec)) {
    info_.camera = ReadCameraTxt(camera_txt);
    info_.intrinsics_source = "camera.txt";
  } else if (options.camera) {
    options.camera->Check("configured camera");
    info_.camera = *options.camera;
    info_.intrinsics_source = "config";
  } else if (!options.camera_preset.empty()) {
    const std::optional<Camera> preset = TumCameraPreset(options.camera_preset);
    if (!preset) {
      throw InputError(
          ErrorContext{"", 0, "camera_preset"},
          "unknown preset '" + options.camera_preset + "'; expected one of " + PresetNames());
    }
    info_.camera = *preset;
    info_.intrinsics_source = "preset " + options.camera_preset;
  } else {
    throw InputError(folder,
                     "no intrinsics: put camera.txt ('fx fy cx cy width height') in the folder, "
                     "give the camera in the config (--camera 'fx fy cx cy width height'), or "
                     "choose a preset (--camera-preset " +
                         PresetNames() + ")");
  }

  first_frame_ = Decode(0);
  info_.has_depth = true;
  info_.has_color = !first_frame_.color.empty();
  info_.depth_encoding = "png16 / 5000 (z = v / 5000 m, 0 invalid)";
}

Frame TumReader::Decode(std::size_t index) const {
  const Item& item = items_[index];
  Frame frame;
  frame.id = FrameId(static_cast<std::int64_t>(index));
  frame.t_ns = item.t_ns;
  frame.source = item.depth_path;
  frame.depth = ReadTumDepth(item.depth_path);
  const Camera& c = info_.camera;
  RequireImageSize(frame.depth, c.width, c.height, item.depth_path, "depth image",
                   "intrinsics from " + info_.intrinsics_source);
  ReadColorOfDepthFrame(item.rgb_path, item.depth_path, c, options_.load_color, "rgb image",
                        &frame);
  if (poses_) frame.T_w_c = (*poses_)[index].T_w_c;
  return frame;
}

Frame TumReader::Read(std::size_t index) const {
  if (index >= info_.num_frames) {
    throw std::out_of_range("TumReader::Read: frame " + std::to_string(index) + " of " +
                            std::to_string(info_.num_frames));
  }
  return index == 0 ? CloneFrame(first_frame_) : Decode(index);
}

}  // namespace dg
