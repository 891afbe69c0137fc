#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "app/commands.h"
#include "core/error.h"
#include "io/dataset_reader.h"
#include "io/trajectory_io.h"

namespace dg::cli {

namespace {

Camera ParseCameraFlag(const std::string& text) {
  std::istringstream ss(text);
  Camera c;
  if (!(ss >> c.fx >> c.fy >> c.cx >> c.cy >> c.width >> c.height)) {
    throw InputError(ErrorContext{"--camera", 0, ""},
                     "expected 'fx fy cx cy width height', got '" + text + "'");
  }
  c.Check("--camera");
  return c;
}

nlohmann::json CameraJson(const Camera& c) {
  return {{"fx", c.fx}, {"fy", c.fy},       {"cx", c.cx},
          {"cy", c.cy}, {"width", c.width}, {"height", c.height}};
}

namespace fs = std::filesystem;

nlohmann::json TrajectoryFacts(const std::string& path) {
  TrajectoryFileInfo file_info;
  TrajectoryReadOptions options;
  options.drop_duplicate_timestamps = true;
  const Trajectory t = ReadTrajectory(path, options, &file_info);
  nlohmann::json j;
  j["path"] = path;
  j["type"] = "trajectory";
  j["format"] = TrajectoryFormatName(file_info.format);
  j["poses"] = t.size();
  j["length_m"] = t.LengthM();
  j["timestamps"] = file_info.has_timestamps;
  j["duplicate_timestamps_dropped"] = file_info.duplicates_dropped;
  if (file_info.has_timestamps && t.size() >= 2) {
    j["duration_s"] = NsToSeconds(t[t.size() - 1].t_ns - t[0].t_ns);
  }
  return j;
}

void PrintTrajectoryFacts(const nlohmann::json& j) {
  std::printf("%-34s %-14s %6zu poses  %9.1f m",
              fs::path(j["path"].get<std::string>()).filename().c_str(),
              j["format"].get<std::string>().c_str(), j["poses"].get<std::size_t>(),
              j["length_m"].get<double>());
  if (j.contains("duration_s")) std::printf("  %8.1f s", j["duration_s"].get<double>());
  if (const auto d = j["duplicate_timestamps_dropped"].get<std::size_t>(); d > 0) {
    std::printf("  (%zu repeated timestamps dropped)", d);
  }
  std::printf("\n");
}

// A rectified stereo pair with ground-truth disparity (Middlebury layout: left, right, disp_left).
std::optional<nlohmann::json> StereoPairFacts(const std::string& dir) {
  const fs::path d(dir);
  if (!fs::exists(d / "left.png") || !fs::exists(d / "right.png")) return std::nullopt;
  const cv::Mat left = cv::imread((d / "left.png").string(), cv::IMREAD_UNCHANGED);
  const cv::Mat right = cv::imread((d / "right.png").string(), cv::IMREAD_UNCHANGED);
  if (left.empty()) throw InputError((d / "left.png").string(), "cannot decode image");
  if (right.empty()) throw InputError((d / "right.png").string(), "cannot decode image");
  if (left.size() != right.size()) {
    throw InputError((d / "right.png").string(), "size differs from left.png");
  }
  nlohmann::json j;
  j["path"] = dir;
  j["type"] = "stereo_pair";
  j["resolution"] = {left.cols, left.rows};
  j["channels"] = left.channels();
  for (const char* name : {"disp_left.tif", "disp_right.tif"}) {
    if (!fs::exists(d / name)) continue;
    const cv::Mat disp = cv::imread((d / name).string(), cv::IMREAD_UNCHANGED);
    if (disp.empty()) throw InputError((d / name).string(), "cannot decode disparity image");
    cv::Mat disp_f;
    disp.convertTo(disp_f, CV_32F);
    double lo = 0, hi = 0;
    cv::minMaxLoc(disp_f, &lo, &hi, nullptr, nullptr, disp_f > 0);
    j[std::string(name)] = {
        {"min_px", lo}, {"max_px", hi}, {"unknown_px", cv::countNonZero(disp_f <= 0)}};
  }
  j["occlusion_mask"] = fs::exists(d / "occlusion.png");
  return j;
}

// `info` on a file or folder that is not a sequence dataset: a trajectory file, a folder of
// trajectory files, or a stereo pair. Returns false when `path` is none of them.
bool InfoOnOtherData(const std::string& path, bool json) {
  if (fs::is_regular_file(path)) {
    const nlohmann::json j = TrajectoryFacts(path);
    if (json) {
      std::printf("%s\n", j.dump(2).c_str());
    } else {
      std::printf("trajectory file (%s)\n", j["format"].get<std::string>().c_str());
      PrintTrajectoryFacts(j);
    }
    return true;
  }
  if (!fs::is_directory(path)) return false;
  if (const auto pair = StereoPairFacts(path)) {
    if (json) {
      std::printf("%s\n", pair->dump(2).c_str());
      return true;
    }
    const auto& r = (*pair)["resolution"];
    std::printf("dataset      %s\ntype         stereo pair (left.png / right.png)\n", path.c_str());
    std::printf("resolution   %dx%d, %d channel(s)\n", r[0].get<int>(), r[1].get<int>(),
                (*pair)["channels"].get<int>());
    for (const char* name : {"disp_left.tif", "disp_right.tif"}) {
      if (!pair->contains(name)) continue;
      const auto& d = (*pair)[name];
      std::printf("ground truth %s: disparity %.2f..%.2f px, %d unknown pixels\n", name,
                  d["min_px"].get<double>(), d["max_px"].get<double>(), d["unknown_px"].get<int>());
    }
    std::printf("calibration  none (rectified pair; no focal length or baseline)\n");
    return true;
  }
  std::vector<std::string> files;
  for (const auto& entry : fs::directory_iterator(path)) {
    const std::string ext = entry.path().extension().string();
    if (entry.is_regular_file() && (ext == ".txt" || ext == ".csv" || ext == ".tum")) {
      files.push_back(entry.path().string());
    }
  }
  std::sort(files.begin(), files.end());
  nlohmann::json list = nlohmann::json::array();
  std::vector<std::string> skipped;
  for (const std::string& f : files) {
    try {
      list.push_back(TrajectoryFacts(f));
    } catch (const InputError& e) {
      skipped.push_back(fs::path(f).filename().string() + ": " + e.reason());
    }
  }
  if (list.empty()) return false;
  if (json) {
    std::printf("%s\n", nlohmann::json{{"path", path},
                                       {"type", "trajectories"},
                                       {"files", list},
                                       {"not_trajectories", skipped}}
                            .dump(2)
                            .c_str());
    return true;
  }
  std::printf("folder of trajectory files: %s\n", path.c_str());
  for (const auto& j : list) PrintTrajectoryFacts(j);
  for (const std::string& s : skipped) std::printf("not a trajectory: %s\n", s.c_str());
  return true;
}

}  // namespace

int RunInfo(const InfoArgs& args) {
  if (args.format.empty()) {
    try {
      DetectDatasetType(args.data_path);
    } catch (const InputError&) {
      if (InfoOnOtherData(args.data_path, args.json)) return kExitOk;
      throw;
    }
  }
  DatasetOptions options;
  options.camera_preset = args.camera_preset;
  if (!args.camera.empty()) options.camera = ParseCameraFlag(args.camera);
  std::optional<DatasetType> type;
  if (!args.format.empty()) type = ParseDatasetType(args.format);
  const auto reader = OpenDataset(args.data_path, options, type);
  const DatasetInfo& info = reader->Info();

  // Decode the first frame: proves the images are readable and their sizes match the intrinsics.
  if (info.num_frames > 0) reader->Read(0);

  nlohmann::json j;
  j["path"] = info.path;
  j["type"] = DatasetTypeName(info.type);
  j["frames"] = info.num_frames;
  j["resolution"] = {info.camera.width, info.camera.height};
  j["intrinsics"] = CameraJson(info.camera);
  j["intrinsics_source"] = info.intrinsics_source;
  j["stereo"] = info.stereo.has_value();
  if (info.stereo) j["baseline_m"] = info.stereo->baseline_m;
  j["depth"] = info.has_depth;
  if (info.has_depth) j["depth_encoding"] = info.depth_encoding;
  j["color"] = info.has_color;
  j["poses"] = info.has_poses;
  j["timestamps_source"] = info.timestamps_source;
  j["frames_dropped_no_pose"] = info.frames_dropped_no_pose;
  j["notes"] = info.notes;
  if (info.has_poses) {
    if (const auto poses = reader->Poses()) {
      j["trajectory_length_m"] = poses->LengthM();
      if (poses->size() >= 2) {
        j["duration_s"] = NsToSeconds((*poses)[poses->size() - 1].t_ns - (*poses)[0].t_ns);
      }
    }
  }

  if (args.json) {
    std::printf("%s\n", j.dump(2).c_str());
    return kExitOk;
  }
  const Camera& c = info.camera;
  std::printf("dataset      %s\n", info.path.c_str());
  std::printf("type         %s\n", DatasetTypeName(info.type));
  std::printf("frames       %zu\n", info.num_frames);
  std::printf("resolution   %dx%d\n", c.width, c.height);
  std::printf("intrinsics   fx=%.4f fy=%.4f cx=%.4f cy=%.4f  (from %s)\n", c.fx, c.fy, c.cx, c.cy,
              info.intrinsics_source.c_str());
  if (info.stereo) {
    std::printf("stereo       yes, baseline %.4f m\n", info.stereo->baseline_m);
  } else {
    std::printf("stereo       no\n");
  }
  std::printf("depth        %s\n", info.has_depth ? info.depth_encoding.c_str() : "no");
  std::printf("colour       %s\n", info.has_color ? "yes" : "no");
  if (j.contains("trajectory_length_m")) {
    std::printf("poses        yes, %.2f m path", j["trajectory_length_m"].get<double>());
    if (j.contains("duration_s")) std::printf(", %.2f s", j["duration_s"].get<double>());
    std::printf("\n");
  } else {
    std::printf("poses        no\n");
  }
  std::printf("timestamps   %s\n", info.timestamps_source.c_str());
  if (info.frames_dropped_no_pose > 0) {
    std::printf("dropped      %zu frames without a ground-truth pose\n",
                info.frames_dropped_no_pose);
  }
  for (const std::string& note : info.notes) std::printf("note         %s\n", note.c_str());
  return kExitOk;
}

}  // namespace dg::cli
