#pragma once
// The state of a `dualgrid run` in a checkpoint (app/pipeline.h CheckpointOptions,
// docs/pipeline.md "Checkpoints and --resume"). A checkpoint folder ckpt_<n> holds:
//   pipeline.bin  this struct (checksummed, core/binary_io.h)
//   primary.vdb   the primary grid (mapping/tsdf_grid.h Save)
//   store/        the keyframe store (KeyframeStore::Save; VO with BA only)
// The pipeline's threads fill it at one frame boundary: the tracking thread its state after the
// checkpoint's last frame, the BA thread its landmarks when it reaches the checkpoint's request,
// the mapping thread the rest, and writes it.

#include <cstddef>
#include <string>
#include <vector>

#include "app/pipeline.h"
#include "core/ids.h"
#include "core/pose.h"
#include "core/time.h"

namespace dg::pipeline {

/// Per-frame bookkeeping of the trajectory (mapping thread).
struct FrameRecord {
  FrameId frame;
  TimeNs t_ns = 0;
  KeyframeId reference;
  Pose T_ref_c = Pose::Identity();  ///< relative to the reference keyframe (odometry)
  Pose T_o_c = Pose::Identity();
};

struct PipelineCheckpoint {
  std::string fingerprint;     ///< CheckpointOptions::fingerprint of the run that wrote it
  std::size_t next_index = 0;  ///< the first frame index not yet read
  PipelineCounters counters;   ///< every thread's counters up to next_index
  std::vector<FrameRecord> records;
  KeyframeId reference;                   ///< the newest keyframe (invalid: none yet)
  Pose T_o_reference = Pose::Identity();  ///< its odometry pose
  std::size_t frames_in_grid = 0, keyframes_in_grid = 0;  ///< in primary.vdb
  std::string tracking_state;  ///< the tracking thread's (EncodeTrackingState)
  std::string ba_state;        ///< the BA thread's ("" without BA)

  std::string Encode() const;
  /// Throws InputError(file) for bytes that are not a checkpoint.
  static PipelineCheckpoint Decode(const std::string& bytes, const std::string& file);
};

/// The tracking thread's state: the tracker's (Tracker::SaveState, "" in supplied mode) and the
/// supplied-pose keyframe choice.
struct TrackingThreadState {
  std::string tracker;
  std::int64_t next_keyframe = 0;
  bool has_last_keyframe = false;
  Pose last_keyframe_pose = Pose::Identity();
  std::size_t last_keyframe_index = 0;

  std::string Encode() const;
  static TrackingThreadState Decode(const std::string& bytes, const std::string& file);
};

/// The BA thread's state: landmark positions (map frame), the keyframes since the last global BA
/// and its counters.
struct BaThreadState {
  std::vector<std::pair<LandmarkId, Eigen::Vector3d>> landmarks;
  std::size_t since_global = 0;
  PipelineCounters counters;  ///< ba_* , global_ba_runs, loops_*

  std::string Encode() const;
  static BaThreadState Decode(const std::string& bytes, const std::string& file);
};

/// Throws InputError(ErrorContext{dir, 0, key}) naming the first "key=value" line of `current`
/// whose value differs from `stored` (or that one of them lacks).
void CheckFingerprint(const std::string& stored, const std::string& current,
                      const std::string& dir);

}  // namespace dg::pipeline
