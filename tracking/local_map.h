#pragma once
// The tracker's local map (issue 5): landmarks with a world position, the ORB descriptor of their
// latest observation and visibility counters. Owned and written by one Tracker only.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

#include "core/ids.h"

namespace dg::tracking {

struct Landmark {
  LandmarkId id;
  Eigen::Vector3d p_w = Eigen::Vector3d::Zero();  ///< world position, metres
  std::array<std::uint8_t, 32> descriptor{};      ///< ORB descriptor of the latest match
  int octave = 0;                                 ///< pyramid level of the latest match
  std::int64_t created_frame = 0;
  std::int64_t last_seen_frame = 0;  ///< last frame where it was an inlier
  int visible = 0;                   ///< frames where it projected inside the image
  int found = 0;                     ///< frames where it was matched as an inlier
  /// Sum of weights of the stereo measurements averaged into p_w (ALGORITHMS.md §1 sigma_z).
  double weight = 0.0;
};

struct LocalMapOptions {
  /// A landmark not matched for this many frames is removed.
  int max_unseen_frames = 10;
  /// After `min_visible_for_ratio` visible frames, landmarks found in less than this share of
  /// them are removed (ORB-SLAM's found / visible ratio).
  double min_found_ratio = 0.25;
  int min_visible_for_ratio = 4;
  /// Upper bound on the number of landmarks (the oldest unseen go first).
  int max_landmarks = 8000;

  void Check() const;
};

class LocalMap {
 public:
  explicit LocalMap(const LocalMapOptions& options);

  /// Adds a landmark; assigns and returns its id.
  LandmarkId Add(Landmark landmark);
  /// Removes landmarks by the rules of LocalMapOptions at frame `frame`; returns how many.
  std::size_t Cull(std::int64_t frame);
  void Clear() { landmarks_.clear(); }

  std::vector<Landmark>& landmarks() { return landmarks_; }
  const std::vector<Landmark>& landmarks() const { return landmarks_; }
  std::size_t size() const { return landmarks_.size(); }
  /// Landmarks created since construction (ids are never reused).
  std::int64_t created() const { return next_id_; }
  /// Replaces the content (a checkpoint's): the landmarks and the next id to assign.
  void Restore(std::vector<Landmark> landmarks, std::int64_t next_id) {
    landmarks_ = std::move(landmarks);
    next_id_ = next_id;
  }

 private:
  LocalMapOptions options_;
  std::vector<Landmark> landmarks_;
  std::int64_t next_id_ = 0;
};

}  // namespace dg::tracking
