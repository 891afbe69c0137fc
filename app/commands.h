#pragma once
// Subcommands of the `dualgrid` CLI. Each Run* returns the process exit code; bad input is
// reported by throwing dg::InputError, which main() turns into one line on stderr and exit 2.

#include <CLI/App.hpp>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace dg::cli {

constexpr int kExitOk = 0;
constexpr int kExitFailure = 1;         ///< runtime failure (e.g. an output could not be written)
constexpr int kExitBadInput = 2;        ///< bad flags, config or input data
constexpr int kExitNotImplemented = 3;  ///< subcommand exists in the CLI but is not built yet

struct InfoArgs {
  std::string data_path;
  std::string format;         ///< empty = detect
  std::string camera_preset;  ///< TUM/ICL folders without camera.txt
  std::string camera;         ///< "fx fy cx cy width height", overrides the preset
  bool json = false;          ///< print JSON instead of text
};

int RunInfo(const InfoArgs& args);

struct SynthArgs {
  CLI::App* command = nullptr;  ///< set by AddSynthCommand
  std::string scene = "room";
  int frames = 300;
  std::string trajectory = "orbit";
  std::string noise = "none";
  double gaussian_sigma_m = 0.005;
  bool kinect_legacy_offset = false;
  double stereo_sigma_px = 0.3;
  double stereo_baseline_m = 0.12;
  double outliers = 0.0;
  double image_noise = -1.0;
  double pose_noise = 0.0;
  double pose_drift = 0.0;
  std::string format = "tum";
  std::uint64_t seed = 1;
  std::string out;
  bool no_mesh = false;
};

void AddSynthCommand(CLI::App* app, SynthArgs* args);
int RunSynth(const SynthArgs& args);

struct EvalArgs {
  CLI::App* surface = nullptr;  ///< set by AddEvalCommand
  CLI::App* traj = nullptr;
  std::string gt;
  std::string mesh;
  std::string est;
  std::string out;
  long samples = 1'000'000;
  double max_error_m = 0.05;
  std::uint64_t seed = 1;
  std::string format = "auto";
  std::string align = "se3";
  std::string gt_times;
  std::string est_times;
  double max_dt_s = 0.02;
  bool no_plots = false;
};

void AddEvalCommand(CLI::App* app, EvalArgs* args);
int RunEval(const EvalArgs& args);

struct BenchArgs {
  CLI::App* render = nullptr;  ///< set by AddBenchCommand
  CLI::App* sorf = nullptr;
  CLI::App* integrate = nullptr;
  CLI::App* mapping = nullptr;
  /// Further subcommands main() routes to RunBench: `mapping` and the ones not implemented yet.
  std::vector<CLI::App*> stubs;
  std::string scene = "room";
  int frames = 30;
  double outlier_rate = 0.02;
  double voxel_size_m = 0.01;
  double noise_sigma_m = 0.01;
  std::string out;
  // --- bench mapping ---
  int mapping_frames = 20;               ///< frames of the synthetic room orbit
  int sor_frames = 3;                    ///< labelled clouds for SORF vs PCL SOR
  std::string mapping_noise = "kinect";  ///< depth noise model (none|gaussian|kinect|stereo)
  /// Output folder: bench_mapping.json, the frame and cloud files, the Open3D meshes.
  std::string mapping_out = "out/bench_mapping";
  std::string peers_dir;  ///< folder of dg_bench_*; empty = next to the dualgrid binary
  std::vector<double> mapping_voxel_sizes_m = {0.01, 0.02};
  std::vector<int> mapping_threads = {1, 2};
};

void AddBenchCommand(CLI::App* app, BenchArgs* args);
int RunBench(const BenchArgs& args);

struct FuseArgs {
  CLI::App* command = nullptr;  ///< set by AddFuseCommand
  std::string data;
  std::string out;
  std::string config;
  std::vector<std::string> sets;
  std::string integrator;
  std::string voxel_size;
  std::string format;
  std::string camera_preset;
  std::string poses;
  bool print_config = false;
};

void AddFuseCommand(CLI::App* app, FuseArgs* args);
int RunFuse(const FuseArgs& args);

// `dualgrid experiment convergence|farsighted|noise-room` (app/experiment_command.cc).
struct ExperimentArgs {
  CLI::App* command = nullptr;  ///< the `experiment` parent; set by AddExperimentCommand
  std::string out;
};

void AddExperimentCommand(CLI::App* app, ExperimentArgs* args);
int RunExperiment(const ExperimentArgs& args);

// `dualgrid track` (app/track_command.cc).
struct TrackArgs {
  CLI::App* command = nullptr;  ///< set by AddTrackCommand
  std::string data;
  std::string out;
  std::string config;
  std::vector<std::string> sets;
  std::string format;
  std::string camera_preset;
  int max_frames = 0;  ///< 0 = all
  bool print_config = false;
};

void AddTrackCommand(CLI::App* app, TrackArgs* args);
int RunTrack(const TrackArgs& args);

}  // namespace dg::cli
