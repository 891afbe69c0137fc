// The threads of `dualgrid run` (app/pipeline.h, docs/pipeline.md).

#include "app/pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <future>
#include <limits>
#include <map>
#include <mutex>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <thread>
#include <unordered_map>
#include <unordered_set>

#include "app/ba_landmarks.h"
#include "app/bounded_queue.h"
#include "app/checkpoint.h"
#include "core/error.h"
#include "core/log.h"
#include "io/atomic_file.h"

namespace dg::pipeline {

PoseSource ParsePoseSource(const std::string& name) {
  if (name == "vo") return PoseSource::kVo;
  if (name == "supplied") return PoseSource::kSupplied;
  throw InputError(ErrorContext{"", 0, "pose_source"},
                   "expected vo or supplied, got '" + name + "'");
}

const char* PoseSourceName(PoseSource source) {
  return source == PoseSource::kVo ? "vo" : "supplied";
}

void BaThreadOptions::Check() const {
  if (global_every_keyframes < 0) {
    throw InputError(ErrorContext{"", 0, "ba.global_every_keyframes"}, "must be >= 0");
  }
  if (global_chunk_passes < 1) {
    throw InputError(ErrorContext{"", 0, "ba.global_chunk_passes"}, "must be >= 1");
  }
  if (global_max_keyframes < 0 || global_max_keyframes == 1) {
    throw InputError(ErrorContext{"", 0, "ba.global_max_keyframes"}, "must be 0 or >= 2");
  }
  local.Check();
  global.Check();
}

void LoopOptions::Check() const {
  if (!enabled) return;
  if (vocabulary_path.empty()) {
    throw InputError(ErrorContext{"", 0, "loop.vocabulary"}, "required when loop.enabled");
  }
  if (!(translation_sigma_per_m >= 0.0) || !(rotation_sigma_rad_per_m >= 0.0)) {
    throw InputError(ErrorContext{"", 0, "loop.translation_sigma_per_m"}, "must be >= 0");
  }
  if (!(min_translation_sigma_m > 0.0) || !(min_rotation_sigma_rad > 0.0)) {
    throw InputError(ErrorContext{"", 0, "loop.min_translation_sigma_m"}, "sigmas must be > 0");
  }
  if (ba_window_margin_keyframes < 0) {
    throw InputError(ErrorContext{"", 0, "loop.ba_window_margin_keyframes"}, "must be >= 0");
  }
  if (ba_max_keyframes < 0) {
    throw InputError(ErrorContext{"", 0, "loop.ba_max_keyframes"}, "must be >= 0");
  }
  detector.Check();
  pose_graph.Check();
}

void RefreshOptions::Check() const {
  if (!std::isfinite(min_shift_voxels) || !(min_shift_voxels > 0.0)) {
    throw InputError(ErrorContext{"", 0, "refresh.min_shift_voxels"}, "must be finite and > 0");
  }
  if (!std::isfinite(incremental_min_translation_m) || incremental_min_translation_m < 0.0) {
    throw InputError(ErrorContext{"", 0, "refresh.incremental_min_translation_m"},
                     "must be finite and >= 0");
  }
  if (!std::isfinite(incremental_min_rotation_deg) || incremental_min_rotation_deg < 0.0) {
    throw InputError(ErrorContext{"", 0, "refresh.incremental_min_rotation_deg"},
                     "must be finite and >= 0");
  }
}

void CheckpointOptions::Check() const {
  if ((every_frames > 0 || resume) && dir.empty()) {
    throw InputError(ErrorContext{"", 0, "checkpoint.dir"},
                     "required with checkpoint.every_frames > 0 or --resume");
  }
}

void PipelineOptions::Check() const {
  checkpoint.Check();
  grid.Check();
  integrator_options.Check();
  dense_stereo.Check();
  ba.Check();
  refresh.Check();
  if (refresh.incremental &&
      !mapping::MakeIntegrator(integrator, integrator_options)->SupportsDeintegration()) {
    throw InputError(ErrorContext{"", 0, "refresh.incremental"},
                     "needs an integrator that can de-integrate a frame (weighted); integrator '" +
                         integrator + "' cannot (docs/mapping.md \"De-integration\")");
  }
  if (queue_capacity < 1) throw InputError(ErrorContext{"", 0, "queue_capacity"}, "must be >= 1");
  if (supplied_keyframes.every_frames < 1) {
    throw InputError(ErrorContext{"", 0, "keyframe_every_frames"}, "must be >= 1");
  }
}

namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

struct LoadedFrame {
  std::size_t index = 0;
  std::shared_ptr<const Frame> frame;
};

struct TrackedFrame {
  std::size_t index = 0;
  std::shared_ptr<const Frame> frame;
  cv::Mat depth;  ///< for fusion: the dataset's depth or dense stereo
  cv::Mat color;  ///< CV_8UC3 for the colour grid: the dataset's colour, or grey as BGR
  Pose T_o_c = Pose::Identity();  ///< odometry (VO) or supplied pose
  bool lost = false;
  bool is_keyframe = false;
  KeyframeId keyframe;
  tracking::TrackingResult tracking;  ///< VO only
  /// A checkpoint is due after this frame: the tracking thread's state after it.
  std::shared_ptr<const std::string> checkpoint_tracking;
};

/// A checkpoint taken by the mapping thread at a frame boundary, written by the checkpoint
/// thread (docs/pipeline.md "Checkpoints"): copies, so the other threads go on meanwhile.
struct CheckpointJob {
  PipelineCheckpoint checkpoint;
  std::unique_ptr<const mapping::TsdfGrid> primary;  ///< a copy of the primary grid
  std::optional<KeyframeStore::Snapshot> store;      ///< with BA
  std::promise<void> written;                        ///< set when committed
};

struct BaRequest {
  KeyframeId keyframe;  ///< the new keyframe (invalid for the final request)
  std::vector<std::pair<LandmarkId, Eigen::Vector3d>> new_landmarks;  ///< map frame
  bool final = false;
  Pose T_o_k = Pose::Identity();  ///< the keyframe's odometry pose
  /// A checkpoint: the BA thread answers with its state (BaThreadState) when it reaches this.
  std::shared_ptr<std::promise<std::string>> checkpoint;
};

struct RefreshRequest {
  bool final = false;
};

/// How a frame went into a grid: the pose and uncertainty it was fused with (what de-integrating
/// it needs, and what the final map is checked against: docs/pipeline.md "When a refresh runs").
struct FusedAs {
  FrameId frame;
  Pose T_w_c = Pose::Identity();  ///< NaN when unknown (a grid resumed from a checkpoint)
  mapping::PoseUncertainty uncertainty;
  bool in_grid = false;  ///< it had depth
};

/// A secondary grid built by the refresh thread, offered for the swap.
struct RefreshedGrid {
  std::unique_ptr<mapping::TsdfGrid> grid;
  std::size_t fused_frames = 0;  ///< store sequences [0, fused_frames) are in it
  std::size_t frames_in_grid = 0, keyframes_in_grid = 0;  ///< those with depth
  std::size_t replayed = 0;  ///< frames added to the store after the build started
  bool incremental = false;  ///< built from the previous refresh's grid (refresh.incremental)
  std::size_t reintegrated = 0, kept = 0;  ///< incremental: frames moved / kept
  std::vector<FusedAs> frames;             ///< by store sequence, [0, fused_frames)
};

/// The pose uncertainty passed to the integrators with pose_aware_weights (ALGORITHMS.md §13):
/// from a meaningful, finite covariance; zero (plain weights) otherwise.
mapping::PoseUncertainty UncertaintyOf(const mapping::IntegratorOptions& o,
                                       const optimization::Matrix6d& covariance, bool ok) {
  if (!o.pose_aware_weights || !ok || !covariance.allFinite()) return {};
  return mapping::PoseUncertainty::FromCovariance(covariance);
}

double MovedDeg(const Pose& a, const Pose& b) {
  return RotationAngleRad(a.inverse() * b) * 180.0 / M_PI;
}

/// How far a frame's surface moves when its pose changes from `a` to `b`, metres: |dt| + angle *
/// lever_m, with lever_m the farthest fused depth (an upper bound for every point it fused;
/// docs/pipeline.md "When a refresh runs"). Infinite when a pose is unknown (NaN).
double ShiftM(const Pose& a, const Pose& b, double lever_m) {
  // Equal poses are exactly zero (the angle of a^-1 b is rounding noise then): "differs" at the
  // end of a run means "is not the same pose".
  if (a.matrix() == b.matrix()) return 0.0;
  const double shift =
      (b.translation() - a.translation()).norm() + RotationAngleRad(a.inverse() * b) * lever_m;
  return std::isfinite(shift) ? shift : std::numeric_limits<double>::infinity();
}

/// Every frame in the grid against its pose in the final trajectory (MapPoseDifference).
MapPoseDifference CompareWithTrajectory(const std::vector<FusedAs>& grid_frames,
                                        const Trajectory& trajectory,
                                        const std::vector<FrameId>& frames, double max_depth_m,
                                        double voxel_size_m) {
  std::unordered_map<std::int64_t, std::size_t> index;
  for (std::size_t i = 0; i < frames.size(); ++i) index[frames[i].value()] = i;
  MapPoseDifference d;
  for (const FusedAs& as : grid_frames) {
    const auto it = index.find(as.frame.value());
    if (!as.in_grid || it == index.end()) continue;
    const Pose& final_pose = trajectory[it->second].T_w_c;
    const double shift_m = ShiftM(as.T_w_c, final_pose, max_depth_m);
    ++d.frames;
    if (shift_m == 0.0) continue;   // the same pose
    if (!std::isfinite(shift_m)) {  // fused with an unknown pose
      d.max_translation_m = d.max_rotation_deg = d.max_shift_voxels = shift_m;
      continue;
    }
    d.max_translation_m =
        std::max(d.max_translation_m, (final_pose.translation() - as.T_w_c.translation()).norm());
    d.max_rotation_deg = std::max(d.max_rotation_deg, MovedDeg(as.T_w_c, final_pose));
    d.max_shift_voxels = std::max(d.max_shift_voxels, shift_m / voxel_size_m);
  }
  return d;
}

/// A pose that matches nothing: the grid's pose of a frame is unknown.
Pose UnknownPose() {
  Pose p = Pose::Identity();
  p.translation().setConstant(std::numeric_limits<double>::quiet_NaN());
  return p;
}

}  // namespace

