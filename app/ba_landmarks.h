#pragma once
// The BA thread's landmarks (app/pipeline.cc, docs/pipeline.md "Bundle adjustment"): every
// landmark's position in the map frame, the observations of the keyframes read so far, and which
// keyframes observe each landmark; the problem of one solve, and the single-view culling of
// ba.cull_single_view_landmarks that keeps this state and the global BA from growing with every
// landmark ever made. Owned by one thread; not thread-safe.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

#include "core/ids.h"
#include "core/pose.h"
#include "optimization/bundle_adjustment.h"

namespace dg::pipeline {

/// The free ranges [begin, end) of a global BA over `keyframes` keyframes bounded to
/// `max_keyframes` free ones per solve (ba.global_max_keyframes): one range when it fits (or
/// max_keyframes is 0), else overlapping chunks of max_keyframes, stride max_keyframes / 2, oldest
/// first, the last one ending at the newest.
std::vector<std::pair<std::size_t, std::size_t>> GlobalBaChunks(std::size_t keyframes,
                                                                std::size_t max_keyframes);

class BaLandmarks {
 public:
  /// Adds a landmark or moves it (map frame, metres).
  void Set(LandmarkId id, const Eigen::Vector3d& p_w) { positions_[id.value()] = p_w; }
  bool Contains(LandmarkId id) const { return positions_.count(id.value()) > 0; }
  std::size_t size() const { return positions_.size(); }

  /// Whether AddKeyframe(id) was called.
  bool HasKeyframe(KeyframeId id) const { return observations_.count(id.value()) > 0; }
  /// A keyframe's observations, once per keyframe (a second call throws std::logic_error); those
  /// of landmarks not held (culled, or never sent) are dropped.
  void AddKeyframe(KeyframeId id, std::vector<optimization::BaObservation> observations);
  /// One more observation of a held landmark by a keyframe added before (a loop closure's);
  /// false, and nothing changes, when the landmark is not held or the keyframe is unknown.
  bool AddObservation(const optimization::BaObservation& observation);

  /// Drops the landmarks that only `keyframe` observes, with its observations of them (one
  /// keyframe's observation of a landmark is fitted exactly by the landmark and constrains no
  /// pose: dropping it changes no solve). Returns how many landmarks went.
  std::size_t CullSingleView(KeyframeId keyframe);

  /// The problem over `poses` (oldest first, every one added): poses[first_free, end_free) (to
  /// the end when end_free is 0) and the landmarks they observe that at least two keyframes
  /// observe (one observation is fitted exactly by its landmark and constrains no pose: leaving
  /// those out changes no solve, test CullingSingleViewLandmarksChangesNoSolve), plus every other
  /// keyframe observing one of those, in pose order; poses[0] is marked fixed (the gauge). With
  /// end_free (a chunk of the bounded global BA, GlobalBaChunks) the keyframes before the chunk are
  /// marked fixed and those after it are left out: a sweep from the oldest has not solved them yet,
  /// and holding them at their unsolved poses pulled a chunked solve 0.13 m off the one-shot solve
  /// of the same problem (test BaLandmarks.ChunkedGlobalBaMatchesOneGlobalSolve: 2 mm without
  /// them). Without end_free the adjuster's window holds the older keyframes.
  /// With `later_fixed` (a later pass of the sweep, when every keyframe has been solved once)
  /// the keyframes after the chunk that observe its landmarks are in the problem too, fixed: a
  /// loop between the chunk and a later part of the run then constrains the chunk (test
  /// BaLandmarks.SecondChunkPassTakesTheLoopsBetweenChunks).
  optimization::BaProblem Problem(const std::vector<std::pair<KeyframeId, Pose>>& poses,
                                  std::size_t first_free, const optimization::PinholeParams& camera,
                                  std::size_t end_free = 0, bool later_fixed = false) const;
  /// Takes a solved problem's landmark positions.
  void Update(const optimization::BaProblem& solved);
  /// Moves the landmarks only `keyframe` observes by `correction` (T_new T_old^-1 of the
  /// keyframe): they are not in any problem (Problem), and this is where a solve that moved the
  /// keyframe would have put them — the same point in the keyframe's camera frame.
  void MoveSingleView(KeyframeId keyframe, const Pose& correction);
  /// Moves each landmark with `correction` (T_new T_old^-1, by keyframe id) of the first keyframe
  /// that observed it; landmarks without an observer or a correction stay.
  void MoveWithFirstObserver(const std::unordered_map<std::int64_t, Pose>& correction);

  /// Observations AddKeyframe dropped (their landmark was not held).
  std::size_t dropped_observations() const { return dropped_observations_; }

  /// Every landmark, for a checkpoint.
  std::vector<std::pair<LandmarkId, Eigen::Vector3d>> All() const;
  /// Estimate of the memory held: map nodes and buckets, vectors.
  std::size_t MemoryBytes() const;

  /// What the BA has to work with (docs/benchmarks.md "BA and drift"): keyframes per landmark
  /// over the held landmarks plus `culled` single-view ones, and the held observations.
  struct TrackStats {
    std::size_t landmarks = 0;
    double mean_keyframes = 0.0;
    std::size_t p50 = 0, p90 = 0, max = 0;
    double share_in_three_or_more = 0.0;
    std::size_t observations = 0;
    double stereo_share = 0.0;
  };
  TrackStats Tracks(std::size_t culled) const;

 private:
  std::unordered_map<std::int64_t, Eigen::Vector3d> positions_;
  std::unordered_map<std::int64_t, std::vector<optimization::BaObservation>> observations_;
  std::unordered_map<std::int64_t, std::vector<std::int64_t>> observers_;  // landmark -> kfs
  std::size_t dropped_observations_ = 0;
};

}  // namespace dg::pipeline
