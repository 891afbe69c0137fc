#pragma once
// Internal to the `dualgrid experiment` command (app/experiment_*.cc, docs/experiments.md):
// helpers shared by the experiments and their entry points.

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "app/commands.h"

namespace dg::cli::experiment {

/// "a,b,c" -> {"a", "b", "c"} (spaces trimmed). Throws InputError(key) for an empty list or item.
std::vector<std::string> SplitList(const std::string& text, const std::string& key);
/// A list of positive integers; throws InputError(key) naming the bad item.
std::vector<int> ParsePositiveInts(const std::string& text, const std::string& key);
/// Each item must be one of `allowed`; throws InputError(key) listing them.
void CheckItems(const std::vector<std::string>& items, const std::vector<std::string>& allowed,
                const std::string& key);

/// Writes `content` to `path` atomically (io/atomic_file.h).
void WriteText(const std::string& path, const std::string& content);
/// Sets key `experiment` of <out_dir>/experiment.json to `summary` (other experiments' entries in
/// the same folder are kept), written atomically.
void UpdateSummary(const std::string& out_dir, const std::string& experiment,
                   const nlohmann::json& summary);
/// Runs `/usr/bin/python3 scripts/plot_experiment.py <kind> <dir>`; false (with a warning that
/// names what is missing) when python3 or matplotlib is not there. CSV and JSON stay valid.
bool RunPlot(const std::string& kind, const std::string& dir);

/// printf-style formatting into a std::string.
std::string Format(const char* format, ...) __attribute__((format(printf, 1, 2)));

/// The p-th percentile (0..100, nearest rank) of `values`; 0 when empty.
double Percentile(std::vector<double> values, double p);

/// `dualgrid experiment pose-noise` (app/experiment_pose_noise.cc, ALGORITHMS.md §13): injected
/// pose noise x {plain, pose-aware} weights on the synthetic room. Defaults are the settings
/// docs/experiments.md reports.
struct PoseNoiseArgs {
  std::string out;
  std::string levels_cm = "0,0.5,1,2,4";  ///< sigma_t of the noisy frames, centimetres
  /// sigma_theta = this x sigma_t, rad per metre (0.5: at 2 m depth the rotation moves a point
  /// as far as the translation)
  double rotation_per_translation = 0.5;
  double noisy_fraction = 0.5;  ///< share of frames with the full level (seeded random choice)
  double quiet_ratio = 0.1;     ///< sigma of the other frames / sigma of the noisy ones
  int frames = 48;              ///< frames per trajectory
  std::string trajectories = "orbit,walk";
  std::string depth_noise = "kinect";  ///< none | kinect | stereo
  std::string integrators = "rfusion";
  std::string resolution = "320x240";  ///< fx = 525 px scaled with the width
  double voxel_size_m = 0.02;
  double truncation_voxels = 0.0;  ///< mu / tau; 0 = from the first frame's depth noise
  /// sigma_z the constant weights stand for in the pose-aware runs (noise_reference_sigma_m),
  /// metres; 0 = the first frame's depth-noise estimate, at least 1 mm
  double depth_sigma_m = 0.0;
  /// W_min of the second mesh of every run (units of measurements with sigma_z noise): drops
  /// what only uncertain frames saw in the pose-aware runs (plain constant weights: W >= 1)
  double min_weight = 0.25;
  long samples = 100'000;  ///< GT samples for completeness
  std::uint64_t seed = 1;
  bool no_plots = false;
};

int RunConvergence(const ConvergenceArgs& args);
int RunFarsighted(const FarsightedArgs& args);
int RunNoiseRoom(const NoiseRoomArgs& args);
int RunPoseNoise(const PoseNoiseArgs& args);

}  // namespace dg::cli::experiment