struct Pipeline::State {
  explicit State(const PipelineOptions& o)
      : loaded(o.queue_capacity),
        tracked(o.queue_capacity),
        ba_requests(1024),
        refresh_requests(1024),
        checkpoint_jobs(1) {}

  // Set in the constructor.
  Camera camera;
  std::optional<StereoRig> rig;
  std::optional<Trajectory> supplied_poses;
  std::size_t total = 0;
  bool use_store = false;  ///< VO with BA: keyframes go to the store
  std::unique_ptr<KeyframeStore> store;
  std::shared_ptr<const tracking::Vocabulary> vocabulary;  ///< loop closure
  /// Resuming: the checkpoint, its primary grid, its BA state (consumed by the threads).
  std::optional<PipelineCheckpoint> resume;
  std::unique_ptr<mapping::TsdfGrid> resumed_primary;
  std::optional<BaThreadState> resumed_ba;

  BoundedQueue<LoadedFrame> loaded;
  BoundedQueue<TrackedFrame> tracked;
  BoundedQueue<BaRequest> ba_requests;
  BoundedQueue<RefreshRequest> refresh_requests;
  BoundedQueue<CheckpointJob> checkpoint_jobs;

  // Failure of any thread: the first exception wins, every queue closes.
  std::mutex error_mutex;
  std::exception_ptr error;
  std::atomic<bool> failed{false};

  std::atomic<bool> ba_abort{false};
  /// Landmark positions of the newest usable BA in the tracker's odometry frame, for the
  /// tracking thread to take before its next frame (ba.correct_tracker; under tracker_fix_mutex).
  std::mutex tracker_fix_mutex;
  std::vector<tracking::NewLandmark> tracker_fix;
  /// Held by the mapping thread while it derives a new keyframe's pose from its reference and
  /// adds it, and by the BA thread while it writes solved poses back (and moves the keyframes
  /// added meanwhile): a keyframe never chains from a pose that is being replaced.
  std::mutex pose_mutex;

  // The hand-over of a refreshed grid (docs/pipeline.md "Refresh and swap"), under slot_mutex.
  // The refresh thread offers a grid in `slot` only when it holds every frame in the store
  // (slot->fused_frames == fused_in_store); the mapping thread swaps it in at a frame boundary
  // if that still holds, and leaves the old primary in `retired` for the refresh thread to free.
  // A frame the mapping thread stores meanwhile raises fused_in_store; the refresh thread takes
  // its offer back, fuses the new frames and offers again. The mapping thread never integrates
  // for a swap: its stall is a pointer exchange.
  std::mutex slot_mutex;
  std::condition_variable slot_cv;
  std::optional<RefreshedGrid> slot;
  std::size_t fused_in_store = 0;  ///< store->fused_frames() as the mapping thread last saw it
  std::shared_ptr<mapping::TsdfGrid> retired;  ///< the grid swapped out
  bool swapped = false;                        ///< the offer was taken
  /// How each frame is in the primary grid, in the order they went in (by store sequence when the
  /// refresh is on: every stored frame, fused or not); replaced by the refreshed grid's own at a
  /// swap. Written by the mapping thread only; the refresh thread reads it to decide a refresh.
  std::vector<FusedAs> grid_frames;
  bool refresh_done = false;  ///< the refresh thread has exited (under slot_mutex)
  bool ba_done = false;       ///< the BA thread has exited (under slot_mutex)

  // Progress (any thread reads).
  std::atomic<std::size_t> frames_read{0}, frames_fused{0}, keyframes{0}, voxels{0};
  std::atomic<std::size_t> ba_runs{0}, refreshes{0}, frames_lost{0};
  std::atomic<bool> ba_running{false}, refresh_running{false};
  std::atomic<double> primary_mb{0.0}, ba_state_mb{0.0}, loop_detector_mb{0.0};

  // Written by one thread each, read after the joins.
  PipelineCounters loader_counters, tracking_counters, mapping_counters, ba_counters,
      checkpoint_counters;
  StageTimes loader_times, tracking_times, mapping_times, ba_times, refresh_times, checkpoint_times;
  std::vector<FrameRecord> records;            ///< mapping thread
  std::shared_ptr<mapping::TsdfGrid> primary;  ///< mapping thread (the only writer)
  std::size_t landmarks = 0;                   ///< BA thread
  std::size_t landmarks_culled = 0;            ///< BA thread
  std::size_t observations_not_held = 0;       ///< BA thread
  bool interrupted = false;                    ///< loader thread
  /// refresh.incremental_verify: each incremental build against the full rebuild (refresh thread).
  std::vector<mapping::GridDifference> incremental_checks;

  void Fail(std::exception_ptr e) {
    {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = e;
    }
    failed = true;
    ba_abort = true;
    loaded.Close();
    tracked.Close();
    ba_requests.Close();
    refresh_requests.Close();
    checkpoint_jobs.Close();
    std::lock_guard<std::mutex> lock(slot_mutex);
    slot_cv.notify_all();
  }
};

Pipeline::Pipeline(const PipelineOptions& options, const DatasetReader& reader)
    : options_(options), reader_(reader), state_(std::make_unique<State>(options)) {
  options_.Check();
  State& s = *state_;
  const DatasetInfo& info = reader.Info();
  s.camera = info.camera;
  s.rig = info.stereo;
  s.total =
      options_.max_frames > 0 ? std::min(info.num_frames, options_.max_frames) : info.num_frames;
  if (!info.has_depth && !info.stereo) {
    throw InputError(info.path, "the dataset has neither depth images nor stereo pairs");
  }
  if (options_.pose_source == PoseSource::kSupplied) {
    s.supplied_poses = reader.Poses();
    if (!s.supplied_poses) {
      throw InputError(ErrorContext{info.path, 0, "pose_source"},
                       "supplied, but the dataset has no poses (use pose_source: vo)");
    }
    // Without observations there is nothing to bundle-adjust, hence nothing to refresh.
    options_.ba.enabled = false;
    options_.refresh.enabled = false;
  }
  if (!options_.ba.enabled) options_.refresh.enabled = false;
  s.use_store = options_.pose_source == PoseSource::kVo && options_.ba.enabled;
  if (!s.use_store) options_.loop.enabled = false;
  if (s.use_store) {
    options_.keyframes.Check();
    options_.loop.Check();
    s.store = std::make_unique<KeyframeStore>(options_.keyframes);
    if (options_.loop.enabled) {
      s.vocabulary = std::make_shared<const tracking::Vocabulary>(
          tracking::Vocabulary::Load(options_.loop.vocabulary_path));
    }
  }
  const CheckpointOptions& ck = options_.checkpoint;
  if (ck.resume) {
    const std::string folder = CurrentCheckpointFolder(ck.dir);
    const std::string file = folder + "/pipeline.bin";
    s.resume = PipelineCheckpoint::Decode(ReadFileBytes(file), file);
    CheckFingerprint(s.resume->fingerprint, ck.fingerprint, ck.dir);
    if (s.resume->next_index > s.total) {
      throw InputError(file, "the checkpoint is past the last frame of this run (" +
                                 std::to_string(s.resume->next_index) + " > " +
                                 std::to_string(s.total) + ")");
    }
    s.resumed_primary =
        std::make_unique<mapping::TsdfGrid>(mapping::TsdfGrid::Load(folder + "/primary.vdb"));
    if (s.use_store) {
      *s.store = KeyframeStore::Load(folder + "/store", options_.keyframes);
      if (s.resume->ba_state.empty()) throw InputError(file, "no BA state in the checkpoint");
      s.resumed_ba = BaThreadState::Decode(s.resume->ba_state, file + " (BA state)");
    }
    Log().info("run: resuming from {} at frame {} ({} keyframes)", folder, s.resume->next_index,
               s.use_store ? s.store->size() : 0);
  }
}

Pipeline::~Pipeline() = default;

const KeyframeStore* Pipeline::store() const { return state_->store.get(); }

