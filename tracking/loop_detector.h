#pragma once
// Loop-closure detection (issue 6, docs/tracking.md "Loop closure"): each new keyframe's ORB
// descriptors become a bag-of-words vector (tracking/place_recognition.h); the database gives the
// best-scoring older keyframes outside a temporal window, kept when their score is at least a
// share of the score of the keyframe's own recent neighbours (DBoW2's normalised score, ORB-SLAM's
// minimum covisible score); each candidate is verified geometrically: the query's keypoints are
// matched to the candidate's 3-D points by descriptor (ratio test), then OpenGV P3P RANSAC and
// the Ceres motion-only refinement of tracking/pose_estimation.h give the relative pose and its
// inliers. Synchronous, no threads; the caller owns the pose graph (optimization/pose_graph.h).

#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "core/ids.h"
#include "core/pose.h"
#include "tracking/keyframe_features.h"
#include "tracking/place_recognition.h"
#include "tracking/pose_estimation.h"

namespace dg::tracking {

struct LoopDetectorOptions {
  /// Keyframes with an id within this many of the query's are never candidates (they are its
  /// neighbours in time, not a revisit).
  int temporal_window_keyframes = 30;
  /// Reference score: the best BoW score of the query against its `neighbour_keyframes` previous
  /// keyframes (those already in the database, newest first).
  int neighbour_keyframes = 3;
  /// A candidate needs a BoW score >= this share of the reference score (DBoW2's normalised
  /// score threshold; ORB-SLAM uses the lowest covisible score, i.e. ratio 1 of a weaker
  /// reference).
  double min_score_ratio = 0.3;
  /// ... and at least this absolute score (guards queries whose neighbours score near 0).
  double min_score = 0.005;
  /// Candidates verified per query at most, best score first; the first that passes is the loop.
  int max_candidates = 3;
  /// Descriptor matching compares only features under the same vocabulary node at this depth
  /// (DBoW2's direct index, ORB-SLAM's SearchByBoW; 2 of a 10^4-word tree = 100 nodes); 0 =
  /// every query keypoint against every candidate point.
  int match_node_level = 2;
  /// Descriptor matching of the query's keypoints to the candidate's 3-D points: max Hamming
  /// distance (of 256 bits) and best / second-best ratio.
  int match_max_distance = 64;
  double match_ratio = 0.8;
  /// Fewer matches than this: rejected before RANSAC.
  int min_matches = 20;
  /// P3P RANSAC (inlier threshold `ransac.threshold_px`, pixels) and the refinement.
  RansacOptions ransac;
  PoseRefineOptions refine;
  /// Fewer refined inliers than this: rejected.
  int min_inliers = 30;

  void Check() const;
};

/// A verified loop: T_match_query maps points from the query keyframe's camera frame to the
/// match keyframe's (a relative-pose edge of the pose graph).
struct LoopCandidate {
  KeyframeId query;
  KeyframeId match;
  Pose T_match_query = Pose::Identity();
  int inliers = 0;
  double score = 0.0;  ///< BoW score of the match
  /// Covariance of xi in T_match_query,true = T_match_query * Exp(xi), xi = (rotation rad,
  /// translation m) in the query frame (PoseRefineResult); valid when covariance_ok (it needs
  /// `refine.compute_covariance`). Its inverse is the pose-graph edge's information.
  Matrix6d covariance = Matrix6d::Zero();
  bool covariance_ok = false;
  /// Inlier pairs (query keypoint index, match keypoint index), for landmark fusion.
  std::vector<std::pair<int, int>> matches;
};

struct LoopDetectorStats {
  long queries = 0;             ///< keyframes processed
  long candidates = 0;          ///< candidates sent to verification
  long accepted = 0;            ///< verified loops (by Process or Verify)
  long rejected = 0;            ///< candidates that failed verification (the sum of the next three)
  long rejected_matches = 0;    ///< fewer than min_matches descriptor matches
  long rejected_ransac = 0;     ///< RANSAC found no pose
  long rejected_inliers = 0;    ///< fewer than min_inliers after refinement
  long no_candidate = 0;        ///< queries without a candidate above the score thresholds
  double query_ms_total = 0.0;  ///< wall time of Process, summed
  double query_cpu_ms_total = 0.0;   ///< thread CPU time of Process, summed
  double verify_cpu_ms_total = 0.0;  ///< ... of which verification (matching, RANSAC, refinement)
};

class LoopDetector {
 public:
  /// `camera`: the keyframes' left camera; its baseline (stereo, or the RGB-D virtual one) turns
  /// a query keypoint's 3-D point into a right column for the stereo residual.
  LoopDetector(const LoopDetectorOptions& options, std::shared_ptr<const Vocabulary> vocabulary,
               const PinholeParams& camera);
  ~LoopDetector();
  LoopDetector(LoopDetector&&) noexcept;
  LoopDetector& operator=(LoopDetector&&) noexcept;

  /// Looks for a loop of keyframe `id` (ids increase from call to call) among the keyframes
  /// processed before, then adds it to the database. Returns the verified loop, if any.
  std::optional<LoopCandidate> Process(KeyframeId id, const KeyframeFeatures& features);

  /// Verifies keyframe `query` (its features) against the stored keyframe `match`; nullopt and a
  /// rejection counted when it fails. Exposed for tests and for the caller's own candidates.
  std::optional<LoopCandidate> Verify(KeyframeId query, const KeyframeFeatures& features,
                                      KeyframeId match, double score);

  /// Where Verify reads an earlier keyframe's features (e.g. a keyframe store). Once set, the
  /// detector keeps only its bag-of-words database and the verification data of the last
  /// `cache_keyframes` keyframes it fetched, not every keyframe's features: its memory on a long
  /// run is the database's (docs/benchmarks.md "11 laps"). The source may throw; the exception
  /// passes through Process / Verify. Without a source (the default) every keyframe's data is kept.
  /// Call it before the first Process (std::logic_error otherwise).
  using FeatureSource = std::function<KeyframeFeatures(KeyframeId)>;
  void SetFeatureSource(FeatureSource source, std::size_t cache_keyframes = 16);

  const LoopDetectorStats& stats() const { return stats_; }
  const PlaceDatabase& database() const;
  /// Bytes the detector holds for its keyframes, the database included (element sizes times
  /// capacities; the vocabulary not included).
  std::size_t MemoryBytes() const;
  const LoopDetectorOptions& options() const { return options_; }

 private:
  struct Impl;
  LoopDetectorOptions options_;
  PinholeParams camera_;
  LoopDetectorStats stats_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dg::tracking
