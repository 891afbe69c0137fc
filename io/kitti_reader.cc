#include "io/kitti_reader.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <stdexcept>

#include "core/error.h"
#include "io/image_io.h"
#include "io/text_file.h"
#include "io/trajectory_io.h"

namespace fs = std::filesystem;

namespace dg {

namespace {

// Frame period when times.txt is absent: KITTI odometry records at 10 Hz.
constexpr double kKittiFramePeriodS = 0.1;

const std::vector<std::string> kImageExtensions = {".png", ".jpg", ".jpeg", ".pgm", ".ppm", ".bmp"};

struct ProjectionMatrix {
  std::array<double, 12> p{};  // row-major 3x4
  int line = 0;
  std::string name;  // "P0" ...
};

ProjectionMatrix ParseProjection(const std::string& path, const TextLine& line, std::size_t first,
                                 const std::string& name) {
  const std::size_t count = line.tokens.size() - first;
  if (count != 12) {
    throw InputError(path, line.number,
                     name + " needs 12 numbers (row-major 3x4), found " + std::to_string(count));
  }
  ProjectionMatrix m;
  m.line = line.number;
  m.name = name;
  for (std::size_t k = 0; k < 12; ++k) {
    m.p[k] = ParseDoubleToken(line.tokens[first + k], path, line.number,
                              name + " entry " + std::to_string(k + 1));
  }
  const double fx = m.p[0];
  const double fy = m.p[5];
  if (!(fx > 0.0) || !(fy > 0.0)) {
    throw InputError(path, line.number,
                     name + " focal lengths must be positive (fx = P[0,0], fy = P[1,1])");
  }
  // A rectified pinhole projection K [I | t]: no skew, P[1,0] = 0, third row (0 0 1 tz).
  const double tol = 1e-6;
  if (std::abs(m.p[1]) > tol * fx || std::abs(m.p[4]) > tol * fy || std::abs(m.p[8]) > tol ||
      std::abs(m.p[9]) > tol || std::abs(m.p[10] - 1.0) > tol) {
    throw InputError(path, line.number,
                     name +
                         " is not a rectified projection matrix K [I | t] (expected P[0,1] = "
                         "P[1,0] = 0 and third row 0 0 1 tz)");
  }
  return m;
}

Camera CameraFromProjection(const ProjectionMatrix& m) {
  Camera c;
  c.fx = m.p[0];
  c.fy = m.p[5];
  c.cx = m.p[2];
  c.cy = m.p[6];
  return c;
}

// K^-1 * P[:,3]: the translation t of P = K [I | t].
Eigen::Vector3d ProjectionTranslation(const ProjectionMatrix& m) {
  const double fx = m.p[0], fy = m.p[5], cx = m.p[2], cy = m.p[6];
  const double tz = m.p[11];
  return {(m.p[3] - cx * tz) / fx, (m.p[7] - cy * tz) / fy, tz};
}

struct FolderPair {
  const char* left;
  const char* right;
  int left_index;  // calib.txt matrix of the left camera
};

constexpr FolderPair kFolderPairs[] = {
    {"image_0", "image_1", 0}, {"image_2", "image_3", 2}, {"image_l", "image_r", 0}};

}  // namespace

StereoRig ReadKittiCalibration(const std::string& path, int left_index,
                               Eigen::Vector3d* left_offset_c0) {
  const std::vector<TextLine> lines = ReadTextLines(path);
  if (lines.empty()) throw InputError(path, "calibration file is empty");
  auto has_label = [](const TextLine& l) { return l.tokens[0].back() == ':'; };
  const bool labelled = std::any_of(lines.begin(), lines.end(), has_label);

  // name -> (line, index of the first number)
  std::map<std::string, std::pair<const TextLine*, std::size_t>> rows;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const TextLine& line = lines[i];
    if (labelled) {
      if (!has_label(line)) {
        throw InputError(path, line.number,
                         "line has no label (like 'P1:') but other lines of the file do");
      }
      const std::string name = line.tokens[0].substr(0, line.tokens[0].size() - 1);
      if (rows.count(name)) throw InputError(path, line.number, "duplicate entry " + name);
      rows[name] = {&line, 1};
    } else {
      rows["P" + std::to_string(i)] = {&line, 0};
    }
  }

