// `dualgrid experiment ...`: the thesis experiments of ALGORITHMS.md §9 (issue 4,
// docs/experiments.md). This file holds the CLI and the shared helpers; the experiments live in
// app/experiment_{convergence,farsighted,noise_room,pose_noise}.cc.

#include <algorithm>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "app/commands.h"
#include "app/experiment_internal.h"
#include "core/error.h"
#include "core/log.h"
#include "io/atomic_file.h"
#include "io/json_io.h"

namespace dg::cli {

namespace experiment {

std::vector<std::string> SplitList(const std::string& text, const std::string& key) {
  std::vector<std::string> items;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    const auto b = item.find_first_not_of(" \t");
    const auto e = item.find_last_not_of(" \t");
    if (b == std::string::npos) {
      throw InputError(ErrorContext{"", 0, key}, "empty item in list '" + text + "'");
    }
    items.push_back(item.substr(b, e - b + 1));
  }
  if (items.empty()) throw InputError(ErrorContext{"", 0, key}, "empty list");
  return items;
}

std::vector<int> ParsePositiveInts(const std::string& text, const std::string& key) {
  std::vector<int> values;
  for (const std::string& item : SplitList(text, key)) {
    char* end = nullptr;
    const long v = std::strtol(item.c_str(), &end, 10);
    if (end == item.c_str() || *end != '\0' || v < 1 || v > 100000) {
      throw InputError(ErrorContext{"", 0, key},
                       "'" + item + "' is not a positive integer (<= 100000)");
    }
    values.push_back(static_cast<int>(v));
  }
  return values;
}

void CheckItems(const std::vector<std::string>& items, const std::vector<std::string>& allowed,
                const std::string& key) {
  for (const std::string& item : items) {
    if (std::find(allowed.begin(), allowed.end(), item) != allowed.end()) continue;
    std::string names;
    for (const std::string& a : allowed) names += (names.empty() ? "" : " | ") + a;
    throw InputError(ErrorContext{"", 0, key}, "unknown value '" + item + "' (" + names + ")");
  }
}

void WriteText(const std::string& path, const std::string& content) {
  WriteFileAtomically(path, [&](std::ostream& out) { out << content; });
}

void UpdateSummary(const std::string& out_dir, const std::string& name,
                   const nlohmann::json& summary) {
  const std::string path = out_dir + "/experiment.json";
  nlohmann::json all = nlohmann::json::object();
  if (std::filesystem::exists(path)) {
    try {
      all = ReadJson(path);
      if (!all.is_object()) all = nlohmann::json::object();
    } catch (const InputError&) {
      Log().warn("{} was not valid JSON; it is replaced", path);
      all = nlohmann::json::object();
    }
  }
  all[name] = summary;
  WriteJson(path, all);
}

namespace {
std::string Quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}
}  // namespace

bool RunPlot(const std::string& kind, const std::string& dir) {
  const char* env = std::getenv("DG_SCRIPTS_DIR");
  const std::string script =
      std::string(env && *env ? env : DG_SCRIPTS_DIR) + "/plot_experiment.py";
  if (!std::filesystem::exists(script)) {
    Log().warn("plot skipped: {} not found (set DG_SCRIPTS_DIR)", script);
    return false;
  }
  const std::string command = "/usr/bin/python3 " + Quote(script) + " " + kind + " " + Quote(dir);
  if (std::system(command.c_str()) != 0) {
    Log().warn("plot skipped: '{}' failed (needs /usr/bin/python3 with python3-matplotlib)",
               command);
    return false;
  }
  return true;
}

std::string Format(const char* format, ...) {
  char buffer[1024];
  va_list args;
  va_start(args, format);
  std::vsnprintf(buffer, sizeof(buffer), format, args);
  va_end(args);
  return buffer;
}

double Percentile(std::vector<double> values, double p) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const auto i = static_cast<std::size_t>(std::clamp(p / 100.0 * static_cast<double>(values.size()),
                                                     0.0, static_cast<double>(values.size() - 1)));
  return values[i];
}

}  // namespace experiment