PipelineResult Pipeline::Run(const std::atomic<bool>* stop,
                             const std::function<void(const PipelineProgress&)>& progress,
                             double progress_period_s) {
  State& s = *state_;
  const PipelineOptions& o = options_;
  const auto start = Clock::now();
  auto guarded = [&s](auto&& body) {
    return [&s, body]() {
      try {
        body();
      } catch (...) {
        s.Fail(std::current_exception());
      }
    };
  };

  // ---- loader: reads frames in order; a frame that fails to decode is skipped and counted.
  auto loader = [&] {
    const std::size_t first = s.resume ? s.resume->next_index : 0;
    s.frames_read = first;
    for (std::size_t i = first; i < s.total && !s.failed; ++i) {
      if (stop && stop->load()) {
        s.interrupted = true;
        break;
      }
      std::shared_ptr<const Frame> frame;
      const auto t0 = Clock::now();
      try {
        frame = std::make_shared<const Frame>(reader_.Read(i));
      } catch (const InputError& e) {
        Log().warn("run: frame {} skipped: {}", i, e.what());
        ++s.loader_counters.frames_skipped;
        ++s.frames_read;
        ++s.loader_counters.frames_read;
        continue;
      }
      s.loader_times.Add("read", MsSince(t0));
      ++s.frames_read;
      ++s.loader_counters.frames_read;
      if (!s.loaded.Push({i, std::move(frame)})) break;
    }
    s.loaded.Close();
  };

  // ---- tracking: VO (or the supplied pose) and the depth to fuse.
  auto tracking_body = [&] {
    std::optional<tracking::Tracker> tracker;
    if (o.pose_source == PoseSource::kVo) tracker.emplace(o.tracker, s.camera, s.rig);
    std::int64_t next_keyframe = 0;
    std::optional<Pose> last_keyframe_pose;
    std::size_t last_keyframe_index = 0;
    if (s.resume) {
      const TrackingThreadState t =
          TrackingThreadState::Decode(s.resume->tracking_state, "checkpoint tracking state");
      if (tracker) tracker->LoadState(t.tracker, "checkpoint tracker state");
      next_keyframe = t.next_keyframe;
      if (t.has_last_keyframe) last_keyframe_pose = t.last_keyframe_pose;
      last_keyframe_index = t.last_keyframe_index;
    }
    const std::size_t every = o.checkpoint.every_frames;
    while (std::optional<LoadedFrame> item = s.loaded.Pop()) {
      TrackedFrame t;
      t.index = item->index;
      t.frame = item->frame;
      const Frame& frame = *item->frame;
      if (tracker) {
        std::vector<tracking::NewLandmark> fix;
        {
          std::lock_guard<std::mutex> lock(s.tracker_fix_mutex);
          fix.swap(s.tracker_fix);
        }
        tracker->CorrectLandmarks(fix);
        const auto t0 = Clock::now();
        t.tracking = tracker->Track(frame);
        s.tracking_times.Add("track", MsSince(t0));
        t.T_o_c = t.tracking.T_w_c;
        t.lost = t.tracking.status == tracking::TrackingStatus::kLost;
        t.is_keyframe = t.tracking.is_keyframe && !t.lost;
        t.keyframe = t.tracking.keyframe;
      } else {
        const auto& poses = *s.supplied_poses;
        if (item->index >= poses.size()) {
          throw InputError(reader_.Info().path,
                           "supplied poses end before frame " + std::to_string(item->index));
        }
        t.T_o_c = poses[item->index].T_w_c;
        const SuppliedKeyframeOptions& k = o.supplied_keyframes;
        t.is_keyframe = !last_keyframe_pose ||
                        t.index - last_keyframe_index >= static_cast<std::size_t>(k.every_frames) ||
                        (last_keyframe_pose->translation() - t.T_o_c.translation()).norm() >
                            k.max_translation_m ||
                        MovedDeg(*last_keyframe_pose, t.T_o_c) > k.max_rotation_deg;
        if (t.is_keyframe) {
          t.keyframe = KeyframeId(next_keyframe++);
          last_keyframe_pose = t.T_o_c;
          last_keyframe_index = t.index;
        }
      }
      if (t.lost) {
        ++s.tracking_counters.frames_lost;
        ++s.frames_lost;
      } else {
        ++s.tracking_counters.frames_tracked;
      }
      if (o.grid.use_color) {
        if (!frame.color.empty()) {
          t.color = frame.color;
        } else if (!frame.gray.empty()) {
          cv::cvtColor(frame.gray, t.color, cv::COLOR_GRAY2BGR);
        }
      }
      if (frame.HasDepth()) {
        t.depth = frame.depth;
      } else if (frame.IsStereo() && s.rig && !t.lost) {
        const auto t0 = Clock::now();
        t.depth = tracking::DisparityToDepth(
            tracking::ComputeDisparity(frame.gray, frame.gray_right, o.dense_stereo), *s.rig);
        s.tracking_times.Add("dense_stereo", MsSince(t0));
      }
      // A checkpoint after every `every` frames read (frame index + 1 a multiple of it).
      if (every > 0 && (t.index + 1) % every == 0 && t.index + 1 < s.total) {
        TrackingThreadState state;
        if (tracker) state.tracker = tracker->SaveState();
        state.next_keyframe = next_keyframe;
        state.has_last_keyframe = last_keyframe_pose.has_value();
        if (last_keyframe_pose) state.last_keyframe_pose = *last_keyframe_pose;
        state.last_keyframe_index = last_keyframe_index;
        t.checkpoint_tracking = std::make_shared<const std::string>(state.Encode());
      }
      if (!s.tracked.Push(std::move(t))) break;
    }
    s.tracked.Close();
  };

  // ---- mapping: the only writer of the primary grid; every fused frame to the store; swap.
  auto mapping_body = [&] {
    s.primary = std::make_shared<mapping::TsdfGrid>(o.grid);
    const std::unique_ptr<mapping::Integrator> integrator =
        mapping::MakeIntegrator(o.integrator, o.integrator_options);
    DepthFilterChain filters(o.filters);
    PipelineCounters& c = s.mapping_counters;
    StageTimes& times = s.mapping_times;
    std::unordered_map<std::int64_t, Pose> T_o_k;          // odometry pose of each keyframe
    KeyframeId reference;                                  // newest keyframe
    std::map<std::int64_t, Pose> supplied_keyframe_poses;  // supplied mode: T_w_k = T_o_k
    std::size_t frames_in_grid = 0, keyframes_in_grid = 0;
    // Landmarks the tracker created between keyframes (tracker.landmarks_every_frame), in their
    // reference keyframe's frame, until a keyframe observes them: the BA learns a landmark from
    // the request of the first keyframe that observes it. Dropped when the next two keyframes do
    // not (the tracker has most likely forgotten it by then).
    struct PendingLandmark {
      LandmarkId id;
      KeyframeId reference;
      Eigen::Vector3d p_ref;
      int keyframes_passed = 0;
    };
    std::vector<PendingLandmark> pending_landmarks;

    auto T_w_k = [&](KeyframeId k) {
      return s.use_store ? s.store->T_w_c(k) : T_o_k.at(k.value());
    };
    // Only the depth range the integrator uses is stored: one far stereo pixel (tiny disparity,
    // z of kilometres) would otherwise set the store's quantum (max z / 65535) to metres and
    // terrace every surface of the re-fusion.
    auto storable_depth = [&](const cv::Mat& depth) {
      if (depth.empty()) return cv::Mat();
      const cv::Mat out_of_range =
          (depth < o.integrator_options.min_depth_m) | (depth > o.integrator_options.max_depth_m);
      cv::Mat stored = depth.clone();
      stored.setTo(std::numeric_limits<float>::quiet_NaN(), out_of_range);
      return stored;
    };
    // Notes how a frame is in the primary grid (s.grid_frames). After a frame went into the store
    // (`stored`) it also tells the refresh thread, whose offer may be stale now.
    auto note_frame = [&](FrameId frame, const Pose& T_w_c, const mapping::PoseUncertainty& u,
                          bool in_grid, bool stored) {
      {
        std::lock_guard<std::mutex> lock(s.slot_mutex);
        s.grid_frames.push_back({frame, T_w_c, u, in_grid});
        if (stored) s.fused_in_store = s.store->fused_frames();
      }
      if (stored) s.slot_cv.notify_all();
    };
    // At a frame boundary: swap in a refreshed grid that holds every stored frame.
    auto swap_if_ready = [&] {
      const auto t0 = Clock::now();
      std::unique_lock<std::mutex> lock(s.slot_mutex);
      if (!s.slot || s.slot->fused_frames != s.fused_in_store) return;
      RefreshedGrid refreshed = std::move(*s.slot);
      s.slot.reset();
      s.retired = std::move(s.primary);  // freed by the refresh thread, not here
      s.primary = std::shared_ptr<mapping::TsdfGrid>(std::move(refreshed.grid));
      s.grid_frames = std::move(refreshed.frames);
      s.swapped = true;
      lock.unlock();
      s.slot_cv.notify_all();
      frames_in_grid = refreshed.frames_in_grid;
      keyframes_in_grid = refreshed.keyframes_in_grid;
      c.frames_replayed += refreshed.replayed;
      c.refreshes_incremental += refreshed.incremental ? 1 : 0;
      c.refresh_frames_reintegrated += refreshed.reintegrated;
      c.refresh_frames_kept += refreshed.kept;
      ++c.refreshes;
      ++s.refreshes;
      times.Add("swap_stall", MsSince(t0));
      Log().debug("run: refresh swapped in ({} frames, {} keyframes, {} fused after the snapshot)",
                  frames_in_grid, keyframes_in_grid, refreshed.replayed);
    };

    // Resuming: the checkpoint's grid, records and reference keyframe.
    std::size_t lost_frames = 0;  // tracked frames that were lost (for the checkpoint counters)
    if (s.resume) {
      const PipelineCheckpoint& r = *s.resume;
      s.primary = std::shared_ptr<mapping::TsdfGrid>(std::move(s.resumed_primary));
      s.records = r.records;
      reference = r.reference;
      if (reference.valid()) T_o_k[reference.value()] = r.T_o_reference;
      frames_in_grid = r.frames_in_grid;
      keyframes_in_grid = r.keyframes_in_grid;
      lost_frames = r.counters.frames_lost;
      s.frames_fused = c.frames_fused_primary;
      s.keyframes = c.keyframes;
      // The checkpoint does not say which poses the resumed grid's frames were fused with: as
      // unknown they differ from every pose, so the first refresh after the resume rebuilds.
      std::lock_guard<std::mutex> lock(s.slot_mutex);
      if (s.store) {
        for (const FusedFrameInfo& f : s.store->FusedFrames()) {
          s.grid_frames.push_back({f.frame, UnknownPose(), {}, f.depth_quantum_m > 0.0});
        }
        s.fused_in_store = s.store->fused_frames();
      }
    }
    // A checkpoint of the state after frame `index` (docs/pipeline.md "Checkpoints"), taken at
    // the next frame boundary, where every thread's part is consistent with that frame: the BA
    // thread's state, a snapshot of the store and a copy of the primary grid. The checkpoint
    // thread writes it; this thread stalls only for the copies, and for the previous checkpoint
    // if that is still being written (one in flight, one grid copy).
    std::future<void> previous_written;
    auto take_checkpoint = [&](std::size_t index, const std::string& tracking_state) {
      const auto t0 = Clock::now();
      if (previous_written.valid()) {
        previous_written.wait();  // broken (the writer failed): the run is failing
        if (s.failed) return;
      }
      CheckpointJob job;
      PipelineCheckpoint& ck = job.checkpoint;
      if (s.use_store) {
        // The BA thread answers in queue order, after every keyframe before the checkpoint; a
        // running solve is aborted so that the answer comes soon.
        auto promise = std::make_shared<std::promise<std::string>>();
        std::future<std::string> answer = promise->get_future();
        BaRequest request;
        request.checkpoint = promise;
        if (!s.ba_requests.Push(std::move(request))) return;  // failing: no checkpoint
        s.ba_abort = true;
        ck.ba_state = answer.get();
        job.store = s.store->TakeSnapshot();
      }
      job.primary = std::make_unique<const mapping::TsdfGrid>(s.primary->Clone());
      ck.fingerprint = o.checkpoint.fingerprint;
      ck.next_index = index + 1;
      ck.counters = c;
      ck.counters.checkpoints = 0;
      ck.counters.frames_read = index + 1;
      ck.counters.frames_skipped = index + 1 - s.records.size();
      ck.counters.frames_lost = lost_frames;
      ck.counters.frames_tracked = s.records.size() - lost_frames;
      ck.records = s.records;
      ck.reference = reference;
      if (reference.valid()) ck.T_o_reference = T_o_k.at(reference.value());
      ck.frames_in_grid = frames_in_grid;
      ck.keyframes_in_grid = keyframes_in_grid;
      ck.tracking_state = tracking_state;
      previous_written = job.written.get_future();
      s.checkpoint_jobs.Push(std::move(job));  // closed: failing, nothing to write
      times.Add("checkpoint", MsSince(t0));
    };
    std::optional<std::pair<std::size_t, std::shared_ptr<const std::string>>> pending_checkpoint;

    while (std::optional<TrackedFrame> item = s.tracked.Pop()) {
      if (pending_checkpoint) {
        take_checkpoint(pending_checkpoint->first, *pending_checkpoint->second);
        pending_checkpoint.reset();
      }
      swap_if_ready();
      TrackedFrame& t = *item;
      if (t.checkpoint_tracking) pending_checkpoint.emplace(t.index, t.checkpoint_tracking);
      if (t.lost) ++lost_frames;
      const Frame& frame = *t.frame;
      const mapping::PoseUncertainty frame_uncertainty =
          UncertaintyOf(o.integrator_options, t.tracking.covariance, t.tracking.covariance_ok);
      Pose T_w_c = t.T_o_c;
      Pose T_ref_c = Pose::Identity();
      std::unique_lock<std::mutex> pose_lock(s.pose_mutex, std::defer_lock);
      if (t.is_keyframe) {
        // Insertion pose: through the previous reference keyframe's corrected pose.
        pose_lock.lock();
        Pose T_w_new = t.T_o_c;
        if (reference.valid() && s.use_store) {
          T_w_new = T_w_k(reference) * (T_o_k.at(reference.value()).inverse() * t.T_o_c);
        }
        T_o_k[t.keyframe.value()] = t.T_o_c;
        reference = t.keyframe;
        T_w_c = T_w_new;
        if (s.use_store) {
          Keyframe kf;
          kf.id = t.keyframe;
          kf.frame = frame.id;
          kf.t_ns = frame.t_ns;
          kf.T_w_c = T_w_new;
          kf.covariance = t.tracking.covariance;
          kf.covariance_ok = t.tracking.covariance_ok;
          const double level_scale = o.tracker.features.pyramid_scale;
          for (const tracking::Observation& ob : t.tracking.observations) {
            optimization::BaObservation b;
            b.keyframe = kf.id;
            b.landmark = ob.landmark;
            b.u = ob.u;
            b.v = ob.v;
            b.u_right = ob.u_right;
            b.sigma_px = o.tracker.sigma_px * std::pow(level_scale, ob.octave);
            kf.observations.push_back(b);
          }
          // Depth (after the filters, below) and colour are added with the images.
          BaRequest request;
          request.keyframe = kf.id;
          request.T_o_k = t.T_o_c;
          const Pose T_w_o = T_w_new * t.T_o_c.inverse();
          for (const tracking::NewLandmark& l : t.tracking.new_landmarks) {
            request.new_landmarks.emplace_back(l.id, T_w_o * l.p_w);
          }
          if (!pending_landmarks.empty()) {
            std::unordered_set<std::int64_t> observed;
            for (const optimization::BaObservation& b : kf.observations) {
              observed.insert(b.landmark.value());
            }
            std::vector<PendingLandmark> kept;
            for (PendingLandmark& p : pending_landmarks) {
              if (observed.count(p.id.value())) {
                request.new_landmarks.emplace_back(p.id, T_w_k(p.reference) * p.p_ref);
              } else if (++p.keyframes_passed < 2) {
                kept.push_back(p);
              }
            }
            pending_landmarks = std::move(kept);
          }
          cv::Mat depth = t.depth.empty() ? cv::Mat() : t.depth.clone();
          if (!depth.empty()) filters.Apply(&depth, s.camera, T_w_c, &times);
          kf.images.depth = storable_depth(depth);
          kf.images.color = t.color;
          t.depth = depth;  // fused below without filtering twice
          kf.features = std::move(t.tracking.keyframe_features);
          s.store->Add(std::move(kf));
          note_frame(frame.id, T_w_c, frame_uncertainty, !t.lost && !depth.empty(),
                     o.refresh.enabled);
          pose_lock.unlock();
          s.ba_requests.Push(std::move(request));
          // A running solve gives way when a second keyframe arrived during it (the BA thread
          // drains the queue before each solve): it is falling behind.
          if (s.ba_requests.size() >= 2) s.ba_abort = true;
        }
        ++c.keyframes;
        ++s.keyframes;
      } else if (reference.valid()) {
        T_ref_c = T_o_k.at(reference.value()).inverse() * t.T_o_c;
        // Without BA the map pose is the odometry pose, taken as it is (as in the trajectory).
        if (s.use_store) {
          T_w_c = T_w_k(reference) * T_ref_c;
          const Pose T_ref_o = T_o_k.at(reference.value()).inverse();
          for (const tracking::NewLandmark& l : t.tracking.new_landmarks) {
            pending_landmarks.push_back({l.id, reference, T_ref_o * l.p_w});
          }
        }
      }
      s.records.push_back({frame.id, frame.t_ns, reference, T_ref_c, t.T_o_c});
      if (t.lost || t.depth.empty()) continue;
      cv::Mat depth = t.depth;
      if (!(t.is_keyframe && s.use_store)) {
        if (!filters.empty()) {
          depth = depth.clone();
          filters.Apply(&depth, s.camera, T_w_c, &times);
        }
      }
      const cv::Mat color = t.color;
      {
        const auto t0 = Clock::now();
        integrator->Integrate(depth, s.camera, T_w_c, s.primary.get(), color, frame_uncertainty);
        times.Add("integrate", MsSince(t0));
      }
      ++c.frames_fused_primary;
      ++s.frames_fused;
      ++frames_in_grid;
      if (t.is_keyframe) ++keyframes_in_grid;
      // Every fused frame goes into the store (keyframes above), so that a refresh re-fuses all
      // of them with corrected poses (issue 6: no frame lost).
      if (o.refresh.enabled && !t.is_keyframe && reference.valid()) {
        const auto t0 = Clock::now();
        s.store->AddFrame(frame.id, frame.t_ns, reference, T_ref_c,
                          KeyframeImages{storable_depth(depth), color});
        times.Add("store_frame", MsSince(t0));
        note_frame(frame.id, T_w_c, frame_uncertainty, true, true);
      } else if (!o.refresh.enabled && !(t.is_keyframe && s.use_store)) {
        // Without the refresh the entries need not follow the store (a keyframe is noted above).
        note_frame(frame.id, T_w_c, frame_uncertainty, true, false);
      }
      if (c.frames_fused_primary % 10 == 0) s.voxels = s.primary->ActiveVoxelCount();
      if (c.frames_fused_primary % 100 == 0)
        s.primary_mb = BytesToMb(static_cast<double>(s.primary->MemoryBytes()));
    }
    s.checkpoint_jobs.Close();  // the checkpoint thread writes what it holds, then ends
    if (s.failed) return;

    // End of the data: final BA, final refresh, swap (DESIGN.md step 8).
    if (s.use_store) {
      BaRequest final_request;
      final_request.final = true;
      s.ba_requests.Push(std::move(final_request));
      s.ba_requests.Close();
      std::unique_lock<std::mutex> lock(s.slot_mutex);
      s.slot_cv.wait(lock, [&] { return s.ba_done || s.failed; });
    }
    if (o.refresh.enabled) {
      s.refresh_requests.Push(RefreshRequest{true});
      s.refresh_requests.Close();
      for (;;) {
        {
          std::unique_lock<std::mutex> lock(s.slot_mutex);
          s.slot_cv.wait(lock, [&] {
            return (s.slot && s.slot->fused_frames == s.fused_in_store) || s.refresh_done ||
                   s.failed;
          });
          if (s.failed || (!s.slot && s.refresh_done)) break;
        }
        swap_if_ready();
      }
    }
    c.frames_in_final_grid = frames_in_grid;
    c.keyframes_in_final_grid = keyframes_in_grid;
    s.voxels = s.primary->ActiveVoxelCount();
    s.primary_mb = BytesToMb(static_cast<double>(s.primary->MemoryBytes()));
  };

  // ---- BA: local BA per new keyframe, global every N keyframes and at the end.
  auto ba_body = [&] {
    BaLandmarks landmarks;
    KeyframeId newest_absorbed;  // the newest keyframe whose request this thread has taken
    std::unordered_map<std::int64_t, Pose> T_o_k;  // odometry pose of each keyframe
    const optimization::BundleAdjuster local(o.ba.local);
    const optimization::BundleAdjuster global(o.ba.global);
    optimization::PinholeParams camera;
    camera.fx = s.camera.fx;
    camera.fy = s.camera.fy;
    camera.cx = s.camera.cx;
    camera.cy = s.camera.cy;
    camera.baseline_m = s.rig ? s.rig->baseline_m : o.tracker.rgbd_virtual_baseline_m;
    std::size_t since_global = 0;
    PipelineCounters& c = s.ba_counters;
    std::optional<tracking::LoopDetector> detector;
    if (o.loop.enabled) {
      detector.emplace(o.loop.detector, s.vocabulary, camera);
      // Candidates' features come from the store (spilled with the images), so the detector's
      // memory is its bag-of-words database only.
      detector->SetFeatureSource([&s](KeyframeId id) { return s.store->Info(id).features; });
    }
    tracking::KeyframeFeatures loop_features;  // the query keyframe's, of the newest loop
    // The loops accepted so far, as pose-graph edges (a resumed run starts without the earlier
    // ones: its poses carry them).
    std::vector<optimization::PoseGraphEdge> loop_edges;
    const optimization::PoseGraphOptimizer pose_graph(o.loop.pose_graph);
    if (s.resumed_ba) {
      // Resuming: the checkpoint's landmarks; observations are read from the store as usual;
      // the place-recognition database is rebuilt from the stored keyframes' features.
      for (const auto& [id, p] : s.resumed_ba->landmarks) landmarks.Set(id, p);
      since_global = s.resumed_ba->since_global;
      // Every keyframe of the checkpoint's store was absorbed before its state was taken.
      const std::vector<std::pair<KeyframeId, Pose>> stored = s.store->Poses();
      if (!stored.empty()) newest_absorbed = stored.back().first;
      if (detector) {
        for (const KeyframeInfo& info : s.store->AllInfo())
          detector->Process(info.id, info.features);
      }
    }

    // The stored keyframes this thread has absorbed (their landmarks are set), oldest first; the
    // observations of those not read yet are read from the store, once (they never change). A
    // keyframe stored but still queued is left out: its observations of the landmarks it made
    // would be dropped as not held (BaLandmarks::AddKeyframe).
    auto absorbed_poses = [&] {
      std::vector<std::pair<KeyframeId, Pose>> poses = s.store->Poses();
      poses.erase(std::remove_if(poses.begin(), poses.end(),
                                 [&](const std::pair<KeyframeId, Pose>& p) {
                                   return !newest_absorbed.valid() || newest_absorbed < p.first;
                                 }),
                  poses.end());
      for (const auto& [id, pose] : poses) {
        if (!landmarks.HasKeyframe(id)) landmarks.AddKeyframe(id, s.store->Info(id).observations);
      }
      return poses;
    };
    // ba.cull_single_view_landmarks: keyframes [cull_next, horizon) of the pose list lose the
    // landmarks only they observe; no new keyframe can see those any more (the tracker forgets a
    // landmark unseen for map.max_unseen_frames frames, and keyframes are at least a frame apart).
    std::size_t cull_next = 0;
    const std::size_t cull_lag =
        static_cast<std::size_t>(std::max(0, o.ba.local.local_window_keyframes)) +
        static_cast<std::size_t>(std::max(0, o.tracker.map.max_unseen_frames)) + 1;
    auto cull = [&](const std::vector<std::pair<KeyframeId, Pose>>& poses) {
      if (!o.ba.cull_single_view_landmarks || poses.size() <= cull_lag) return;
      for (; cull_next < poses.size() - cull_lag; ++cull_next)
        s.landmarks_culled += landmarks.CullSingleView(poses[cull_next].first);
    };

    // Writes a loop closure's poses back. Keyframes added after the snapshot chain from its newest
    // keyframe by odometry: they move with that keyframe's correction, under pose_mutex. Local
    // BA results are written without this: the newest keyframe is the least constrained one, and
    // passing its correction on fed back into the next solves (a 500-frame walk diverged by
    // 160 m; without it the BA tracks the odometry within 3 m).
    auto write_back = [&](const std::vector<std::pair<KeyframeId, Pose>>& solved,
                          const std::vector<std::pair<KeyframeId, Pose>>& snapshot) {
      std::lock_guard<std::mutex> lock(s.pose_mutex);
      const KeyframeId last = snapshot.back().first;
      Pose correction = Pose::Identity();
      for (const auto& [id, pose] : solved) {
        if (id == last) correction = pose * snapshot.back().second.inverse();
      }
      std::vector<std::pair<KeyframeId, Pose>> all = solved;
      for (const auto& [id, pose] : s.store->Poses()) {
        if (last < id) all.emplace_back(id, correction * pose);
      }
      s.store->SetPoses(all);
    };

    // An accepted loop: the query keyframe observes the match keyframe's landmarks (the
    // verification's inlier pairs), a pose graph moves every keyframe, landmarks follow the
    // keyframe that first observed them; the global BA that follows refines it all.
    auto close_loop = [&](const tracking::LoopCandidate& lc) {
      const auto t0 = Clock::now();
      absorbed_poses();  // the observations of the query keyframe (and the others)
      const KeyframeInfo match = s.store->Info(lc.match);
      int added = 0, restored = 0;
      for (const auto& [qi, mi] : lc.matches) {
        const auto q = static_cast<std::size_t>(qi), m = static_cast<std::size_t>(mi);
        if (m >= match.features.landmarks.size() || q >= loop_features.keypoints.size()) continue;
        const LandmarkId l = match.features.landmarks[m];
        if (!l.valid()) continue;
        if (!landmarks.Contains(l)) {
          // Culled (seen by the match keyframe only): back from the match keyframe's stored
          // observation and its point, at the keyframe's current pose — where the culled
          // landmark's BA optimum was, the single observation fitted exactly.
          const Eigen::Vector3d& p_c = match.features.points_c[m];
          const auto ob =
              std::find_if(match.observations.begin(), match.observations.end(),
                           [&](const optimization::BaObservation& b) { return b.landmark == l; });
          if (!o.ba.cull_single_view_landmarks || !p_c.allFinite() ||
              ob == match.observations.end())
            continue;
          landmarks.Set(l, match.T_w_c * p_c);
          landmarks.AddObservation(*ob);
          --s.landmarks_culled;
          ++restored;
        }
        optimization::BaObservation ob;
        ob.keyframe = lc.query;
        ob.landmark = l;
        ob.u = loop_features.keypoints[q].pt.x;
        ob.v = loop_features.keypoints[q].pt.y;
        const Eigen::Vector3d& p_c = loop_features.points_c[q];
        ob.u_right = std::isfinite(p_c.z()) && p_c.z() > 0.0
                         ? ob.u - camera.fx * camera.baseline_m / p_c.z()
                         : NAN;
        ob.sigma_px = o.tracker.sigma_px *
                      std::pow(o.tracker.features.pyramid_scale, loop_features.keypoints[q].octave);
        if (landmarks.AddObservation(ob)) ++added;
      }
      // Pose graph over every keyframe: sequential edges from the current poses, the loop edge.
      const std::vector<std::pair<KeyframeId, Pose>> before = s.store->Poses();
      optimization::PoseGraphProblem graph;
      for (std::size_t k = 0; k < before.size(); ++k) {
        graph.nodes.push_back({before[k].first, before[k].second, k == 0});
      }
      // Sequential edges: sigmas grow with the distance between the keyframes (odometry drift
      // is per metre: loop.translation_sigma_per_m, loop.rotation_sigma_rad_per_m), with floors.
      auto sequential_information = [&](double distance_m) {
        const double st =
            std::max(o.loop.min_translation_sigma_m, o.loop.translation_sigma_per_m * distance_m);
        const double sr =
            std::max(o.loop.min_rotation_sigma_rad, o.loop.rotation_sigma_rad_per_m * distance_m);
        Matrix6d information = Matrix6d::Zero();
        information.diagonal() << Eigen::Vector3d::Constant(1.0 / (sr * sr)),
            Eigen::Vector3d::Constant(1.0 / (st * st));
        return information;
      };
      for (std::size_t k = 1; k < before.size(); ++k) {
        const Pose T_prev_k = before[k - 1].second.inverse() * before[k].second;
        graph.edges.push_back({before[k - 1].first, before[k].first, T_prev_k,
                               sequential_information(T_prev_k.translation().norm())});
      }
      Matrix6d loop_information = sequential_information(0.0);
      if (lc.covariance_ok) {
        const Eigen::LDLT<Matrix6d> ldlt(lc.covariance);
        if (ldlt.info() == Eigen::Success && ldlt.isPositive()) {
          loop_information = ldlt.solve(Matrix6d::Identity());
          loop_information = 0.5 * (loop_information + loop_information.transpose());
        }
      }
      // Every loop accepted before stays an edge: with only the new one, a loop to a place many
      // laps back bent the laps between, which earlier loops had aligned, and the next loops to
      // them disagreed (a 5 000-frame laps run diverged by 1 km within four loops).
      loop_edges.push_back({lc.match, lc.query, lc.T_match_query, loop_information});
      graph.edges.insert(graph.edges.end(), loop_edges.begin(), loop_edges.end());
      const optimization::PoseGraphSummary summary = pose_graph.Solve(&graph);
      s.ba_times.Add("pose_graph", MsSince(t0));
      if (!summary.usable) {
        Log().warn("run: loop {} -> {} accepted, but the pose graph failed", lc.query.value(),
                   lc.match.value());
        loop_edges.pop_back();
        return;
      }
      std::unordered_map<std::int64_t, Pose> correction;  // T_new * T_old^-1 per keyframe
      std::vector<std::pair<KeyframeId, Pose>> moved;
      for (std::size_t k = 0; k < before.size(); ++k) {
        correction[before[k].first.value()] = graph.nodes[k].T_w_c * before[k].second.inverse();
        moved.emplace_back(before[k].first, graph.nodes[k].T_w_c);
      }
      landmarks.MoveWithFirstObserver(correction);
      write_back(moved, before);
      ++c.loops_accepted;
      Log().info(
          "run: loop closed: keyframe {} -> {} ({} inliers, {} landmark observations "
          "added, {} culled landmarks restored), pose graph moved the newest keyframe {:.2f} m",
          lc.query.value(), lc.match.value(), lc.inliers, added, restored,
          (moved.back().second.translation() - before.back().second.translation()).norm());
    };
    while (std::optional<BaRequest> request = s.ba_requests.Pop()) {
      bool final = request->final;
      std::size_t new_keyframes = 0;
      std::optional<tracking::LoopCandidate> loop;
      auto absorb = [&](const BaRequest& r) {
        if (r.checkpoint) {  // every keyframe before it is absorbed: answer with the state
          BaThreadState state;
          state.landmarks = landmarks.All();
          state.since_global = since_global + new_keyframes;
          state.counters = c;
          r.checkpoint->set_value(state.Encode());
          return;
        }
        if (!r.keyframe.valid()) return;
        ++new_keyframes;
        newest_absorbed = r.keyframe;
        T_o_k[r.keyframe.value()] = r.T_o_k;
        KeyframeInfo info = s.store->Info(r.keyframe);
        // The landmarks were placed at the keyframe's insertion pose; it may have moved since.
        const Pose moved_since = info.T_w_c * info.T_w_c_initial.inverse();
        for (const auto& [id, p] : r.new_landmarks) landmarks.Set(id, moved_since * p);
        if (detector) {
          const auto t0 = Clock::now();
          std::optional<tracking::LoopCandidate> found =
              detector->Process(r.keyframe, info.features);
          s.ba_times.Add("loop_detection", MsSince(t0));
          if (found) {
            loop = std::move(found);
            loop_features = std::move(info.features);
          }
        }
      };
      absorb(*request);
      while (std::optional<BaRequest> more = s.ba_requests.TryPop()) {
        absorb(*more);
        final = final || more->final;
      }
      if (new_keyframes == 0 && !final) continue;  // a checkpoint request only
      s.ba_abort = false;
      since_global += new_keyframes;
      if (loop) close_loop(*loop);
      const bool do_global =
          loop.has_value() ||
          (final ? o.ba.global_at_end
                 : (o.ba.global_every_keyframes > 0 &&
                    since_global >= static_cast<std::size_t>(o.ba.global_every_keyframes)));
      if (final && !do_global) break;
      int window = do_global ? 0 : o.ba.local.local_window_keyframes;

      // The problem: the window's keyframes, the landmarks they observe, and every other
      // keyframe observing those (fixed by the adjuster, outside the window).
      const std::vector<std::pair<KeyframeId, Pose>> poses = absorbed_poses();
      cull(poses);
      if (poses.size() < 2) continue;
      if (loop && !final && o.loop.ba_window_margin_keyframes > 0) {
        // The BA after a loop frees the keyframes from the margin before the match to the newest
        // (one lap on a revisited area), older ones observing their landmarks held fixed: its
        // cost is bounded by the lap, not the run (LoopOptions::ba_window_margin_keyframes).
        const auto match = std::lower_bound(
            poses.begin(), poses.end(), loop->match,
            [](const std::pair<KeyframeId, Pose>& p, KeyframeId id) { return p.first < id; });
        const auto from = static_cast<std::size_t>(std::max<std::ptrdiff_t>(
            0, (match - poses.begin()) - o.loop.ba_window_margin_keyframes));
        window = from > 0 ? static_cast<int>(poses.size() - from) : 0;
      }
      // One solve over poses[first_free, end_free) (end_free 0: to the newest) and its write-back.
      auto solve = [&](const std::vector<std::pair<KeyframeId, Pose>>& poses,
                       std::size_t first_free, std::size_t end_free, bool later_fixed) {
        optimization::BaProblem problem =
            landmarks.Problem(poses, first_free, camera, end_free, later_fixed);
        s.ba_running = true;
        const auto t0 = Clock::now();
        optimization::BaResult result;
        if (do_global && window > 0) {
          optimization::BaOptions lap = o.ba.global;
          lap.local_window_keyframes = window;
          result = optimization::BundleAdjuster(lap).Solve(&problem, &s.ba_abort);
        } else {
          result = (do_global ? global : local).Solve(&problem, final ? nullptr : &s.ba_abort);
        }
        s.ba_times.Add(do_global ? "ba_global" : "ba", MsSince(t0));
        s.ba_running = false;
        ++c.ba_runs;
        ++s.ba_runs;
        // Memory of this thread's state every 10th solve (the estimate walks every landmark).
        if (c.ba_runs % 10 == 1) {
          s.ba_state_mb = BytesToMb(static_cast<double>(landmarks.MemoryBytes()));
          if (detector)
            s.loop_detector_mb = BytesToMb(static_cast<double>(detector->MemoryBytes()));
        }
        if (result.summary.termination == optimization::SolveTermination::kAborted) ++c.ba_aborted;
        if (!result.summary.usable) return;
        std::vector<std::pair<KeyframeId, Pose>> updated, corrections;
        double moved_m = 0.0, moved_deg = 0.0;
        {
          std::unordered_map<std::int64_t, Pose> before;
          for (const auto& [id, pose] : poses) before[id.value()] = pose;
          for (std::size_t k = 0; k < problem.keyframes.size(); ++k) {
            const auto& kf = problem.keyframes[k];
            if (kf.fixed) continue;
            updated.emplace_back(kf.id, kf.T_w_c);
            const Pose& b = before.at(kf.id.value());
            corrections.emplace_back(kf.id, kf.T_w_c * b.inverse());
            moved_m = std::max(moved_m, (kf.T_w_c.translation() - b.translation()).norm());
            moved_deg = std::max(moved_deg, MovedDeg(b, kf.T_w_c));
          }
        }
        // A solve that moved a keyframe implausibly far (a diverged problem, seen once as a 44 km
        // jump on a 5000-frame walk) is not written back.
        const double max_m = do_global ? o.ba.max_global_correction_m : o.ba.max_local_correction_m;
        if (!(moved_m <= max_m) || !(moved_deg <= o.ba.max_correction_deg)) {
          ++c.ba_implausible;
          Log().warn("run: {} BA moved a keyframe {:.2f} m / {:.2f} deg: not written back",
                     do_global ? "global" : "local", moved_m, moved_deg);
          return;
        }
        ++c.ba_usable;
        s.store->SetPoses(updated);
        // ba.covariance: the local BA's pose covariances replace the tracker's in the store (what
        // a pose-aware refresh fuses with, ALGORITHMS.md §13).
        for (const auto& kc : result.covariances)
          s.store->SetCovariance(kc.keyframe, kc.covariance);
        c.ba_covariances += result.covariances.size();
        landmarks.Update(problem);
        for (const auto& [id, correction] : corrections) landmarks.MoveSingleView(id, correction);
        if (o.ba.correct_tracker) {
          // The tracker tracks the next frames against the solved landmarks, expressed in its
          // odometry frame through the snapshot's newest keyframe (the one its current pose chains
          // from): T_o_w = T_o_k T_w_k^-1 with the solved T_w_k. Without this the tracker keeps
          // its own unrefined map and the odometry drifts as if there were no BA.
          const KeyframeId newest = poses.back().first;
          Pose T_w_newest = poses.back().second;
          for (const auto& [id, pose] : updated) {
            if (id == newest) T_w_newest = pose;
          }
          const auto it = T_o_k.find(newest.value());
          if (it != T_o_k.end()) {
            const Pose T_o_w = it->second * T_w_newest.inverse();
            std::vector<tracking::NewLandmark> fix;
            fix.reserve(problem.landmarks.size());
            for (const auto& l : problem.landmarks) fix.push_back({l.id, T_o_w * l.p_w});
            std::lock_guard<std::mutex> lock(s.tracker_fix_mutex);
            s.tracker_fix.insert(s.tracker_fix.end(), fix.begin(), fix.end());
          }
        }
        if (o.refresh.enabled && !final) s.refresh_requests.Push(RefreshRequest{false});
      };
      if (do_global) {
        ++c.global_ba_runs;
        since_global = 0;
      }
      const auto max_keyframes = static_cast<std::size_t>(o.ba.global_max_keyframes);
      if (do_global && window == 0 && max_keyframes > 0 && poses.size() > max_keyframes) {
        // A global BA over more keyframes than ba.global_max_keyframes runs as overlapping chunks
        // of that many free keyframes, oldest first (each starts from the poses and landmarks
        // the previous chunks solved; the rest fixed): its memory is a chunk's, not the run's.
        // ba.global_chunk_passes: further sweeps hold the keyframes after each chunk fixed.
        bool aborted = false;
        for (int pass = 0; pass < o.ba.global_chunk_passes && !aborted; ++pass) {
          for (const auto& [begin, end] : GlobalBaChunks(poses.size(), max_keyframes)) {
            solve(begin == 0 && pass == 0 ? poses : absorbed_poses(), begin, end, pass > 0);
            aborted = !final && s.ba_abort;
            if (aborted) break;  // a new keyframe waits
          }
        }
      } else {
        if (window > 0 && o.loop.ba_max_keyframes > 0 && do_global) {
          // The BA after a loop to a place far back frees at most loop.ba_max_keyframes.
          window = std::min(window, o.loop.ba_max_keyframes);
        }
        const std::size_t first_free = window > 0 && poses.size() > static_cast<std::size_t>(window)
                                           ? poses.size() - static_cast<std::size_t>(window)
                                           : 0;
        solve(poses, first_free, 0, false);
      }
      // A global solve's memory back to the system: the RSS is what a user's budget sees.
      if (do_global) ReleaseFreeHeap();
    }
    s.landmarks = landmarks.size();
    s.observations_not_held = landmarks.dropped_observations();
    const BaLandmarks::TrackStats t = landmarks.Tracks(s.landmarks_culled);
    if (t.landmarks > 0) {
      // Track lengths (keyframes observing each landmark, culled ones had one) and the stereo
      // share of the held observations: what the BA has to work with (docs/benchmarks.md "BA and
      // drift").
      Log().info(
          "run: landmark tracks: {} landmarks ({} culled), keyframes per landmark mean {:.2f}, "
          "p50 {}, p90 {}, max {}, {:.1f} % in >= 3 keyframes; {} observations held, {:.1f} % "
          "stereo; {} observations of landmarks not held",
          t.landmarks, s.landmarks_culled, t.mean_keyframes, t.p50, t.p90, t.max,
          100.0 * t.share_in_three_or_more, t.observations, 100.0 * t.stereo_share,
          landmarks.dropped_observations());
    }
    if (detector) c.loops_rejected = static_cast<std::size_t>(detector->stats().rejected);
    std::lock_guard<std::mutex> lock(s.slot_mutex);
    s.ba_done = true;
    s.slot_cv.notify_all();
  };

  // ---- refresh: a secondary grid from every stored frame when their poses moved.
  auto refresh_body = [&] {
    const std::unique_ptr<mapping::Integrator> integrator =
        mapping::MakeIntegrator(o.integrator, o.integrator_options);
    // refresh.incremental (docs/pipeline.md "Incremental refresh"): a copy of the grid last
    // swapped in, as offered, and how each stored frame [0, base_frames.size()) went into it.
    std::unique_ptr<mapping::TsdfGrid> base;
    std::vector<FusedAs> base_frames;
    // Every frame of a keyframe is fused with the keyframe's pose uncertainty.
    auto uncertainty_map = [&] {
      std::unordered_map<std::int64_t, mapping::PoseUncertainty> uncertainty;
      if (o.integrator_options.pose_aware_weights) {
        for (const auto& [id, cov] : s.store->Covariances()) {
          uncertainty[id.value()] = UncertaintyOf(o.integrator_options, cov.first, cov.second);
        }
      }
      return uncertainty;
    };
    // Fuses stored frames into `grid` (and `mirror` when not null), each with its reference
    // keyframe's pose from `poses`; appends how each went in to `fused_as`.
    auto fuse = [&](const std::vector<FusedFrameInfo>& frames,
                    const std::unordered_map<std::int64_t, Pose>& poses, RefreshedGrid* out,
                    std::vector<FusedAs>* fused_as, mapping::TsdfGrid* mirror = nullptr) {
      const auto uncertainty = uncertainty_map();
      for (const FusedFrameInfo& f : frames) {
        if (s.failed) return;
        ++out->fused_frames;
        FusedAs as;
        as.frame = f.frame;
        as.T_w_c = poses.at(f.reference.value()) * f.T_ref_c;
        const auto u = uncertainty.find(f.reference.value());
        if (u != uncertainty.end()) as.uncertainty = u->second;
        const std::shared_ptr<const KeyframeImages> images = s.store->FusedImages(f.sequence);
        as.in_grid = !images->depth.empty();
        fused_as->push_back(as);
        if (!as.in_grid) continue;
        integrator->Integrate(images->depth, s.camera, as.T_w_c, out->grid.get(), images->color,
                              as.uncertainty);
        if (mirror) {
          integrator->Integrate(images->depth, s.camera, as.T_w_c, mirror, images->color,
                                as.uncertainty);
        }
        ++out->frames_in_grid;
        if (f.is_keyframe) ++out->keyframes_in_grid;
      }
    };
    // The incremental step on the base (moved into out->grid): every frame of the base whose
    // pose moved more than epsilon (or whose pose uncertainty changed, with pose_aware_weights)
    // is de-integrated with the pose it was fused with and integrated with its new one. False
    // (out untouched, base kept) when the base does not fit the store.
    auto update_base = [&](const std::vector<FusedFrameInfo>& frames,
                           const std::unordered_map<std::int64_t, Pose>& poses, RefreshedGrid* out,
                           std::vector<FusedAs>* fused_as, bool final) {
      if (!base || base_frames.size() > frames.size()) return false;
      // The final refresh re-integrates every frame whose pose changed at all: the final map is
      // the map of the final poses.
      const double epsilon_m = final ? 0.0 : o.refresh.incremental_min_translation_m;
      const double epsilon_deg = final ? 0.0 : o.refresh.incremental_min_rotation_deg;
      for (std::size_t i = 0; i < base_frames.size(); ++i) {
        if (frames[i].sequence != i) return false;
      }
      const auto uncertainty = uncertainty_map();
      out->grid = std::move(base);
      *fused_as = std::move(base_frames);
      out->incremental = true;
      for (std::size_t i = 0; i < fused_as->size() && !s.failed; ++i) {
        const FusedFrameInfo& f = frames[i];
        FusedAs& as = (*fused_as)[i];
        ++out->fused_frames;
        if (as.in_grid) {
          ++out->frames_in_grid;
          if (f.is_keyframe) ++out->keyframes_in_grid;
        }
        const Pose T_w_c = poses.at(f.reference.value()) * f.T_ref_c;
        const auto u = uncertainty.find(f.reference.value());
        const mapping::PoseUncertainty pu =
            u != uncertainty.end() ? u->second : mapping::PoseUncertainty{};
        const bool moved = (T_w_c.translation() - as.T_w_c.translation()).norm() > epsilon_m ||
                           MovedDeg(as.T_w_c, T_w_c) > epsilon_deg ||
                           pu.translation_sigma_m != as.uncertainty.translation_sigma_m ||
                           pu.rotation_sigma_rad != as.uncertainty.rotation_sigma_rad;
        if (!moved || !as.in_grid) {
          ++out->kept;
          continue;
        }
        // The stored (quantised) depth is what the base was fused from: the inverse is exact
        // up to float rounding and the W_max clamp (docs/mapping.md "De-integration").
        const std::shared_ptr<const KeyframeImages> images = s.store->FusedImages(f.sequence);
        integrator->Deintegrate(images->depth, s.camera, as.T_w_c, out->grid.get(), images->color,
                                as.uncertainty);
        integrator->Integrate(images->depth, s.camera, T_w_c, out->grid.get(), images->color, pu);
        as.T_w_c = T_w_c;
        as.uncertainty = pu;
        ++out->reintegrated;
      }
      return true;
    };
    auto pose_map = [&] {
      std::unordered_map<std::int64_t, Pose> poses;
      for (const auto& [id, pose] : s.store->Poses()) poses[id.value()] = pose;
      return poses;
    };
    while (std::optional<RefreshRequest> request = s.refresh_requests.Pop()) {
      bool final = request->final;
      while (std::optional<RefreshRequest> more = s.refresh_requests.TryPop()) {
        final = final || more->final;
      }
      if (final && !o.refresh.at_end) break;
      // Frames first, then poses: every frame's reference keyframe is in the poses.
      const std::vector<FusedFrameInfo> frames = s.store->FusedFrames();
      const std::unordered_map<std::int64_t, Pose> snapshot = pose_map();
      if (frames.empty()) continue;
      // When a refresh runs (docs/pipeline.md): mid-run when a frame's surface would move by
      // min_shift_voxels; at the end whenever any frame's final pose differs from its pose in the
      // grid, so that the final map is the map of the final poses.
      std::vector<FusedAs> in_primary;
      {
        std::lock_guard<std::mutex> lock(s.slot_mutex);
        in_primary = s.grid_frames;
      }
      double shift_m = 0.0;
      for (const FusedFrameInfo& f : frames) {
        // Frames the mapping thread has stored but not yet noted go into its grid at the pose
        // they are re-fused with here.
        if (f.sequence >= in_primary.size() || !in_primary[f.sequence].in_grid) continue;
        shift_m = std::max(shift_m, ShiftM(in_primary[f.sequence].T_w_c,
                                           snapshot.at(f.reference.value()) * f.T_ref_c,
                                           o.integrator_options.max_depth_m));
      }
      const double shift_voxels = shift_m / o.grid.voxel_size_m;
      if (final ? !(shift_voxels > 0.0) : shift_voxels < o.refresh.min_shift_voxels) continue;
      Log().debug("run: {}refresh: a frame's surface moved {:.3g} voxels", final ? "final " : "",
                  shift_voxels);
      s.refresh_running = true;
      const auto t0 = Clock::now();
      RefreshedGrid refreshed;
      std::vector<FusedAs> fused_as;  // by store sequence, as fused into refreshed.grid
      if (o.refresh.incremental && update_base(frames, snapshot, &refreshed, &fused_as, final)) {
        s.refresh_times.Add("refresh_incremental", MsSince(t0));
        // Frames stored after the base was offered: fused as in a full rebuild.
        const std::vector<FusedFrameInfo> rest(frames.begin() + fused_as.size(), frames.end());
        fuse(rest, snapshot, &refreshed, &fused_as);
      } else {
        base.reset();
        base_frames.clear();
        refreshed.grid = std::make_unique<mapping::TsdfGrid>(o.grid);
        fuse(frames, snapshot, &refreshed, &fused_as);
      }
      s.refresh_times.Add("refresh", MsSince(t0));
      if (refreshed.incremental && o.refresh.incremental_verify && !s.failed) {
        RefreshedGrid full;
        full.grid = std::make_unique<mapping::TsdfGrid>(o.grid);
        std::vector<FusedAs> full_as;
        fuse(frames, snapshot, &full, &full_as);
        s.incremental_checks.push_back(mapping::CompareGrids(*refreshed.grid, *full.grid));
        const mapping::GridDifference& d = s.incremental_checks.back();
        Log().debug(
            "run: incremental refresh vs full rebuild: {} voxels ({} / {} only in one), max |dD| "
            "{:.3g}, mean |dD| {:.3g}, max |dW|/W {:.3g}",
            d.common_voxels, d.only_in_a, d.only_in_b, d.max_abs_tsdf, d.mean_abs_tsdf,
            d.max_rel_weight);
      }
      // refresh.incremental: the next base, a copy of the grid as it will be offered, made here
      // (once the offer is swapped in the mapping thread writes to it, and it never copies for
      // a swap); the catch-up below fuses into both.
      std::unique_ptr<mapping::TsdfGrid> next_base;
      if (o.refresh.incremental && !s.failed) {
        const auto t2 = Clock::now();
        next_base = std::make_unique<mapping::TsdfGrid>(refreshed.grid->Clone());
        s.refresh_times.Add("refresh_copy", MsSince(t2));
      }
      // Catch up with the frames stored since the snapshot (their keyframes' current poses),
      // offer the grid when it holds every stored frame, and take the offer back when the
      // mapping thread stored another frame before it could swap.
      bool swapped = false;
      while (!s.failed && !swapped) {
        const std::vector<FusedFrameInfo> newer = s.store->FusedFrames(refreshed.fused_frames);
        if (!newer.empty()) {
          const auto t1 = Clock::now();
          const std::size_t before = refreshed.fused_frames;
          fuse(newer, pose_map(), &refreshed, &fused_as, next_base.get());
          refreshed.replayed += refreshed.fused_frames - before;
          s.refresh_times.Add("replay", MsSince(t1));
          continue;
        }
        std::unique_lock<std::mutex> lock(s.slot_mutex);
        if (s.fused_in_store != refreshed.fused_frames) continue;  // stored meanwhile
        s.swapped = false;
        refreshed.frames = fused_as;
        s.slot = std::move(refreshed);
        lock.unlock();
        s.slot_cv.notify_all();
        lock.lock();
        s.slot_cv.wait(lock, [&] {
          return s.swapped || s.failed || s.fused_in_store != s.slot->fused_frames;
        });
        if (s.swapped) {
          swapped = true;
        } else if (!s.failed) {
          refreshed = std::move(*s.slot);  // stale: catch up again
          s.slot.reset();
        }
      }
      s.refresh_running = false;
      if (!swapped) break;
      if (o.refresh.incremental) {
        base = std::move(next_base);
        base_frames = std::move(fused_as);
      }
      std::shared_ptr<mapping::TsdfGrid> retired;
      {
        std::lock_guard<std::mutex> lock(s.slot_mutex);
        retired = std::move(s.retired);
      }
      retired.reset();  // the old primary is freed here, not on the mapping thread
    }
    std::lock_guard<std::mutex> lock(s.slot_mutex);
    s.refresh_done = true;
    s.slot_cv.notify_all();
  };

  // ---- checkpoint thread: writes the checkpoints the mapping thread takes, one at a time, into
  // checkpoint.dir/tmp, then commits the folder (CURRENT names it; a crash at any point leaves
  // the previous checkpoint readable).
  auto checkpoint_body = [&] {
    while (std::optional<CheckpointJob> job = s.checkpoint_jobs.Pop()) {
      const auto t0 = Clock::now();
      const std::string& dir = o.checkpoint.dir;
      EnsureDirectory(dir);
      std::string previous;
      try {
        previous = CurrentCheckpointFolder(dir);
      } catch (const InputError&) {
        // the first checkpoint
      }
      const std::string tmp = dir + "/tmp";
      std::error_code ec;
      std::filesystem::remove_all(tmp, ec);  // left by a crashed checkpoint
      EnsureDirectory(tmp);
      if (job->store) {
        KeyframeStore::WriteSnapshot(*job->store, tmp + "/store",
                                     previous.empty() ? "" : previous + "/store");
      }
      job->primary->Save(tmp + "/primary.vdb");
      WriteBytesAtomically(tmp + "/pipeline.bin", job->checkpoint.Encode());
      const std::string folder = CommitCheckpointFolder(dir, tmp);
      ++s.checkpoint_counters.checkpoints;
      s.checkpoint_times.Add("checkpoint_write", MsSince(t0));
      Log().debug("run: checkpoint {} after frame {} written ({:.0f} ms)", folder,
                  job->checkpoint.next_index - 1, MsSince(t0));
      job->written.set_value();
    }
  };

  if (s.resume) {  // counters continue from the checkpoint's (each thread keeps its own fields)
    s.loader_counters = s.tracking_counters = s.mapping_counters = s.resume->counters;
    if (s.resumed_ba) s.ba_counters = s.resumed_ba->counters;
  }
  std::vector<std::thread> threads;
  threads.emplace_back(guarded(loader));
  threads.emplace_back(guarded(tracking_body));
  threads.emplace_back(guarded(mapping_body));
  if (s.use_store) threads.emplace_back(guarded(ba_body));
  if (o.refresh.enabled) threads.emplace_back(guarded(refresh_body));
  if (o.checkpoint.every_frames > 0) threads.emplace_back(guarded(checkpoint_body));
  // If BA or refresh is off, its "done" flag is set now so the mapping thread never waits on it.
  if (!s.use_store || !o.refresh.enabled) {
    std::lock_guard<std::mutex> lock(s.slot_mutex);
    if (!s.use_store) s.ba_done = true;
    if (!o.refresh.enabled) s.refresh_done = true;
  }

  if (progress) {
    // The calling thread reports progress until the mapping thread is done (periodic, not a
    // polling loop of the pipeline: nothing waits on it).
    std::mutex m;
    std::condition_variable cv;
    std::atomic<bool> done{false};
    std::thread waiter([&] {
      threads[2].join();
      std::lock_guard<std::mutex> lock(m);
      done = true;
      cv.notify_all();
    });
    std::unique_lock<std::mutex> lock(m);
    while (!done) {
      PipelineProgress p;
      p.frames_read = s.frames_read;
      p.frames_fused = s.frames_fused;
      p.total = s.total;
      p.keyframes = s.keyframes;
      p.voxels = s.voxels;
      p.ba_runs = s.ba_runs;
      p.refreshes = s.refreshes;
      p.frames_lost = s.frames_lost;
      p.ba_running = s.ba_running;
      p.refresh_running = s.refresh_running;
      lock.unlock();
      if (s.use_store) {
        const KeyframeStore::Stats store = s.store->stats();
        p.store_memory_mb = store.memory_mb;
        p.store_spilled_mb = store.spilled_mb;
        p.store_metadata_mb = store.metadata_mb;
      }
      p.primary_mb = s.primary_mb;
      p.ba_state_mb = s.ba_state_mb;
      p.loop_detector_mb = s.loop_detector_mb;
      progress(p);
      lock.lock();
      cv.wait_for(lock, std::chrono::duration<double>(progress_period_s),
                  [&] { return done.load(); });
    }
    lock.unlock();
    waiter.join();
    for (std::size_t i = 0; i < threads.size(); ++i) {
      if (i != 2) threads[i].join();
    }
  } else {
    for (std::thread& t : threads) t.join();
  }
  if (s.error) std::rethrow_exception(s.error);

  PipelineResult r;
  r.grid = s.primary;
  PipelineCounters& c = r.counters;
  c = s.mapping_counters;
  c.frames_read = s.loader_counters.frames_read;
  c.frames_skipped = s.loader_counters.frames_skipped;
  c.frames_tracked = s.tracking_counters.frames_tracked;
  c.frames_lost = s.tracking_counters.frames_lost;
  c.ba_runs = s.ba_counters.ba_runs;
  c.ba_usable = s.ba_counters.ba_usable;
  c.ba_aborted = s.ba_counters.ba_aborted;
  c.ba_implausible = s.ba_counters.ba_implausible;
  c.ba_covariances = s.ba_counters.ba_covariances;
  c.global_ba_runs = s.ba_counters.global_ba_runs;
  c.loops_accepted = s.ba_counters.loops_accepted;
  c.loops_rejected = s.ba_counters.loops_rejected;
  c.checkpoints = s.checkpoint_counters.checkpoints;
  r.times.Merge(s.loader_times);
  r.times.Merge(s.tracking_times);
  r.times.Merge(s.mapping_times);
  r.times.Merge(s.ba_times);
  r.times.Merge(s.refresh_times);
  r.times.Merge(s.checkpoint_times);
  r.incremental_checks = std::move(s.incremental_checks);
  for (const FrameRecord& f : s.records) {
    Pose T_w_c = f.T_o_c;
    if (f.reference.valid() && s.use_store) T_w_c = s.store->T_w_c(f.reference) * f.T_ref_c;
    r.trajectory.Add(f.t_ns, T_w_c);
    r.trajectory_vo.Add(f.t_ns, f.T_o_c);
    r.trajectory_frames.push_back(f.frame);
  }
  if (s.store) r.keyframe_stats = s.store->stats();
  r.map_pose_difference =
      CompareWithTrajectory(s.grid_frames, r.trajectory, r.trajectory_frames,
                            o.integrator_options.max_depth_m, o.grid.voxel_size_m);
  r.landmarks = s.landmarks;
  r.landmarks_culled = s.landmarks_culled;
  r.observations_not_held = s.observations_not_held;
  r.interrupted = s.interrupted;
  r.resumed_at_frame = s.resume ? s.resume->next_index : 0;
  r.wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  return r;
}

}  // namespace dg::pipeline
