#include "io/sevenscenes_reader.h"

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <regex>
#include <stdexcept>

#include "core/error.h"
#include "io/image_io.h"
#include "io/text_file.h"

namespace fs = std::filesystem;

namespace dg {

namespace {

// 7-Scenes was recorded with a Kinect at 30 Hz; the folder has no timestamps, so frame n is
// stamped n / 30 s (docs/datasets.md).
constexpr double kFrameRateHz = 30.0;
// Depth PNG in millimetres; 0 and 65535 mean "no measurement" (ALGORITHMS.md §1, linear).
constexpr double kDepthScale = 0.001;
constexpr double kInvalidDepth = 65535.0;

std::vector<std::array<double, 4>> ReadRows(const std::string& path, std::size_t rows,
                                            std::size_t cols, std::vector<int>* line_numbers) {
  const std::vector<TextLine> lines = ReadTextLines(path);
  if (lines.size() != rows) {
    throw InputError(path, lines.size() > rows ? lines[rows].number : 0,
                     "expected " + std::to_string(rows) + " lines of " + std::to_string(cols) +
                         " numbers, found " + std::to_string(lines.size()) + " lines");
  }
  std::vector<std::array<double, 4>> values(rows);
  for (std::size_t r = 0; r < rows; ++r) {
    RequireFieldCount(path, lines[r], cols);
    for (std::size_t c = 0; c < cols; ++c) values[r][c] = ParseDouble(path, lines[r], c);
    line_numbers->push_back(lines[r].number);
  }
  return values;
}

std::string FrameName(long long number, int digits, const char* suffix) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "frame-%0*lld.%s", digits, number, suffix);
  return buffer;
}

}  // namespace

Pose ReadPoseMatrix4x4File(const std::string& path, double rotation_tolerance) {
  std::vector<int> lines;
  const auto m = ReadRows(path, 4, 4, &lines);
  const double expected[4] = {0.0, 0.0, 0.0, 1.0};
  for (int c = 0; c < 4; ++c) {
    if (std::abs(m[3][c] - expected[c]) > 1e-6) {
      throw InputError(path, lines[3], "last row of the 4x4 pose must be 0 0 0 1");
    }
  }
  double m34[12];
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) m34[r * 4 + c] = m[r][c];
  }
  return PoseFrom3x4(m34, path, lines[0], rotation_tolerance);
}

Camera ReadIntrinsicMatrix3x3File(const std::string& path) {
  std::vector<int> lines;
  const auto K = ReadRows(path, 3, 3, &lines);
  if (K[0][1] != 0.0) throw InputError(path, lines[0], "skew K[0,1] must be 0");
  if (K[1][0] != 0.0) throw InputError(path, lines[1], "K[1,0] must be 0");
  if (std::abs(K[2][0]) > 1e-9 || std::abs(K[2][1]) > 1e-9 || std::abs(K[2][2] - 1.0) > 1e-9) {
    throw InputError(path, lines[2], "last row of K must be 0 0 1");
  }
  Camera c;
  c.fx = K[0][0];
  c.fy = K[1][1];
  c.cx = K[0][2];
  c.cy = K[1][2];
  return c;
}

