#pragma once
// `dualgrid bench tracking` (app/bench_tracking_command.cc, issue 5): the tracker on one thread
// on real KITTI and a synthetic street rendered on the fly, per-stage medians, frames/s, accuracy
// and keyframe counts, plus the dense stereo cost. Figures go to docs/benchmarks.md.

#include <CLI/App.hpp>
#include <map>
#include <string>
#include <vector>

namespace dg::tracking {
struct TrackerOptions;
}

namespace dg::cli {

struct BenchTrackingArgs {
  CLI::App* command = nullptr;  ///< set by AddBenchTrackingCommand
  /// KITTI stereo folder; skipped with one line when absent; "none" = skip.
  std::string data = "../shared/data/kitti-06-stereo-51";
  int kitti_frames = 0;        ///< 0 = all
  int synthetic_frames = 100;  ///< synthetic street frames tracked (0 = none)
  int dense_frames = 5;        ///< frames timed for dense stereo (0 = none)
  int dense_max_disparity_px = 128;
  std::string config;             ///< tracker YAML (keys: dualgrid track --print-config)
  std::vector<std::string> sets;  ///< tracker overrides key=value
  std::string work_dir;  ///< where the synthetic street is rendered; empty = a removed temp dir
  std::string out;       ///< JSON file (atomic write)
};

/// Adds `tracking` under the existing `bench` (call after AddBenchCommand).
void AddBenchTrackingCommand(CLI::App* app, BenchTrackingArgs* args);
int RunBenchTracking(const BenchTrackingArgs& args);

/// The tracker options of `dualgrid track` (app/track_command.cc): defaults, then the YAML file
/// (if not empty), then the key=value overrides; `values` (optional) receives every key's value.
tracking::TrackerOptions LoadTrackerOptions(const std::string& config_file,
                                            const std::vector<std::string>& sets,
                                            std::map<std::string, std::string>* values = nullptr);

}  // namespace dg::cli
