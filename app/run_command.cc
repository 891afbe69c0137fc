// `dualgrid run`: the whole system (issues 6 and 7, docs/pipeline.md). Tracking (VO or supplied
// poses), fusion into the primary grid, BA and refresh in the background (app/pipeline.h); writes
// mesh.ply, map.vdb, trajectory.{tum,kitti}.txt, report.json, preview.png, trajectory.png.

#include <tbb/global_control.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "app/commands.h"
#include "app/config.h"
#include "app/mapping_setup.h"
#include "app/pipeline.h"
#include "app/plots.h"
#include "app/tracker_config.h"
#include "core/error.h"
#include "core/log.h"
#include "core/timing.h"
#include "eval/reports.h"
#include "eval/surface_eval.h"
#include "eval/trajectory_eval.h"
#include "io/atomic_file.h"
#include "io/dataset_reader.h"
#include "io/json_io.h"
#include "io/ply.h"
#include "io/trajectory_io.h"
#include "mapping/mesh_extraction.h"

namespace dg::cli {

namespace {

std::atomic<bool> g_stop{false};
std::atomic<int> g_signal{0};

extern "C" void OnStopSignal(int signal) {
  g_signal = signal;
  g_stop = true;
  std::signal(signal, SIG_DFL);  // a second Ctrl-C kills at once
}

std::vector<ConfigKey> RunConfigSchema() {
  using T = ConfigType;
  std::vector<ConfigKey> schema = pipeline::MappingConfigSchema();
  const std::vector<ConfigKey> run_keys = {
      {"pose_source", T::kString, "vo",
       "vo (visual odometry from stereo / RGB-D) | supplied (the dataset's poses)"},
      {"threads", T::kInt, "0", "worker threads of the integrators (TBB); 0 = all cores"},
      {"max_frames", T::kInt, "0", "stop after this many frames; 0 = all"},
      {"queue_capacity", T::kInt, "4", "frames buffered between two pipeline threads"},
      {"checkpoint.every_frames", T::kInt, "0",
       "write a checkpoint to OUT/checkpoint after every N frames read; 0 = never"},
      {"checkpoint.keep", T::kBool, "false",
       "keep the checkpoint after a complete run (it is always kept when interrupted)"},
      {"dense_stereo.max_disparity_px", T::kInt, "128", "SGBM disparity range, full-res pixels"},
      {"dense_stereo.block_size_px", T::kInt, "5", "SGBM block edge (odd), pixels"},
      {"dense_stereo.downscale", T::kInt, "2", "SGBM at full / downscale resolution"},
      {"dense_stereo.uniqueness_ratio", T::kInt, "10", "SGBM uniqueness margin, percent"},
      {"dense_stereo.lr_max_difference_px", T::kDouble, "1",
       "left-right check tolerance, pixels (< 0 = off)"},
      {"dense_stereo.speckle_window_px", T::kInt, "100", "speckle blob size removed, pixels"},
      {"dense_stereo.speckle_range_px", T::kInt, "2", "speckle disparity variation, pixels"},
      {"ba.enabled", T::kBool, "true", "bundle adjustment in the background (pose_source vo)"},
      {"ba.local_window_keyframes", T::kInt, "10", "local BA: the newest N keyframes are free"},
      {"ba.local_max_iterations", T::kInt, "10", "local BA: Ceres iterations"},
      {"ba.global_every_keyframes", T::kInt, "0",
       "a global BA every this many keyframes; 0 = only at the end"},
      {"ba.global_at_end", T::kBool, "true", "a global BA after the last frame"},
      {"ba.global_max_keyframes", T::kInt, "2000",
       "a global BA over more keyframes runs as overlapping chunks of this many; 0 = one solve"},
      {"ba.global_chunk_passes", T::kInt, "2",
       "sweeps of a chunked global BA; later ones hold the keyframes after each chunk fixed"},
      {"ba.global_max_iterations", T::kInt, "30", "global BA: Ceres iterations"},
      {"ba.global_linear_solver", T::kString, "sparse_schur",
       "global BA's linear solver: sparse_schur, dense_schur or iterative_schur"},
      {"ba.huber_delta", T::kDouble, "2.45", "Huber scale on normalised residuals"},
      {"ba.correct_tracker", T::kBool, "false",
       "the tracker tracks against the landmark positions of each usable BA"},
      {"ba.covariance", T::kBool, "false",
       "local BA computes each free keyframe's pose covariance (ceres::Covariance) for the "
       "store; a pose-aware refresh fuses with it instead of the tracker's"},
      {"ba.abort_keeps_progress", T::kBool, "true",
       "a local BA stopped by a new keyframe keeps (writes back) its iterations so far"},
      {"ba.cull_single_view_landmarks", T::kBool, "true",
       "landmarks seen by one keyframe leave the BA once no new keyframe can see them "
       "(lossless; bounds the BA state and the global BA)"},
      {"loop.enabled", T::kBool, "true",
       "loop closure: place recognition, verification, pose graph, global BA (pose_source vo)"},
      {"loop.vocabulary", T::kString, "",
       "ORB vocabulary file; empty = configs/vocabulary/orb_street.bin of the installation"},
      {"loop.temporal_window_keyframes", T::kInt, "30",
       "keyframes this close in id are never loop candidates"},
      {"loop.min_score_ratio", T::kDouble, "0.3",
       "a candidate needs this share of the best neighbour's BoW score"},
      {"loop.min_inliers", T::kInt, "30", "verified loops need this many RANSAC inliers"},
      {"loop.ba_window_margin_keyframes", T::kInt, "20",
       "BA after a loop: 0 = every keyframe; N = from N before the match keyframe to the newest"},
      {"loop.ba_max_keyframes", T::kInt, "500",
       "BA after a loop frees at most this many keyframes (the newest); 0 = no bound"},
      {"loop.translation_sigma_per_m", T::kDouble, "0.01",
       "pose graph: translation sigma of a sequential edge per metre between its keyframes"},
      {"loop.rotation_sigma_rad_per_m", T::kDouble, "5e-05",
       "pose graph: rotation sigma of a sequential edge per metre, radians"},
      {"refresh.enabled", T::kBool, "true",
       "re-fuse the keyframes with corrected poses into a secondary grid and swap it in"},
      {"refresh.min_shift_voxels", T::kDouble, "1",
       "refresh when a fused frame's surface would move more than this, voxels "
       "(|dt| + angle x max_depth_m)"},
      {"refresh.at_end", T::kBool, "true",
       "after the final BA, refresh whenever any frame's final pose differs from its pose in "
       "the map"},
      {"refresh.incremental", T::kBool, "false",
       "re-integrate only the frames that moved (weighted integrator; docs/pipeline.md)"},
      {"refresh.incremental_min_translation_m", T::kDouble, "0.01",
       "incremental: a frame moved more than this since it was fused is re-integrated, metres"},
      {"refresh.incremental_min_rotation_deg", T::kDouble, "0.1",
       "incremental: ... or turned more than this, degrees"},
      {"refresh.incremental_verify", T::kBool, "false",
       "incremental: also build the full rebuild and compare (diagnostics, doubles the cost)"},
      {"keyframes.memory_budget_mb", T::kDouble, "1024",
       "compressed keyframe images kept in memory, MB; beyond, spilled to OUT/keyframe_spill"},
      {"keyframes.depth_quantum_m", T::kDouble, "0.001", "stored keyframe depth resolution, m"},
      {"supplied_keyframes.every_frames", T::kInt, "10",
       "pose_source supplied: a keyframe every N frames ..."},
      {"supplied_keyframes.max_translation_m", T::kDouble, "0.3", "... or after this motion, m"},
      {"supplied_keyframes.max_rotation_deg", T::kDouble, "15", "... or this rotation, deg"},
  };
  schema.insert(schema.end(), run_keys.begin(), run_keys.end());
  const std::vector<ConfigKey> tracker = TrackerConfigSchema("tracker.");
  schema.insert(schema.end(), tracker.begin(), tracker.end());
  return schema;
}

int NonNegative(const Config& c, const std::string& key) {
  const int v = c.GetInt(key);
  if (v < 0) throw InputError(ErrorContext{"", 0, key}, "must be >= 0");
  return v;
}

/// The depth of frame 0 (dataset depth or dense stereo), for the automatic truncation.
cv::Mat FirstDepth(const DatasetReader& reader, const tracking::DenseStereoOptions& stereo) {
  if (reader.Info().num_frames == 0) return {};
  const Frame f = reader.Read(0);
  if (f.HasDepth()) return f.depth;
  if (f.IsStereo() && reader.Info().stereo) {
    return tracking::DisparityToDepth(tracking::ComputeDisparity(f.gray, f.gray_right, stereo),
                                      *reader.Info().stereo);
  }
  return {};
}

}  // namespace

void AddRunCommand(CLI::App* app, RunArgs* args) {
  CLI::App* sub = app->add_subcommand(
      "run",
      "Run the whole system: tracking, fusion, bundle adjustment, refresh (docs/pipeline.md)");
  sub->add_option("--data", args->data, "Dataset folder or posed-depth manifest");
  sub->add_option("--out", args->out, "Output folder");
  sub->add_option("--config", args->config, "YAML config (configs/*.yaml, docs/configuration.md)");
  sub->add_option("--set", args->sets, "Override a config key: key=value (repeatable)");
  sub->add_option("--format", args->format, "Dataset layout (default: detect)");
  sub->add_option("--camera-preset", args->camera_preset, "Intrinsics preset for TUM/ICL");
  sub->add_flag("--eval", args->eval,
                "Evaluate against the dataset's ground truth at the end (poses; gt_mesh.ply)");
  sub->add_flag("--no-preview", args->no_preview, "Do not render preview.png / trajectory.png");
  sub->add_flag("--print-config", args->print_config,
                "Print every config key with its default and meaning (YAML), then exit");
  sub->add_flag("--resume", args->resume,
                "Continue from the newest checkpoint in OUT/checkpoint (same config and data; "
                "max_frames may differ)");
  args->command = sub;
}

int RunRun(const RunArgs& args) {
  Config config(RunConfigSchema());
  if (args.print_config) {
    std::printf("%s", config.DescribeYaml().c_str());
    return kExitOk;
  }
  if (args.data.empty()) throw InputError(ErrorContext{"--data", 0, ""}, "is required");
  if (args.out.empty()) throw InputError(ErrorContext{"--out", 0, ""}, "is required");
  config.Load(args.config, args.sets);

  pipeline::PipelineOptions o;
  o.pose_source = pipeline::ParsePoseSource(config.GetString("pose_source"));
  o.integrator = config.GetString("integrator");
  o.integrator_options = pipeline::IntegratorOptionsFrom(config);
  o.filters = pipeline::DepthFilterOptionsFrom(config);
  o.tracker = TrackerOptionsFrom(config, "tracker.");
  o.dense_stereo.max_disparity_px = config.GetInt("dense_stereo.max_disparity_px");
  o.dense_stereo.block_size_px = config.GetInt("dense_stereo.block_size_px");
  o.dense_stereo.downscale = config.GetInt("dense_stereo.downscale");
  o.dense_stereo.uniqueness_ratio = config.GetInt("dense_stereo.uniqueness_ratio");
  o.dense_stereo.lr_max_difference_px = config.GetDouble("dense_stereo.lr_max_difference_px");
  o.dense_stereo.speckle_window_px = config.GetInt("dense_stereo.speckle_window_px");
  o.dense_stereo.speckle_range_px = config.GetInt("dense_stereo.speckle_range_px");
  // The rig's disparity offset is one calibration value for sparse and dense stereo.
  o.dense_stereo.disparity_offset_px = o.tracker.stereo.disparity_offset_px;
  o.ba.enabled = config.GetBool("ba.enabled");
  o.ba.local.local_window_keyframes = config.GetInt("ba.local_window_keyframes");
  o.ba.local.max_iterations = config.GetInt("ba.local_max_iterations");
  o.ba.local.huber_delta = config.GetDouble("ba.huber_delta");
  o.ba.global_every_keyframes = config.GetInt("ba.global_every_keyframes");
  o.ba.global_at_end = config.GetBool("ba.global_at_end");
  o.ba.global_max_keyframes = config.GetInt("ba.global_max_keyframes");
  o.ba.global_chunk_passes = config.GetInt("ba.global_chunk_passes");
  o.ba.correct_tracker = config.GetBool("ba.correct_tracker");
  o.ba.local.abort_keeps_progress = config.GetBool("ba.abort_keeps_progress");
  o.ba.cull_single_view_landmarks = config.GetBool("ba.cull_single_view_landmarks");
  o.ba.local.compute_covariance = config.GetBool("ba.covariance");
  o.ba.global.local_window_keyframes = 0;
  o.ba.global.max_iterations = config.GetInt("ba.global_max_iterations");
  o.ba.global.linear_solver = optimization::ParseBaLinearSolver(
      config.GetString("ba.global_linear_solver"), "ba.global_linear_solver");
  o.ba.global.huber_delta = config.GetDouble("ba.huber_delta");
  o.loop.enabled = config.GetBool("loop.enabled");
  o.loop.vocabulary_path = config.GetString("loop.vocabulary").empty()
                               ? std::string(DG_CONFIGS_DIR) + "/vocabulary/orb_street.bin"
                               : config.GetString("loop.vocabulary");
  o.loop.detector.temporal_window_keyframes = config.GetInt("loop.temporal_window_keyframes");
  o.loop.detector.min_score_ratio = config.GetDouble("loop.min_score_ratio");
  o.loop.detector.min_inliers = config.GetInt("loop.min_inliers");
  o.loop.ba_window_margin_keyframes = config.GetInt("loop.ba_window_margin_keyframes");
  o.loop.ba_max_keyframes = config.GetInt("loop.ba_max_keyframes");
  o.loop.translation_sigma_per_m = config.GetDouble("loop.translation_sigma_per_m");
  o.loop.rotation_sigma_rad_per_m = config.GetDouble("loop.rotation_sigma_rad_per_m");
  o.refresh.enabled = config.GetBool("refresh.enabled");
  o.refresh.min_shift_voxels = config.GetDouble("refresh.min_shift_voxels");
  o.refresh.at_end = config.GetBool("refresh.at_end");
  o.refresh.incremental = config.GetBool("refresh.incremental");
  o.refresh.incremental_min_translation_m =
      config.GetDouble("refresh.incremental_min_translation_m");
  o.refresh.incremental_min_rotation_deg = config.GetDouble("refresh.incremental_min_rotation_deg");
  o.refresh.incremental_verify = config.GetBool("refresh.incremental_verify");
  o.keyframes.memory_budget_mb = config.GetDouble("keyframes.memory_budget_mb");
  o.keyframes.depth_quantum_m = config.GetDouble("keyframes.depth_quantum_m");
  o.keyframes.spill_dir = args.out + "/keyframe_spill";
  o.supplied_keyframes.every_frames = config.GetInt("supplied_keyframes.every_frames");
  o.supplied_keyframes.max_translation_m = config.GetDouble("supplied_keyframes.max_translation_m");
  o.supplied_keyframes.max_rotation_deg = config.GetDouble("supplied_keyframes.max_rotation_deg");
  o.queue_capacity = static_cast<std::size_t>(std::max(1, config.GetInt("queue_capacity")));
  o.max_frames = static_cast<std::size_t>(NonNegative(config, "max_frames"));
  const int threads = NonNegative(config, "threads");
  o.checkpoint.every_frames =
      static_cast<std::size_t>(NonNegative(config, "checkpoint.every_frames"));
  o.checkpoint.dir = args.out + "/checkpoint";
  o.checkpoint.resume = args.resume;

  DatasetOptions dataset_options;
  dataset_options.camera_preset = args.camera_preset;
  std::optional<DatasetType> type;
  if (!args.format.empty()) type = ParseDatasetType(args.format);
  const auto reader = OpenDataset(args.data, dataset_options, type);
  const DatasetInfo& info = reader->Info();

  o.grid.voxel_size_m = config.GetDouble("voxel_size_m");
  double first_frame_noise_m = -1.0;
  o.grid.truncation_m =
      pipeline::TruncationFrom(config, FirstDepth(*reader, o.dense_stereo), &first_frame_noise_m);
  o.grid.use_color = config.GetBool("use_color") && (info.has_color || !info.has_depth);
  EnsureDirectory(args.out);
  // What a resume must match: every setting that changes the result, and the dataset.
  for (const auto& [key, value] : config.Values()) {
    if (key == "max_frames" || key.rfind("checkpoint.", 0) == 0 || key == "threads") continue;
    o.checkpoint.fingerprint += key + "=" + value + "\n";
  }
  o.checkpoint.fingerprint +=
      "data=" + std::filesystem::absolute(args.data).lexically_normal().string() +
      "\nframes=" + std::to_string(info.num_frames) + "\n";

  std::optional<tbb::global_control> thread_limit;
  if (threads > 0) {
    thread_limit.emplace(tbb::global_control::max_allowed_parallelism,
                         static_cast<std::size_t>(threads));
  }
  pipeline::Pipeline system(o, *reader);
  g_stop = false;
  g_signal = 0;
  std::signal(SIGINT, OnStopSignal);
  std::signal(SIGTERM, OnStopSignal);
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  const auto start = std::chrono::steady_clock::now();
  auto last_log = start;
  // Memory and throughput over the run (report.json "timeline"): one sample per
  // kTimelinePeriod, the first right away.
  constexpr auto kTimelinePeriod = std::chrono::seconds(5);
  nlohmann::json timeline = nlohmann::json::array();
  auto last_sample = start - kTimelinePeriod;
  pipeline::PipelineProgress last_progress;  // its memory figures go in the last sample
  auto progress = [&](const pipeline::PipelineProgress& p) {
    last_progress = p;
    const auto now = std::chrono::steady_clock::now();
    const double s = std::chrono::duration<double>(now - start).count();
    if (now - last_sample >= kTimelinePeriod) {
      last_sample = now;
      const HeapUsage heap = CurrentHeapUsage();
      timeline.push_back({{"t_s", s},
                          {"frames_read", p.frames_read},
                          {"frames_fused", p.frames_fused},
                          {"keyframes", p.keyframes},
                          {"voxels", p.voxels},
                          {"rss_mb", CurrentRssMb()},
                          {"store_memory_mb", p.store_memory_mb},
                          {"store_spilled_mb", p.store_spilled_mb},
                          {"store_metadata_mb", p.store_metadata_mb},
                          {"primary_mb", p.primary_mb},
                          {"ba_state_mb", p.ba_state_mb},
                          {"loop_detector_mb", p.loop_detector_mb},
                          {"heap_in_use_mb", heap.in_use_mb},
                          {"heap_free_mb", heap.free_mb},
                          {"refreshes", p.refreshes},
                          {"load_average_1min", LoadAverages()[0]}});
    }
    const double fps = p.frames_read / std::max(s, 1e-9);
    const double eta =
        p.total > p.frames_read ? (p.total - p.frames_read) / std::max(fps, 1e-9) : 0.0;
    const std::string state =
        std::string(p.ba_running ? " BA" : "") + (p.refresh_running ? " refreshing" : "");
    if (tty) {
      std::fprintf(stderr,
                   "\rrun: %zu/%zu frames  %.1f f/s  ETA %.0f s  %zu voxels  %.0f MB  %zu kf  "
                   "%zu BA  %zu refreshes%s   ",
                   p.frames_read, p.total, fps, eta, p.voxels, PeakRssMb(), p.keyframes, p.ba_runs,
                   p.refreshes, state.c_str());
    } else if (now - last_log > std::chrono::seconds(10)) {
      last_log = now;
      Log().info(
          "run: {}/{} frames, {:.1f} frames/s, {} keyframes, {} BA, {} refreshes, RSS {:.0f} MB{}",
          p.frames_read, p.total, fps, p.keyframes, p.ba_runs, p.refreshes, CurrentRssMb(), state);
    }
  };
  pipeline::PipelineResult result;
  try {
    result = system.Run(&g_stop, progress, tty ? 0.25 : 1.0);
  } catch (...) {
    std::signal(SIGINT, SIG_DFL);
    std::signal(SIGTERM, SIG_DFL);
    throw;
  }
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  if (tty) std::fprintf(stderr, "\n");
  const HeapUsage end_heap = CurrentHeapUsage();
  timeline.push_back(
      {{"t_s", std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()},
       {"frames_read", result.counters.frames_read},
       {"frames_fused", result.counters.frames_fused_primary},
       {"keyframes", result.counters.keyframes},
       {"voxels", result.grid->ActiveVoxelCount()},
       {"rss_mb", CurrentRssMb()},
       {"store_memory_mb", result.keyframe_stats.memory_mb},
       {"store_spilled_mb", result.keyframe_stats.spilled_mb},
       {"store_metadata_mb", result.keyframe_stats.metadata_mb},
       {"primary_mb", BytesToMb(static_cast<double>(result.grid->MemoryBytes()))},
       {"ba_state_mb", last_progress.ba_state_mb},
       {"loop_detector_mb", last_progress.loop_detector_mb},
       {"heap_in_use_mb", end_heap.in_use_mb},
       {"heap_free_mb", end_heap.free_mb},
       {"refreshes", result.counters.refreshes}});

  // Outputs, each written atomically (temporary file + rename).
  StageTimes times = result.times;
  mapping::MeshOptions mesh_options;
  mesh_options.min_weight = config.GetDouble("mesh.min_weight");
  Mesh mesh;
  {
    ScopedTimer t(&times, "mesh");
    mesh = mapping::ExtractMesh(*result.grid, mesh_options);
  }
  WritePly(args.out + "/mesh.ply", mesh);
  result.grid->Save(args.out + "/map.vdb");
  WriteTrajectory(args.out + "/trajectory.tum.txt", result.trajectory, TrajectoryFormat::kTum);
  WriteTrajectory(args.out + "/trajectory.kitti.txt", result.trajectory, TrajectoryFormat::kKitti);
  WriteTrajectory(args.out + "/trajectory_vo.tum.txt", result.trajectory_vo,
                  TrajectoryFormat::kTum);

  const pipeline::PipelineCounters& c = result.counters;
  nlohmann::json report;
  report["dataset"] = {
      {"path", info.path}, {"type", DatasetTypeName(info.type)}, {"frames", info.num_frames}};
  report["mode"] = {{"pose_source", pipeline::PoseSourceName(o.pose_source)},
                    {"sensor", info.stereo ? "stereo" : "rgbd"},
                    {"ba", system.options().ba.enabled},
                    {"loop", system.options().loop.enabled},
                    {"refresh", system.options().refresh.enabled}};
  report["frames_read"] = c.frames_read;
  report["frames_skipped"] = c.frames_skipped;
  report["frames_tracked"] = c.frames_tracked;
  report["frames_lost"] = c.frames_lost;
  report["frames_fused_primary"] = c.frames_fused_primary;
  report["frames_replayed"] = c.frames_replayed;
  report["frames_in_final_grid"] = c.frames_in_final_grid;
  report["keyframes"] = c.keyframes;
  report["keyframes_in_final_grid"] = c.keyframes_in_final_grid;
  report["ba_runs"] = c.ba_runs;
  report["ba_usable"] = c.ba_usable;
  report["ba_aborted"] = c.ba_aborted;
  report["ba_implausible"] = c.ba_implausible;
  report["ba_covariances"] = c.ba_covariances;
  report["global_ba_runs"] = c.global_ba_runs;
  report["loops_accepted"] = c.loops_accepted;
  report["loops_rejected"] = c.loops_rejected;
  report["refreshes"] = c.refreshes;
  report["refreshes_incremental"] = c.refreshes_incremental;
  report["refresh_frames_reintegrated"] = c.refresh_frames_reintegrated;
  report["refresh_frames_kept"] = c.refresh_frames_kept;
  if (!result.incremental_checks.empty()) {
    // refresh.incremental_verify: the last incremental build and the worst over all of them.
    const mapping::GridDifference& last = result.incremental_checks.back();
    double worst_max = 0.0, worst_mean = 0.0;
    for (const mapping::GridDifference& d : result.incremental_checks) {
      worst_max = std::max(worst_max, d.max_abs_tsdf);
      worst_mean = std::max(worst_mean, d.mean_abs_tsdf);
    }
    report["refresh_incremental_check"] = {
        {"checks", result.incremental_checks.size()}, {"last_common_voxels", last.common_voxels},
        {"last_only_incremental", last.only_in_a},    {"last_only_full", last.only_in_b},
        {"last_max_abs_tsdf", last.max_abs_tsdf},     {"last_mean_abs_tsdf", last.mean_abs_tsdf},
        {"last_max_rel_weight", last.max_rel_weight}, {"worst_max_abs_tsdf", worst_max},
        {"worst_mean_abs_tsdf", worst_mean}};
  }
  {
    // Whether the map is the map of the final poses (docs/pipeline.md "When a refresh runs").
    const pipeline::MapPoseDifference& d = result.map_pose_difference;
    auto finite_or_null = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nullptr; };
    report["map_vs_trajectory"] = {{"frames", d.frames},
                                   {"max_translation_m", finite_or_null(d.max_translation_m)},
                                   {"max_rotation_deg", finite_or_null(d.max_rotation_deg)},
                                   {"max_shift_voxels", finite_or_null(d.max_shift_voxels)}};
  }
  report["landmarks"] = result.landmarks;
  report["landmarks_culled"] = result.landmarks_culled;
  report["observations_not_held"] = result.observations_not_held;
  report["interrupted"] = result.interrupted;
  report["resumed_at_frame"] = result.resumed_at_frame;
  report["checkpoints"] = c.checkpoints;
  report["integrator"] = o.integrator;
  report["integrator_parameters"] = mapping::DescribeOptions(o.integrator_options);
  report["voxel_size_m"] = result.grid->voxel_size_m();
  report["truncation_m"] = result.grid->truncation_m();
  report["truncation_source"] = pipeline::TruncationSource(first_frame_noise_m);
  report["voxels"] = result.grid->ActiveVoxelCount();
  report["bytes_per_voxel"] = result.grid->BytesPerVoxel();
  report["map_memory_mb"] = result.grid->MemoryBytes() / 1e6;
  report["mesh"] = {{"vertices", mesh.vertices.size()}, {"triangles", mesh.faces.size()}};
  report["keyframe_store"] = {{"keyframes", result.keyframe_stats.keyframes},
                              {"fused_frames", result.keyframe_stats.fused_frames},
                              {"in_memory", result.keyframe_stats.in_memory},
                              {"spilled", result.keyframe_stats.spilled},
                              {"memory_mb", result.keyframe_stats.memory_mb},
                              {"spilled_mb", result.keyframe_stats.spilled_mb}};
  report["peak_rss_mb"] = PeakRssMb();
  report["wall_s"] = result.wall_s;
  report["frames_per_s"] = result.wall_s > 0 ? c.frames_read / result.wall_s : 0.0;
  nlohmann::json timing;
  for (const char* stage : {"read", "track", "dense_stereo", "filter", "integrate", "store_frame",
                            "ba", "ba_global", "refresh", "refresh_incremental", "refresh_copy",
                            "replay", "swap_stall", "checkpoint", "checkpoint_write", "mesh"}) {
    timing[stage] = TimingJson(times.Summary(stage));
  }
  report["timing_ms"] = timing;
  // Per-frame time drift: the mean of each tenth of the run, in frame order.
  constexpr std::size_t kDriftChunks = 10;
  nlohmann::json drift;
  for (const char* stage :
       {"read", "track", "dense_stereo", "filter", "integrate", "store_frame"}) {
    const std::vector<double> means = times.ChunkMeans(stage, kDriftChunks);
    if (means.empty()) continue;
    drift[stage] = {{"tenths_mean_ms", means},
                    {"last_over_first", means.front() > 0 ? means.back() / means.front() : 0.0}};
  }
  report["timing_drift"] = drift;
  report["timeline"] = timeline;
  report["config"] = config.Values();