namespace {
struct PoseNoiseCommand {
  CLI::App* command = nullptr;
  experiment::PoseNoiseArgs args;
};
PoseNoiseCommand& PoseNoiseState() {
  static PoseNoiseCommand state;
  return state;
}
}  // namespace

void AddExperimentCommand(CLI::App* app, ExperimentArgs* args) {
  args->command =
      app->add_subcommand("experiment", "Reproduce the thesis experiments (docs/experiments.md)");
  args->command->require_subcommand(1);

  ConvergenceArgs& c = args->convergence_args;
  CLI::App* conv = args->command->add_subcommand(
      "convergence",
      "1-D/2-D piecewise signal: mean absolute surface error vs noisy instances fused");
  conv->add_option("--out", c.out, "Output folder")->required();
  conv->add_option("--instances", c.instances, "Noisy instances to fuse")->capture_default_str();
  conv->add_option("--noise-voxels", c.noise_voxels, "Depth noise sigma, voxels")
      ->capture_default_str();
  conv->add_option("--voxel-size", c.voxel_size_m, "Voxel edge tau, m")->capture_default_str();
  conv->add_option("--truncation-voxels", c.truncation_voxels,
                   "Truncation mu in voxels (0 = max(3, 3 sigma))")
      ->capture_default_str();
  conv->add_option("--rows", c.rows, "Image rows (extrusion along y)")->capture_default_str();
  conv->add_option("--integrators", c.integrators, "Comma list of weighted | rls | rfusion")
      ->capture_default_str();
  conv->add_option("--seed", c.seed, "Noise seed")->capture_default_str();
  conv->add_flag("--no-plots", c.no_plots, "Skip the PNG");
  args->convergence = conv;

  FarsightedArgs& f = args->farsighted_args;
  CLI::App* far = args->command->add_subcommand(
      "farsighted", "Two long-range oblique stereo measurements of a wall (thesis Fig. 5.8)");
  far->add_option("--out", f.out, "Output folder")->required();
  far->add_option("--range", f.range_m, "Camera to wall centre, m")->capture_default_str();
  far->add_option("--angle", f.angle_deg, "View angle to the wall normal, degrees")
      ->capture_default_str();
  far->add_option("--voxel-size", f.voxel_size_m, "Voxel edge tau, m")->capture_default_str();
  far->add_option("--truncation-voxels", f.truncation_voxels, "Truncation mu in voxels")
      ->capture_default_str();
  far->add_option("--bias-voxels", f.bias_voxels,
                  "Far-sighted case: depth bias beyond the wall, voxels")
      ->capture_default_str();
  far->add_option("--stereo-sigma-px", f.stereo_sigma_px, "Disparity noise, px")
      ->capture_default_str();
  far->add_option("--baseline", f.stereo_baseline_m, "Stereo baseline, m")->capture_default_str();
  far->add_option("--integrators", f.integrators, "Comma list of weighted | rls | rfusion")
      ->capture_default_str();
  far->add_option("--seed", f.seed, "Noise seed")->capture_default_str();
  far->add_flag("--no-plots", f.no_plots, "Skip the PNG");
  args->farsighted = far;

  NoiseRoomArgs& n = args->noise_room_args;
  CLI::App* room = args->command->add_subcommand(
      "noise-room",
      "Synthetic room, clean / Kinect / stereo noise: accuracy and completeness "
      "(thesis Table 6.1)");
  room->add_option("--out", n.out, "Output folder")->required();
  room->add_option("--frames", n.frames, "Comma list of frame counts per trajectory")
      ->capture_default_str();
  room->add_option("--trajectories", n.trajectories, "Comma list of orbit | walk | loop | fast")
      ->capture_default_str();
  room->add_option("--noise", n.noise, "Comma list of none | kinect | stereo")
      ->capture_default_str();
  room->add_option("--integrators", n.integrators, "Comma list of weighted | rls | rfusion")
      ->capture_default_str();
  room->add_option("--resolution", n.resolution, "WxH; fx = 525 px * W / 640")
      ->capture_default_str();
  room->add_option("--voxel-size", n.voxel_size_m, "Voxel edge tau, m")->capture_default_str();
  room->add_option("--truncation-voxels", n.truncation_voxels,
                   "Truncation mu in voxels; 0 = per run from the first frame's depth noise, "
                   "max(4, 6 sigma) voxels")
      ->capture_default_str();
  room->add_option("--stereo-sigma-px", n.stereo_sigma_px,
                   "Disparity noise, px (0 = 0.3 px at 640 wide, scaled with the width)")
      ->capture_default_str();
  room->add_option("--baseline", n.stereo_baseline_m, "Stereo baseline, m")->capture_default_str();
  room->add_option("--samples", n.samples, "GT samples for completeness")->capture_default_str();
  room->add_option("--seed", n.seed, "Noise seed")->capture_default_str();
  room->add_option("--set", n.sets,
                   "Override a mapping key of the integrators: key=value (repeatable), e.g. "
                   "rfusion.block_sweeps=2");
  args->noise_room = room;

  // ExperimentArgs (app/commands.h) has no slot for pose-noise yet: its arguments live here,
  // reset whenever the command is registered (one CLI per process; tests build several).
  experiment::PoseNoiseArgs& p = PoseNoiseState().args;
  p = experiment::PoseNoiseArgs{};
  CLI::App* pose = args->command->add_subcommand(
      "pose-noise",
      "Synthetic room with injected pose noise: surface error of plain vs pose-aware weights "
      "(ALGORITHMS.md section 13)");
  pose->add_option("--out", p.out, "Output folder")->required();
  pose->add_option("--levels-cm", p.levels_cm,
                   "Comma list of translation sigmas of the noisy frames, cm")
      ->capture_default_str();
  pose->add_option("--rotation-per-translation", p.rotation_per_translation,
                   "Rotation sigma per translation sigma, rad/m")
      ->capture_default_str();
  pose->add_option("--noisy-fraction", p.noisy_fraction,
                   "Share of frames with the full noise (seeded random choice)")
      ->capture_default_str();
  pose->add_option("--quiet-ratio", p.quiet_ratio,
                   "Noise sigma of the other frames relative to the noisy ones")
      ->capture_default_str();
  pose->add_option("--frames", p.frames, "Frames per trajectory")->capture_default_str();
  pose->add_option("--trajectories", p.trajectories, "Comma list of orbit | walk | loop | fast")
      ->capture_default_str();
  pose->add_option("--depth-noise", p.depth_noise, "none | kinect | stereo")->capture_default_str();
  pose->add_option("--integrators", p.integrators, "Comma list of weighted | rls | rfusion")
      ->capture_default_str();
  pose->add_option("--resolution", p.resolution, "WxH; fx = 525 px * W / 640")
      ->capture_default_str();
  pose->add_option("--voxel-size", p.voxel_size_m, "Voxel edge tau, m")->capture_default_str();
  pose->add_option("--truncation-voxels", p.truncation_voxels,
                   "Truncation mu in voxels; 0 = from the first frame's depth noise")
      ->capture_default_str();
  pose->add_option("--depth-sigma", p.depth_sigma_m,
                   "Depth sigma the constant weights stand for in the pose-aware runs, m "
                   "(0 = estimated from the first frame, >= 1 mm)")
      ->capture_default_str();
  pose->add_option("--min-weight", p.min_weight,
                   "W_min of the second (masked) mesh of every run, units of sigma_z measurements")
      ->capture_default_str();
  pose->add_option("--samples", p.samples, "GT samples for completeness")->capture_default_str();
  pose->add_option("--seed", p.seed, "Noise seed")->capture_default_str();
  pose->add_flag("--no-plots", p.no_plots, "Skip the PNG");
  PoseNoiseState().command = pose;
}

int RunExperiment(const ExperimentArgs& args) {
  if (args.convergence->parsed()) return experiment::RunConvergence(args.convergence_args);
  if (args.farsighted->parsed()) return experiment::RunFarsighted(args.farsighted_args);
  if (args.noise_room->parsed()) return experiment::RunNoiseRoom(args.noise_room_args);
  const PoseNoiseCommand& pose_noise = PoseNoiseState();
  if (pose_noise.command && pose_noise.command->parsed()) {
    return experiment::RunPoseNoise(pose_noise.args);
  }
  return kExitBadInput;  // CLI11 requires one subcommand; not reached
}

}  // namespace dg::cli