SevenScenesReader::SevenScenesReader(const std::string& folder, const DatasetOptions& options)
    : options_(options) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw InputError(folder, "dataset folder is missing");
  info_.type = DatasetType::kSevenScenes;
  info_.path = folder;

  // Collect frame-N.{color.jpg|color.png|depth.png|pose.txt}.
  static const std::regex kPattern(R"(frame-(\d+)\.(color\.jpg|color\.png|depth\.png|pose\.txt))");
  std::map<long long, std::string> depth, pose, color;
  int digits = 6;
  for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    std::smatch match;
    if (!std::regex_match(name, match, kPattern)) continue;
    const long long number = std::stoll(match[1].str());
    digits = static_cast<int>(match[1].length());
    const std::string kind = match[2].str();
    const std::string path = it->path().string();
    if (kind == "depth.png") {
      depth[number] = path;
    } else if (kind == "pose.txt") {
      pose[number] = path;
    } else if (!color.count(number) || kind == "color.png") {
      color[number] = path;  // a lossless .png wins over a .jpg of the same frame
    }
  }
  if (ec) throw InputError(folder, "cannot list folder: " + ec.message());
  if (depth.empty()) throw InputError(folder, "no frame-XXXXXX.depth.png files");
  long long first = depth.begin()->first;
  long long last = depth.rbegin()->first;
  for (const auto* m : {&pose, &color}) {
    if (!m->empty()) {
      first = std::min(first, m->begin()->first);
      last = std::max(last, m->rbegin()->first);
    }
  }
  const bool has_color_files = !color.empty();
  auto require = [&](const std::map<long long, std::string>& m, long long n, const char* suffix) {
    const auto it = m.find(n);
    if (it == m.end()) {
      throw InputError((fs::path(folder) / FrameName(n, digits, suffix)).string(),
                       "file is missing: frames must be consecutive from frame " +
                           std::to_string(first) + " to frame " + std::to_string(last));
    }
    return it->second;
  };
  for (long long n = first; n <= last; ++n) {
    depth_paths_.push_back(require(depth, n, "depth.png"));
    const std::string pose_path = require(pose, n, "pose.txt");
    poses_.Add(SecondsToNs(static_cast<double>(n) / kFrameRateHz),
               ReadPoseMatrix4x4File(pose_path, options.rotation_tolerance));
    if (has_color_files) color_paths_.push_back(require(color, n, "color.jpg"));
  }
  info_.num_frames = depth_paths_.size();
  info_.has_poses = true;
  info_.timestamps_source = "frame number / 30 s (7-Scenes has no timestamps)";
  if (first != 0) {
    info_.notes.push_back("frames start at number " + std::to_string(first) +
                          "; frame number n is stamped n / 30 s");
  }

  const std::string intrinsics_path = (fs::path(folder) / "camera-intrinsics.txt").string();
  info_.camera = ReadIntrinsicMatrix3x3File(intrinsics_path);
  info_.intrinsics_source = "camera-intrinsics.txt";

  // The first depth image fixes the size; colour must agree.
  const cv::Mat raw0 = ReadImageUnchanged(depth_paths_[0]);
  info_.camera.width = raw0.cols;
  info_.camera.height = raw0.rows;
  info_.camera.Check(intrinsics_path);
  first_frame_ = Decode(0, raw0);
  info_.has_depth = true;
  info_.has_color = !first_frame_.color.empty();
  info_.depth_encoding = "png16 mm (z = v / 1000 m, 0 and 65535 invalid)";
}

Frame SevenScenesReader::Decode(std::size_t index, cv::Mat raw) const {
  Frame frame;
  frame.id = FrameId(static_cast<std::int64_t>(index));
  frame.t_ns = poses_[index].t_ns;
  frame.T_w_c = poses_[index].T_w_c;
  const std::string& depth_path = depth_paths_[index];
  frame.source = depth_path;
  if (raw.empty()) raw = ReadImageUnchanged(depth_path);
  if (raw.type() != CV_16UC1) {
    throw InputError(depth_path, "expected a 16-bit single-channel depth PNG in millimetres, got " +
                                     DescribeMatType(raw.type()));
  }
  const Camera& c = info_.camera;
  RequireImageSize(raw, c.width, c.height, depth_path, "depth image", "size of the first frame");
  DepthDecoding decoding;
  decoding.scale = kDepthScale;
  decoding.invalid_values = {kInvalidDepth};
  frame.depth = DecodeDepth(raw, decoding, depth_path);
  if (!color_paths_.empty()) {
    const std::string& color_path = color_paths_[index];
    ReadColorOfDepthFrame(color_path, depth_path, c, options_.load_color, "colour image", &frame);
  }
  return frame;
}

Frame SevenScenesReader::Read(std::size_t index) const {
  if (index >= info_.num_frames) {
    throw std::out_of_range("SevenScenesReader::Read: frame " + std::to_string(index) + " of " +
                            std::to_string(info_.num_frames));
  }
  return index == 0 ? CloneFrame(first_frame_) : Decode(index);
}

}  // namespace dg