  std::string eval_line;
  std::optional<Eigen::Matrix4d> T_gt_est;  // VO: the map's frame onto the ground truth's
  if (args.eval) {
    const std::optional<Trajectory> gt_all = reader->Poses();
    if (gt_all && o.pose_source == pipeline::PoseSource::kVo) {
      Trajectory gt, est;
      for (std::size_t i = 0; i < result.trajectory.size(); ++i) {
        const auto f = static_cast<std::size_t>(result.trajectory_frames[i].value());
        if (f >= gt_all->size()) continue;
        gt.Add((*gt_all)[f].t_ns, (*gt_all)[f].T_w_c);
        est.Add(result.trajectory[i].t_ns, result.trajectory[i].T_w_c);
      }
      const eval::AssociatedPoses pairs = eval::AssociateByIndex(gt, est, false);
      T_gt_est = eval::Align(pairs, eval::Alignment::kSe3);
      const eval::TrajectoryErrors e = eval::EvaluateTrajectory(pairs, eval::Alignment::kSe3);
      Trajectory est_vo;
      for (std::size_t i = 0; i < result.trajectory_vo.size(); ++i) {
        if (static_cast<std::size_t>(result.trajectory_frames[i].value()) < gt_all->size()) {
          est_vo.Add(result.trajectory_vo[i].t_ns, result.trajectory_vo[i].T_w_c);
        }
      }
      const eval::TrajectoryErrors e_vo = eval::EvaluateTrajectory(
          eval::AssociateByIndex(gt, est_vo, false), eval::Alignment::kSe3);
      eval::WriteTrajectoryReport(args.out + "/eval_traj", e, pairs, eval::Alignment::kSe3);
      report["eval"]["ate_rmse_m"] = e.ate_rmse_m;
      report["eval"]["ate_rmse_m_vo"] = e_vo.ate_rmse_m;
      report["eval"]["rpe_trans_per_m"] = e.rpe_trans_per_m;
      report["eval"]["rpe_rot_deg"] = e.rpe_rot_deg;
      if (e.t_rel_pct) report["eval"]["t_rel_pct"] = *e.t_rel_pct;
      if (e.r_rel_deg_per_100m) report["eval"]["r_rel_deg_per_100m"] = *e.r_rel_deg_per_100m;
      char line[160];
      std::snprintf(line, sizeof line, "ATE %.3f m (VO only %.3f m), RPE %.2f %%", e.ate_rmse_m,
                    e_vo.ate_rmse_m, 100.0 * e.rpe_trans_per_m);
      eval_line += line;
    }
    const std::string gt_mesh_path =
        (std::filesystem::path(info.path).parent_path() / "gt_mesh.ply").string();
    const std::string gt_mesh_here = info.path + "/gt_mesh.ply";
    const std::string gt_path = std::filesystem::exists(gt_mesh_here) ? gt_mesh_here : gt_mesh_path;
    if (std::filesystem::exists(gt_path) && !mesh.vertices.empty()) {
      const Mesh gt_mesh = ReadPly(gt_path);
      // VO maps live in the first camera's frame: evaluate them after the SE(3) alignment of the
      // trajectory onto the ground truth (the one of eval_traj).
      Mesh aligned = mesh;
      if (T_gt_est) {
        for (auto& v : aligned.vertices) {
          v = (T_gt_est->topLeftCorner<3, 3>() * v.cast<double>() +
               T_gt_est->topRightCorner<3, 1>())
                  .cast<float>();
        }
      }
      eval::SurfaceEvalOptions so;
      const eval::SurfaceEvalResult sr = eval::EvaluateSurface(gt_mesh, aligned, so);
      report["eval"]["surface"] = {{"gt_mesh", gt_path},
                                   {"aligned_by_trajectory", T_gt_est.has_value()},
                                   {"accuracy_mean_m", sr.accuracy.mean_m},
                                   {"accuracy_p90_m", sr.accuracy.p90_m},
                                   {"completeness_mean_m", sr.completeness.mean_m}};
      char line[160];
      std::snprintf(line, sizeof line, "%ssurface accuracy mean %.1f mm, p90 %.1f mm",
                    eval_line.empty() ? "" : "; ", 1e3 * sr.accuracy.mean_m,
                    1e3 * sr.accuracy.p90_m);
      eval_line += line;
    }
    if (eval_line.empty()) eval_line = "no ground truth (poses or gt_mesh.ply) to compare with";
  }
  WriteJson(args.out + "/report.json", report);
  std::error_code ec;  // the spill folder is a cache: removed when the store left it empty
  if (std::filesystem::is_empty(o.keyframes.spill_dir, ec) && !ec) {
    std::filesystem::remove(o.keyframes.spill_dir, ec);
  }
  if (!args.no_preview && !mesh.faces.empty()) RunPreviewScripts(args.out);

