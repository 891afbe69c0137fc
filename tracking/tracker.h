#pragma once
// Feature-based stereo / RGB-D visual odometry (issue 5, docs/tracking.md). Tracker::Track is
// synchronous and owns no threads (DESIGN.md). Per frame: ORB features with grid bucketing, stereo
// matching along rows (or depth lookup), projection-guided search of the local map with a
// constant-velocity prior and a ratio test, P3P RANSAC (OpenGV) then a robust motion-only Ceres
// refinement with the pose covariance, keyframe choice, landmark creation and culling.

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/frame.h"
#include "core/ids.h"
#include "core/pose.h"
#include "core/timing.h"
#include "tracking/features.h"
#include "tracking/keyframe_features.h"
#include "tracking/local_map.h"
#include "tracking/pose_estimation.h"
#include "tracking/stereo_matcher.h"

namespace dg::tracking {

struct KeyframeOptions {
  /// A new keyframe when the inliers fall below this share of the last keyframe's reference:
  /// its inliers (the landmarks it tracked), plus the landmarks it created when
  /// `reference_counts_new` (then the rule fires on every frame at 1 m per frame, since most new
  /// landmarks are not found again in the next frame).
  double min_tracked_ratio = 0.7;
  bool reference_counts_new = false;
  /// ... or below this count.
  int min_tracked = 120;
  /// ... or after this many frames since the last keyframe.
  int max_frames = 10;
  /// ... or when the camera moved / turned this much since the last keyframe (0 = off).
  double max_translation_m = 0.0;
  double max_rotation_deg = 15.0;
  /// ... or when the translation since the last keyframe exceeds this share of the median depth
  /// of the frame's stereo points (parallax relative to the scene; 0 = off).
  double max_translation_depth_ratio = 0.1;
  /// ... or (stereo) when fewer than `min_tracked_close` inliers are close, i.e. nearer than
  /// `close_depth_baselines` baselines, while more than `min_new_close` close stereo points are
  /// not tracked (ORB-SLAM2's rule; 0 = off). Close points carry the translation; far ones
  /// mostly the rotation. Where most of the scene is far (a highway) the depth rule above spaces
  /// keyframes by many metres while the few close points leave the view within a frame or two,
  /// and the poses in between rest on far points alone. ORB-SLAM2 asks for 70 new close points;
  /// a plain road offers fewer than that, and the rule must fire there most of all.
  int min_tracked_close = 0;
  int min_new_close = 20;
  double close_depth_baselines = 40.0;

  void Check() const;
};

struct TrackerOptions {
  FeatureOptions features;
  StereoMatchOptions stereo;
  LocalMapOptions map;
  RansacOptions ransac;
  PoseRefineOptions refine;
  KeyframeOptions keyframe;

  /// Projection-guided search radius at pyramid level 0, pixels (scaled by the level's scale).
  double search_radius_px = 10.0;
  /// When the first search finds fewer than `min_matches` matches it is repeated with the radius
  /// times this factor, then (still too few) the descriptors are matched against the whole map.
  double wide_search_factor = 4.0;
  int min_matches = 60;
  /// Max Hamming distance of a temporal match, and best / second-best ratio.
  int match_max_distance = 90;
  double match_ratio = 0.85;
  /// Keypoints within this distance of each other (pixels at level 0, times the level's scale)
  /// are one corner found on two pyramid levels (FAST runs on each level): in the projection
  /// search the second does not count as the second-best candidate of the ratio test, and with
  /// `no_duplicate_landmarks` a keyframe makes no new landmark next to a keypoint that already
  /// has one. 0 = off (the behaviour before 2026-12-14; docs/tracking.md "Landmark tracks").
  double same_point_px = 2.0;
  bool no_duplicate_landmarks = true;
  /// After the first pose, search again at the refined pose with this radius (0 = off) and
  /// refine once more: more inliers from landmarks the prior missed.
  double second_search_radius_px = 3.0;
  /// Ratio test and max Hamming distance of that second search (the tight radius around the
  /// refined pose already separates most candidates).
  double second_search_ratio = 0.85;
  int second_search_max_distance = 90;
  /// Fewer refined inliers than this: tracking lost.
  int min_inliers = 20;
  /// Measurement sigma at pyramid level 0, pixels (times the level's scale above).
  double sigma_px = 1.0;
  /// New landmarks only up to this depth, in stereo baselines. ORB-SLAM2 keeps 40 B; far points
  /// constrain the rotation, and on KITTI 06 200 B (107 m) halves the rotation RPE of 40 B.
  double max_landmark_depth_baselines = 200.0;
  /// On keyframes, average the stereo measurement of a matched landmark into its position
  /// (weighted by 1 / sigma_z^2, sigma_z = z^2 sigma_d / (f B)).
  bool update_landmarks = true;
  /// New landmarks from every frame's untracked stereo points, not only at keyframes: the next
  /// frames track against fresh, close points however far apart the keyframes are (a keyframe
  /// is then what the map and the BA need, not what the tracker needs). Landmarks created between
  /// keyframes are reported in TrackingResult::new_landmarks of their frame.
  bool landmarks_every_frame = false;
  /// RGB-D: depth range used, metres, and the virtual baseline of the u_r residual.
  double rgbd_min_depth_m = 0.1;
  double rgbd_max_depth_m = 8.0;
  double rgbd_virtual_baseline_m = 0.08;