  std::string left_name = "P" + std::to_string(left_index);
  std::string right_name = "P" + std::to_string(left_index + 1);
  // An unlabelled file with two lines holds just the pair in use, whatever the folder names.
  if (!labelled && lines.size() == 2) {
    left_name = "P0";
    right_name = "P1";
  }
  auto get = [&](const std::string& name) {
    const auto it = rows.find(name);
    if (it == rows.end()) {
      throw InputError(path, "no projection matrix " + name + " (needed for the image pair; the " +
                                 std::string(labelled ? "labelled" : "unlabelled") + " file has " +
                                 std::to_string(lines.size()) +
                                 (lines.size() == 1 ? " line)" : " lines)"));
    }
    return ParseProjection(path, *it->second.first, it->second.second, name);
  };
  const ProjectionMatrix left = get(left_name);
  const ProjectionMatrix right = get(right_name);

  const double fx = left.p[0];
  const double rel = 1e-6;
  if (std::abs(right.p[0] - fx) > rel * fx || std::abs(right.p[5] - left.p[5]) > rel * fx ||
      std::abs(right.p[6] - left.p[6]) > 1e-3) {
    throw InputError(
        path, right.line,
        left.name + " and " + right.name + " differ in fx, fy or cy: not a rectified stereo pair");
  }
  StereoRig rig;
  rig.left = CameraFromProjection(left);
  rig.right = CameraFromProjection(right);
  // ALGORITHMS.md §1: B = -P1[0,3] / P1[0,0], taken relative to the left matrix.
  rig.baseline_m = (left.p[3] - right.p[3]) / fx;
  if (!(rig.baseline_m > 0.0)) {
    throw InputError(path, right.line,
                     "stereo baseline (" + left.name + "[0,3] - " + right.name +
                         "[0,3]) / fx = " + std::to_string(rig.baseline_m) +
                         " m is not positive: is the right matrix the left one?");
  }
  if (left_offset_c0) {
    left_offset_c0->setZero();
    if (left_name != "P0" && rows.count("P0")) {
      const ProjectionMatrix p0 = get("P0");
      // x_left = x_c0 + t_left - t_0: the left camera's centre sits at -(t_left - t_0) in c0.
      *left_offset_c0 = -(ProjectionTranslation(left) - ProjectionTranslation(p0));
    }
  }
  return rig;
}

