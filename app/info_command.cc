#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>

#include "app/commands.h"
#include "core/error.h"
#include "io/dataset_reader.h"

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
  return {{"fx", c.fx}, {"fy", c.fy}, {"cx", c.cx}, {"cy", c.cy},
          {"width", c.width}, {"height", c.height}};
}

}  // namespace

int RunInfo(const InfoArgs& args) {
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
  return kExitOk;
}

}  // namespace dg::cli