  void Check() const;
};

enum class TrackingStatus {
  kInitialized,  ///< first frame, or the map was re-initialised after a loss (pose = prior)
  kOk,           ///< tracked against the local map
  kLost,         ///< too few inliers: pose is the motion prior; the map restarts at this frame
};
const char* TrackingStatusName(TrackingStatus status);

/// A landmark measured in a frame: the left pixel and the right column (NaN if none).
struct Observation {
  LandmarkId landmark;
  double u = 0.0, v = 0.0;
  double u_right = NAN;
  int octave = 0;
};

struct NewLandmark {
  LandmarkId id;
  Eigen::Vector3d p_w = Eigen::Vector3d::Zero();
};

struct TrackingResult {
  FrameId frame;
  TimeNs t_ns = 0;
  Pose T_w_c = Pose::Identity();
  TrackingStatus status = TrackingStatus::kLost;
  bool is_keyframe = false;
  KeyframeId keyframe;                     ///< valid when is_keyframe
  std::vector<Observation> observations;   ///< inlier observations of existing landmarks
  std::vector<NewLandmark> new_landmarks;  ///< created at this keyframe (observed here too)
  /// Covariance of xi, T_w_c_true = T_w_c * Exp(xi), xi = (rotation rad, translation m) in the
  /// camera frame; valid when covariance_ok.
  Matrix6d covariance = Matrix6d::Zero();
  bool covariance_ok = false;
  int features = 0;        ///< left keypoints
  int stereo_matches = 0;  ///< keypoints with a 3-D point
  int matches = 0;         ///< temporal matches before the pose
  int inliers = 0;         ///< after refinement
  bool ransac_ok = false;
  KeyframeFeatures keyframe_features;  ///< on keyframes only
};

class Tracker {
 public:
  /// `camera` is the left / depth camera; `rig` is required for stereo frames.
  Tracker(const TrackerOptions& options, const Camera& camera, const std::optional<StereoRig>& rig);
  ~Tracker();
  Tracker(Tracker&&) noexcept;
  Tracker& operator=(Tracker&&) noexcept;

  /// Tracks one frame (stereo pair, or grey + depth). Throws InputError when the frame has
  /// neither, or stereo without a rig.
  TrackingResult Track(const Frame& frame);

  /// Moves landmarks of the local map to new positions in the tracker's (odometry) frame, e.g. a
  /// bundle adjustment's solution expressed in that frame (app/pipeline.cc): the next frames
  /// are tracked against the refined map. Ids no longer in the map are ignored; non-finite
  /// positions are skipped. Returns how many landmarks moved.
  std::size_t CorrectLandmarks(const std::vector<NewLandmark>& positions);

  /// Stage times: features, stereo, match, pose, total (ms per frame).
  const StageTimes& times() const { return times_; }
  const LocalMap& map() const;
  std::size_t keyframes() const { return keyframes_; }
  std::int64_t landmarks_created() const;
  const TrackerOptions& options() const { return options_; }

  /// The state that the next Track() depends on (local map, last pose, velocity, keyframe
  /// bookkeeping), as bytes for a checkpoint (`dualgrid run --resume`, docs/pipeline.md). A
  /// tracker of the same options and camera that loads them tracks the next frame exactly as
  /// this one would. LoadState throws InputError(`source`) for bytes that are not such a state.
  std::string SaveState() const;
  void LoadState(const std::string& bytes, const std::string& source);

 private:
  struct State;
  TrackerOptions options_;
  Camera camera_;
  std::optional<StereoRig> rig_;
  StageTimes times_;
  std::size_t keyframes_ = 0;
  std::unique_ptr<State> state_;
};

}  // namespace dg::tracking
