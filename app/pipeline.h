#pragma once
// The system of `dualgrid run` (DESIGN.md "One frame's path", issues 6 and 7; docs/pipeline.md):
//
//   loader ──queue──> tracking (VO or supplied poses, dense stereo depth) ──queue──> mapping
//                                                                                   │   ▲
//              keyframes ─> KeyframeStore ─> BA thread (local / global Ceres BA)    │   │
//                                              └─ poses moved ─> refresh thread ────┘   │
//                                                   (secondary grid from the keyframes) ┘
//
// The mapping thread is the only writer of the primary grid; every frame it fuses also goes
// into the KeyframeStore (keyframes with their BA data, other frames tied to their reference
// keyframe). The refresh thread builds a secondary grid with the same integrator over every
// stored frame with corrected poses, catches up with the frames stored meanwhile, and offers it
// when it holds all of them; the mapping thread swaps the two shared_ptrs at a frame boundary
// (a pointer exchange: it never integrates for a swap). Counters prove that no frame is lost.
//
// Pose bookkeeping: the tracker works in its own odometry frame "o" and is never moved. Every
// frame is tied to a reference keyframe k (the newest keyframe when it was tracked) by the
// odometry relative pose T_k_c = T_o_k^-1 T_o_c, and its map pose is T_w_c = T_w_k T_k_c with the
// keyframe's current (bundle-adjusted) pose T_w_k from the store. So a BA correction of a
// keyframe moves the frames after it, the trajectory written at the end and the next frames
// fused (the tracker's current pose is corrected through its reference keyframe).
//
// Threads: Run() starts loader, tracking, mapping, BA and refresh threads and joins them; all
// talk through BoundedQueue (app/bounded_queue.h). The first exception in any thread stops the
// others (queues closed) and is rethrown by Run().

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "app/keyframe_store.h"
#include "app/mapping_setup.h"
#include "core/timing.h"
#include "core/trajectory.h"
#include "io/dataset_reader.h"
#include "mapping/integrator.h"
#include "mapping/tsdf_grid.h"
#include "optimization/bundle_adjustment.h"
#include "optimization/pose_graph.h"
#include "tracking/dense_stereo.h"
#include "tracking/loop_detector.h"
#include "tracking/tracker.h"