  std::printf(
      "run: %zu frames read, %zu fused, %zu lost, %zu keyframes, %zu BA runs, %zu refreshes, "
      "%.1f frames/s\n",
      c.frames_read, c.frames_fused_primary, c.frames_lost, c.keyframes, c.ba_runs, c.refreshes,
      result.wall_s > 0 ? c.frames_read / result.wall_s : 0.0);
  std::printf(
      "run: final grid holds %zu frames (%zu keyframes, %zu replayed), %zu voxels, "
      "%zu triangles, peak RSS %.0f MB\n",
      c.frames_in_final_grid, c.keyframes_in_final_grid, c.frames_replayed,
      result.grid->ActiveVoxelCount(), mesh.faces.size(), PeakRssMb());
  const pipeline::MapPoseDifference& pose_difference = result.map_pose_difference;
  if (pose_difference.max_shift_voxels > 0.0) {
    // The map and trajectory.*.txt disagree: say by how much and why.
    const pipeline::RefreshOptions& ro = system.options().refresh;
    std::printf(
        "run: note: the map holds %zu frames at poses up to %.3f m / %.2f deg (%.2f voxels) from "
        "the final trajectory (%s)\n",
        pose_difference.frames, pose_difference.max_translation_m, pose_difference.max_rotation_deg,
        pose_difference.max_shift_voxels,
        !ro.enabled  ? "refresh.enabled is false"
        : !ro.at_end ? "refresh.at_end is false"
                     : "the final refresh did not cover them");
  } else if (pose_difference.frames > 0) {
    std::printf("run: the map holds its %zu frames at their final poses\n", pose_difference.frames);
  }
  if (!eval_line.empty()) std::printf("run: eval: %s\n", eval_line.c_str());
  std::printf(
      "run: written %s/mesh.ply, map.vdb, trajectory.tum.txt, trajectory.kitti.txt, "
      "report.json\n",
      args.out.c_str());
  if (result.interrupted) {
    const int sig = g_signal.load();
    std::fprintf(
        stderr, "run: interrupted by %s; outputs cover the frames read so far%s\n",
        sig == SIGTERM ? "SIGTERM" : "SIGINT",
        std::filesystem::exists(o.checkpoint.dir + "/CURRENT") ? " (continue with --resume)" : "");
    return sig == SIGTERM ? kExitTerminated : kExitInterrupted;
  }
  // A complete run needs its checkpoint no more (the outputs above are written).
  if (!config.GetBool("checkpoint.keep")) {
    std::error_code ec;
    std::filesystem::remove_all(o.checkpoint.dir, ec);
  }
  return c.frames_fused_primary == 0 ? kExitFailure : kExitOk;
}

}  // namespace dg::cli