KittiReader::KittiReader(const std::string& folder, const DatasetOptions& options)
    : options_(options) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw InputError(folder, "dataset folder is missing");
  info_.type = DatasetType::kKitti;
  info_.path = folder;

  // Image folders.
  const FolderPair* pair = nullptr;
  for (const FolderPair& candidate : kFolderPairs) {
    if (fs::is_directory(fs::path(folder) / candidate.left, ec)) {
      pair = &candidate;
      break;
    }
  }
  if (!pair) {
    throw InputError(folder,
                     "no KITTI image folders (looked for image_0/ image_1/, image_2/ "
                     "image_3/, image_l/ image_r/)");
  }
  const std::string left_dir = (fs::path(folder) / pair->left).string();
  const std::string right_dir = (fs::path(folder) / pair->right).string();
  if (!fs::is_directory(right_dir, ec)) {
    throw InputError(right_dir, std::string("right image folder is missing (the left one, ") +
                                    pair->left + "/, exists)");
  }
  left_paths_ = ListFiles(left_dir, kImageExtensions);
  if (left_paths_.empty()) throw InputError(left_dir, "no images in the folder");
  const std::vector<std::string> right_listing = ListFiles(right_dir, kImageExtensions);
  const std::set<std::string> right_set(right_listing.begin(), right_listing.end());
  for (const std::string& left : left_paths_) {
    const std::string right = (fs::path(right_dir) / fs::path(left).filename()).string();
    if (!right_set.count(right)) {
      throw InputError(right, "right image is missing (left image " + left + " exists)");
    }
    right_paths_.push_back(right);
  }
  if (right_listing.size() != left_paths_.size()) {
    throw InputError(right_dir, "has " + std::to_string(right_listing.size()) +
                                    " images but the left folder has " +
                                    std::to_string(left_paths_.size()));
  }
  const std::size_t n = left_paths_.size();
  info_.num_frames = n;

  // Calibration.
  const std::string calib_path = (fs::path(folder) / "calib.txt").string();
  Eigen::Vector3d left_offset_c0 = Eigen::Vector3d::Zero();
  StereoRig rig = ReadKittiCalibration(calib_path, pair->left_index, &left_offset_c0);
  info_.intrinsics_source = pair->left_index == 0 ? "calib.txt (P0, P1)" : "calib.txt (P2, P3)";

  // Timestamps and poses.
  const std::string times_path = (fs::path(folder) / "times.txt").string();
  if (fs::exists(times_path, ec)) {
    times_ns_ = ReadTimesFile(times_path);
    if (times_ns_.size() != n) {
      throw InputError(times_path, "has " + std::to_string(times_ns_.size()) + " times but " +
                                       left_dir + " has " + std::to_string(n) + " images");
    }
    info_.timestamps_source = "times.txt";
  }
  std::string poses_path = options.poses_path;
  if (poses_path.empty() && fs::exists(fs::path(folder) / "poses.txt", ec)) {
    poses_path = (fs::path(folder) / "poses.txt").string();
  }
  if (!poses_path.empty()) {
    TrajectoryReadOptions read_options;
    read_options.rotation_tolerance = options.rotation_tolerance;
    TrajectoryFileInfo file_info;
    Trajectory poses = ReadTrajectory(poses_path, read_options, &file_info);
    if (poses.size() != n) {
      throw InputError(poses_path, "has " + std::to_string(poses.size()) + " poses but " +
                                       left_dir + " has " + std::to_string(n) + " images");
    }
    if (times_ns_.empty() && file_info.has_timestamps) {
      for (std::size_t i = 0; i < n; ++i) times_ns_.push_back(poses[i].t_ns);
      info_.timestamps_source = fs::path(poses_path).filename().string() + " (first column)";
    }
    if (!left_offset_c0.isZero()) {
      // KITTI poses are camera 0's; move them to the left camera of the pair in use.
      Pose T_c0_left = Pose::Identity();
      T_c0_left.translation() = left_offset_c0;
      for (std::size_t i = 0; i < n; ++i) poses[i].T_w_c = poses[i].T_w_c * T_c0_left;
      info_.notes.push_back("poses moved from camera 0 to camera " +
                            std::to_string(pair->left_index) + " using calib.txt");
    }
    poses_ = std::move(poses);
    info_.has_poses = true;
  }
  if (times_ns_.empty()) {
    for (std::size_t i = 0; i < n; ++i) {
      times_ns_.push_back(SecondsToNs(static_cast<double>(i) * kKittiFramePeriodS));
    }
    info_.timestamps_source = "frame index * 0.1 s (no times.txt)";
    info_.notes.push_back("times.txt is absent: frame i is at i * 0.1 s (KITTI's 10 Hz)");
  }
  if (poses_) {
    for (std::size_t i = 0; i < n; ++i) (*poses_)[i].t_ns = times_ns_[i];
  }

  // The first pair fixes the image size; both images must agree.
  cv::Mat right_gray;
  ReadGrayAndColor(right_paths_[0], &right_gray, nullptr);
  Frame first;
  ReadGrayAndColor(left_paths_[0], &first.gray, options.load_color ? &first.color : nullptr);
  RequireImageSize(right_gray, first.gray.cols, first.gray.rows, right_paths_[0], "right image",
                   "size of the left image " + left_paths_[0]);
  rig.left.width = rig.right.width = first.gray.cols;
  rig.left.height = rig.right.height = first.gray.rows;
  rig.Check(calib_path);
  first.id = FrameId(0);
  first.t_ns = times_ns_[0];
  first.gray_right = right_gray;
  first.source = left_paths_[0];
  if (poses_) first.T_w_c = (*poses_)[0].T_w_c;
  first_frame_ = std::move(first);

  info_.camera = rig.left;
  info_.stereo = rig;
  info_.has_depth = false;
  info_.has_color = !first_frame_.color.empty();
  info_.depth_encoding = "stereo (disparity from the pair)";
}

Frame KittiReader::Decode(std::size_t index) const {
  Frame frame;
  frame.id = FrameId(static_cast<std::int64_t>(index));
  frame.t_ns = times_ns_[index];
  frame.source = left_paths_[index];
  ReadGrayAndColor(left_paths_[index], &frame.gray, options_.load_color ? &frame.color : nullptr);
  ReadGrayAndColor(right_paths_[index], &frame.gray_right, nullptr);
  const Camera& c = info_.camera;
  const std::string expected = "size of the first frame";
  RequireImageSize(frame.gray, c.width, c.height, left_paths_[index], "left image", expected);
  RequireImageSize(frame.gray_right, c.width, c.height, right_paths_[index], "right image",
                   expected);
  if (poses_) frame.T_w_c = (*poses_)[index].T_w_c;
  return frame;
}

Frame KittiReader::Read(std::size_t index) const {
  if (index >= info_.num_frames) {
    throw std::out_of_range("KittiReader::Read: frame " + std::to_string(index) + " of " +
                            std::to_string(info_.num_frames));
  }
  return index == 0 ? CloneFrame(first_frame_) : Decode(index);
}

}  // namespace dg