namespace dg::pipeline {

enum class PoseSource { kVo, kSupplied };
/// "vo" | "supplied"; throws InputError (key pose_source) otherwise.
PoseSource ParsePoseSource(const std::string& name);
const char* PoseSourceName(PoseSource source);

struct BaThreadOptions {
  bool enabled = true;  ///< bundle adjustment in the background (needs pose_source vo)
  /// Local BA after each new keyframe (local_window_keyframes > 0); a solve stopped by the abort
  /// flag keeps its iterations so far (abort_keeps_progress: discarding them wasted 230 of 314
  /// solves on the 600-frame synthetic loop) ...
  optimization::BaOptions local = [] {
    optimization::BaOptions l;
    l.abort_keeps_progress = true;
    return l;
  }();
  /// ... and a global BA every this many keyframes (0 = never during the run).
  int global_every_keyframes = 0;
  /// A global BA after the last frame, before the final refresh.
  bool global_at_end = true;
  /// A global BA over more keyframes than this runs as overlapping chunks of this many free
  /// keyframes (stride half of it), oldest first, earlier keyframes fixed and later ones left out
  /// (GlobalBaChunks, BaLandmarks::Problem): its memory stops growing with
  /// the run (docs/benchmarks.md "11 laps"). 0 = one solve over every keyframe. One sweep of
  /// chunks matched the one-shot solve on the laps run (ATE 0.222 m both) but not on KITTI 00
  /// driven through the street, one long loop with 1 709 keyframes (chunks of 1 000: t_rel 0.47 %
  /// against 0.31 %); two sweeps (global_chunk_passes) came back to 0.31 %, yet the default keeps
  /// runs of that size one solve (ATE 0.59 m against 0.63 m with two sweeps of 1 000).
  int global_max_keyframes = 2000;
  /// Sweeps of that chunked global BA: the first leaves the keyframes after each chunk out; each
  /// further one holds them fixed at their solved poses, so the loops between a chunk and the
  /// later part of the run constrain it (BaLandmarks::Problem's later_fixed). >= 1. On KITTI 00
  /// with chunks of 1 000 a second pass brought t_rel from 0.47 % back to 0.31 % (one solve:
  /// 0.31 %; docs/pipeline.md "Bounded solves").
  int global_chunk_passes = 2;
  optimization::BaOptions global;
  /// The tracker takes each usable solve's landmark positions (in its odometry frame, through the
  /// newest solved keyframe) and tracks the next frames against them (ba.correct_tracker). Off by
  /// default: it halved the BA-only ATE on the 600-frame synthetic loop but made the KITTI-00
  /// street worse (ATE 0.18 -> 0.24 / 0.35 m in two runs) and the 30-frame test street too
  /// (docs/benchmarks.md "BA and drift").
  bool correct_tracker = false;
  /// A solve that moves a keyframe more than this is not written back (a diverged problem): local
  /// BA, global BA (after the pose graph of a loop has moved the keyframes), metres; degrees.
  double max_local_correction_m = 2.0;
  double max_global_correction_m = 20.0;
  double max_correction_deg = 10.0;
  /// Landmarks seen by one keyframe only, once that keyframe is older than the local window plus
  /// the tracker's map.max_unseen_frames (no new keyframe can observe them any more), are dropped
  /// from the BA thread's state and from every later solve. Lossless for the BA: one keyframe's
  /// observation of a landmark is fitted exactly by the landmark and constrains no pose. On the
  /// 5 000-frame laps run they are 64 % of the landmarks (docs/benchmarks.md "11 laps"). A loop
  /// closure that matches one brings it back from the match keyframe's stored observation. On by
  /// default since the solves are bounded (2026-12-21): before, three of four laps runs with it
  /// diverged through their loops; since, every run was stable (two laps runs, KITTI 00: same
  /// errors, BA state 128 -> 69 MB at 5 000 frames).
  bool cull_single_view_landmarks = true;
  void Check() const;
};

/// Loop closure in the BA thread: place recognition + geometric verification of each new
/// keyframe (tracking/loop_detector.h); an accepted loop adds the matched landmarks'
/// observations to the query keyframe, then a pose graph (sequential edges from the current
/// poses + the loop edge) moves every keyframe and landmark, and a global BA follows.
struct LoopOptions {
  bool enabled = false;         ///< off by default: it needs a vocabulary file
  std::string vocabulary_path;  ///< binary vocabulary (tracking/place_recognition.h); required
  tracking::LoopDetectorOptions detector;
  /// Sigmas of the sequential pose-graph edges, per metre between the two keyframes (odometry
  /// drift: 1 % and 0.3 deg / 100 m), and their floors; the loop edge takes the verification's
  /// covariance (or the floors when it has none).
  double translation_sigma_per_m = 0.01;
  double rotation_sigma_rad_per_m = 5e-5;
  double min_translation_sigma_m = 0.005;
  double min_rotation_sigma_rad = 5e-5;
  optimization::PoseGraphOptions pose_graph;
  /// The BA after a loop: 0 = over every keyframe (a global BA); N > 0 = the keyframes from N
  /// before the loop's match keyframe to the newest are free, older ones observing their
  /// landmarks fixed. On a long run over a revisited area that is one lap, so its time and memory
  /// stop growing with the run (docs/benchmarks.md "11 laps": same ATE, 1.5 s instead of 3.9 s
  /// p50); on a single loop the match is near the start and it is the global BA. The final BA
  /// (ba.global_at_end) is always a global one (chunked beyond ba.global_max_keyframes).
  int ba_window_margin_keyframes = 20;
  /// ... and at most this many free keyframes (the newest): a loop to a place many laps back
  /// would otherwise free every keyframe since (0 = no bound).
  int ba_max_keyframes = 500;
  void Check() const;
};

struct RefreshOptions {
  bool enabled = true;  ///< rebuild the map from the keyframes when their poses moved
  /// A refresh starts when a fused frame's current pose would move its surface by more than this
  /// many voxels of the grid from where the grid has it (docs/pipeline.md "When a refresh runs":
  /// the shift |dt| + angle * max_depth_m, an upper bound on how far a fused point moves).
  double min_shift_voxels = 1.0;
  /// Refresh once more after the final BA whenever any fused frame's final pose differs from the
  /// pose it is in the grid with, so the map is the map of the final poses.
  bool at_end = true;
  /// Incremental refresh (docs/pipeline.md "Incremental refresh"): keep a copy of the grid last
  /// swapped in (the base) and, on the next refresh, de-integrate from it only the frames whose
  /// pose moved more than incremental_min_translation_m / incremental_min_rotation_deg since they
  /// were fused into it and re-integrate them with the new pose; the first refresh is a full
  /// rebuild. Needs an integrator with de-integration ("weighted"); costs one more grid of
  /// memory (the base) and a copy of the grid per refresh (on the refresh thread).
  bool incremental = false;
  double incremental_min_translation_m = 0.01;  ///< epsilon, metres (>= 0; 0 = any motion)
  double incremental_min_rotation_deg = 0.1;    ///< epsilon, degrees (>= 0; 0 = any motion)
  /// Diagnostics: after each incremental build, also build the full rebuild from the same
  /// poses and compare the two (PipelineResult::incremental_checks). Doubles the refresh cost.
  bool incremental_verify = false;
  void Check() const;
};

/// Keyframe choice when poses are supplied (no tracker): every N frames, or after this motion.
struct SuppliedKeyframeOptions {
  int every_frames = 10;
  double max_translation_m = 0.3;
  double max_rotation_deg = 15.0;
};

/// Checkpoints and resume (docs/pipeline.md "Checkpoints and --resume"): after every
/// `every_frames` frames read, the mapping thread writes the whole state of the run — primary
/// grid, keyframe store, trajectory records, counters, the tracker's state and the BA thread's
/// landmarks — to dir/ckpt_<n> (dir/CURRENT names the valid one; atomic, a crash leaves the
/// previous one). `resume` starts the run from the newest checkpoint in `dir` instead of frame 0.
struct CheckpointOptions {
  std::size_t every_frames = 0;  ///< 0 = no checkpoints
  std::string dir;               ///< required when every_frames > 0 or resume
  bool resume = false;
  /// "key=value" lines describing the run (settings, dataset) stored in the checkpoint; a resume
  /// whose fingerprint differs is refused, naming the first key that differs.
  std::string fingerprint;
  void Check() const;
};

struct PipelineOptions {
  PoseSource pose_source = PoseSource::kVo;
  mapping::TsdfGridOptions grid;
  std::string integrator = "rfusion";
  mapping::IntegratorOptions integrator_options;
  DepthFilterOptions filters;
  tracking::TrackerOptions tracker;
  /// Dense depth from stereo pairs (datasets without depth images).
  tracking::DenseStereoOptions dense_stereo;
  BaThreadOptions ba;
  LoopOptions loop;
  RefreshOptions refresh;
  KeyframeStoreOptions keyframes;
  SuppliedKeyframeOptions supplied_keyframes;
  CheckpointOptions checkpoint;
  std::size_t queue_capacity = 4;  ///< frames between two threads
  std::size_t max_frames = 0;      ///< 0 = every frame of the dataset
  void Check() const;
};

/// What the system did; every frame read is accounted for.
struct PipelineCounters {
  std::size_t frames_read = 0;
  std::size_t frames_skipped = 0;  ///< failed to read / decode (InputError), counted, not fatal
  std::size_t frames_tracked = 0;
  std::size_t frames_lost = 0;
  std::size_t frames_fused_primary = 0;
  std::size_t frames_replayed = 0;  ///< fused into a secondary after its snapshot (catch-up)
  std::size_t frames_in_final_grid = 0;
  std::size_t keyframes = 0;
  std::size_t keyframes_in_final_grid = 0;
  std::size_t ba_runs = 0;
  std::size_t ba_usable = 0;
  std::size_t ba_aborted = 0;
  std::size_t ba_implausible = 0;  ///< usable solves not written back: a keyframe moved too far
  std::size_t ba_covariances = 0;  ///< keyframe covariances the local BA stored (ba.covariance)
  std::size_t global_ba_runs = 0;
  std::size_t loops_accepted = 0;
  std::size_t loops_rejected = 0;
  std::size_t refreshes = 0;
  std::size_t refreshes_discarded = 0;  ///< built but superseded before the swap
  /// Of the refreshes swapped in, those built incrementally from the previous one's grid ...
  std::size_t refreshes_incremental = 0;
  /// ... the frames they de-integrated and re-integrated with a moved pose, and the frames they
  /// kept as fused before (moved less than the epsilon).
  std::size_t refresh_frames_reintegrated = 0;
  std::size_t refresh_frames_kept = 0;
  std::size_t checkpoints = 0;  ///< checkpoints written (this process)
};

/// How far the final map's frames are from the final trajectory (docs/pipeline.md "When a refresh
/// runs"): over every frame in the final grid, the largest difference between the pose it was
/// fused with and its pose in PipelineResult::trajectory. Zero when the map is the map of the
/// final poses.
struct MapPoseDifference {
  std::size_t frames = 0;  ///< frames in the final grid that were compared
  double max_translation_m = 0.0;
  double max_rotation_deg = 0.0;
  double max_shift_voxels = 0.0;  ///< the refresh trigger's measure of the largest difference
};

struct PipelineResult {
  std::shared_ptr<const mapping::TsdfGrid> grid;  ///< the final primary grid
  Trajectory trajectory;     ///< every tracked frame, final (corrected) poses, T_w_c
  Trajectory trajectory_vo;  ///< the same frames, odometry poses (no correction)
  std::vector<FrameId> trajectory_frames;
  PipelineCounters counters;
  /// Stage times, ms: read, track, dense_stereo, filter, integrate, store_frame, ba, ba_global,
  /// refresh (building a secondary; with refresh.incremental also refresh_incremental, the
  /// de-/re-integration of the moved frames, and refresh_copy, the copy kept as the next base),
  /// replay (its catch-up), swap_stall (the swap on the mapping thread).
  StageTimes times;
  KeyframeStore::Stats keyframe_stats{};
  std::size_t landmarks = 0;  ///< in the BA thread's state at the end
  /// Landmarks dropped by ba.cull_single_view_landmarks (this process; a resumed run starts at 0).
  std::size_t landmarks_culled = 0;
  /// Keyframe observations the BA dropped because it never learnt their landmark (this process).
  std::size_t observations_not_held = 0;
  bool interrupted = false;  ///< stopped by the stop flag before the end of the data
  /// Frames read before the checkpoint this run resumed from (0: not resumed); counters include
  /// them, stage times do not.
  std::size_t resumed_at_frame = 0;
  double wall_s = 0.0;
  /// refresh.incremental_verify: each incremental build (before its catch-up) against the full
  /// rebuild from the same store snapshot and poses, in the order they were built.
  std::vector<mapping::GridDifference> incremental_checks;
  MapPoseDifference map_pose_difference;
};

/// A snapshot of the progress for the terminal, taken from atomics (any thread).
struct PipelineProgress {
  std::size_t frames_read = 0, frames_fused = 0, total = 0, keyframes = 0, voxels = 0;
  std::size_t ba_runs = 0, refreshes = 0, frames_lost = 0;
  bool ba_running = false, refresh_running = false;
  double store_memory_mb = 0.0, store_spilled_mb = 0.0;  ///< keyframe store images, MB
  /// What the long-lived state holds, MB (estimates from element sizes; docs/pipeline.md
  /// "Outputs"): the store's features and observations, the primary grid (OpenVDB memUsage, every
  /// 100 fused frames), the BA thread's landmarks and observations, the loop detector.
  double store_metadata_mb = 0.0, primary_mb = 0.0, ba_state_mb = 0.0, loop_detector_mb = 0.0;
};

class Pipeline {
 public:
  /// `reader` must outlive Run(). Throws InputError when the options do not fit the dataset
  /// (e.g. pose_source supplied without poses, VO without stereo or depth). With
  /// options.checkpoint.resume, loads the newest checkpoint; throws InputError naming the file
  /// when it is missing or corrupt, or the key when the run's fingerprint differs.
  Pipeline(const PipelineOptions& options, const DatasetReader& reader);
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  /// Runs to the end of the data, or until `stop` becomes true (then finishes the frames in
  /// flight, and the result is marked interrupted). `progress` (may be empty) is called on the
  /// calling thread about every `progress_period_s`.
  PipelineResult Run(const std::atomic<bool>* stop = nullptr,
                     const std::function<void(const PipelineProgress&)>& progress = {},
                     double progress_period_s = 0.5);

  const PipelineOptions& options() const { return options_; }
  /// The keyframe store (null without BA): after Run(), every fused frame's stored images when
  /// the refresh is on, and the keyframes' final poses.
  const KeyframeStore* store() const;

 private:
  struct State;
  PipelineOptions options_;
  const DatasetReader& reader_;
  std::unique_ptr<State> state_;
};

}  // namespace dg::pipeline
