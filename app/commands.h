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
constexpr int kExitInterrupted = 130;   ///< `run` stopped by SIGINT; outputs were written
constexpr int kExitTerminated = 143;    ///< `run` stopped by SIGTERM; outputs were written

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
  double resolution_scale = 1.0;  ///< of the scene's default camera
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
  // --- bench integrate ---
  std::vector<std::string> integrators = {"weighted", "rls", "rfusion"};  ///< first = baseline
  std::vector<std::string> sets;  ///< mapping config keys "key=value" (docs/configuration.md)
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

// `dualgrid bench filters` (app/bench_filters_command.cc): SORF vs the support filter vs TVR on
// the same labelled synthetic frames. AddBenchFiltersCommand adds `filters` under the existing
// `bench` (call it after AddBenchCommand).
struct BenchFiltersArgs {
  CLI::App* command = nullptr;  ///< set by AddBenchFiltersCommand
  int frames = 10;
  double outlier_rate = 0.02;
  std::string noise = "kinect";  ///< none | kinect | stereo
  int tvr_iterations = 50;
  double tvr_tv_weight = 1.0;
  double tvr_tgv_weight = 2.0;
  std::vector<std::string> sets;  ///< mapping config keys "key=value" (sorf.*, support.*)
  std::string out;
};

void AddBenchFiltersCommand(CLI::App* app, BenchFiltersArgs* args);
int RunBenchFilters(const BenchFiltersArgs& args);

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

// `dualgrid experiment convergence|farsighted|noise-room` (app/experiment_*.cc,
// docs/experiments.md). Defaults are the settings the docs report.
struct ConvergenceArgs {
  std::string out;
  int instances = 200;             ///< noisy instances fused, 1..N
  double noise_voxels = 5.0;       ///< depth noise sigma in voxels (thesis N(0, 5 tau))
  double voxel_size_m = 0.01;      ///< tau
  double truncation_voxels = 0.0;  ///< mu / tau; 0 = max(3, 3 sigma / tau)
  int rows = 16;                   ///< image rows (the extrusion along y)
  std::string integrators = "weighted,rls,rfusion";
  std::uint64_t seed = 1;
  bool no_plots = false;
};

struct FarsightedArgs {
  std::string out;
  double range_m = 3.0;            ///< camera to the wall centre
  double angle_deg = 30.0;         ///< each camera's view angle to the wall normal (+ and -)
  double voxel_size_m = 0.02;      ///< tau
  double truncation_voxels = 6.0;  ///< mu / tau
  double bias_voxels = 2.0;        ///< far-sighted case: both depths pushed beyond the wall
  double stereo_sigma_px = 0.3;    ///< disparity noise of sigma_z = z^2 sigma_d / (f B)
  double stereo_baseline_m = 0.12;
  std::string integrators = "weighted,rls,rfusion";
  std::uint64_t seed = 1;
  bool no_plots = false;
};

struct NoiseRoomArgs {
  std::string out;
  std::string frames = "6,12,60";
  std::string trajectories = "orbit,walk,loop,fast";
  std::string noise = "none,kinect,stereo";
  std::string integrators = "weighted,rls,rfusion";
  std::string resolution = "320x240";  ///< fx = 525 px scaled with the width
  double voxel_size_m = 0.02;
  /// mu / tau; 0 = per run from the first frame's depth noise (mapping::TruncationForNoise)
  double truncation_voxels = 0.0;
  /// Disparity noise, pixels of this resolution; 0 = 0.3 px at 640 wide, scaled with the width
  /// (so sigma_z in metres does not depend on the resolution).
  double stereo_sigma_px = 0.0;
  double stereo_baseline_m = 0.12;
  long samples = 100'000;  ///< GT samples for completeness
  std::uint64_t seed = 1;
  std::vector<std::string> sets;  ///< mapping config keys "key=value" for the integrators
};

struct ExperimentArgs {
  CLI::App* command = nullptr;  ///< the `experiment` parent; set by AddExperimentCommand
  CLI::App* convergence = nullptr;
  CLI::App* farsighted = nullptr;
  CLI::App* noise_room = nullptr;
  ConvergenceArgs convergence_args;
  FarsightedArgs farsighted_args;
  NoiseRoomArgs noise_room_args;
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

// `dualgrid run` (app/run_command.cc): the whole system.
struct RunArgs {
  CLI::App* command = nullptr;  ///< set by AddRunCommand
  std::string data;
  std::string out;
  std::string config;
  std::vector<std::string> sets;
  std::string format;
  std::string camera_preset;
  bool eval = false;        ///< evaluate against the dataset's ground truth at the end
  bool no_preview = false;  ///< skip preview.png / trajectory.png
  bool print_config = false;
  bool resume = false;  ///< continue from the newest checkpoint in --out/checkpoint
};

void AddRunCommand(CLI::App* app, RunArgs* args);
int RunRun(const RunArgs& args);

// `dualgrid vocabulary` (app/vocabulary_command.cc): trains the loop-closure vocabulary.
struct VocabularyArgs {
  CLI::App* command = nullptr;  ///< set by AddVocabularyCommand
  std::string data;
  std::string out;
  std::string format;
  int max_frames = 0;  ///< 0 = all, else evenly spread
  int branching = 10;
  int levels = 4;
  int max_descriptors = 400000;
  std::uint64_t seed = 1;
};

void AddVocabularyCommand(CLI::App* app, VocabularyArgs* args);
int RunVocabulary(const VocabularyArgs& args);

}  // namespace dg::cli
