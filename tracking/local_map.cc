#include "tracking/local_map.h"

#include <algorithm>

#include "core/error.h"

namespace dg::tracking {

void LocalMapOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (max_unseen_frames < 1) fail("map.max_unseen_frames", "must be >= 1");
  if (!(min_found_ratio >= 0.0 && min_found_ratio <= 1.0))
    fail("map.min_found_ratio", "must be in [0, 1]");
  if (min_visible_for_ratio < 1) fail("map.min_visible_for_ratio", "must be >= 1");
  if (max_landmarks < 100) fail("map.max_landmarks", "must be >= 100");
}

LocalMap::LocalMap(const LocalMapOptions& options) : options_(options) { options_.Check(); }

LandmarkId LocalMap::Add(Landmark landmark) {
  landmark.id = LandmarkId(next_id_++);
  landmarks_.push_back(landmark);
  return landmarks_.back().id;
}

std::size_t LocalMap::Cull(std::int64_t frame) {
  const std::size_t before = landmarks_.size();
  auto bad = [&](const Landmark& l) {
    if (frame - l.last_seen_frame > options_.max_unseen_frames) return true;
    return l.visible >= options_.min_visible_for_ratio &&
           l.found < options_.min_found_ratio * l.visible;
  };
  landmarks_.erase(std::remove_if(landmarks_.begin(), landmarks_.end(), bad), landmarks_.end());
  if (landmarks_.size() > static_cast<std::size_t>(options_.max_landmarks)) {
    std::stable_sort(
        landmarks_.begin(), landmarks_.end(),
        [](const Landmark& a, const Landmark& b) { return a.last_seen_frame > b.last_seen_frame; });
    landmarks_.resize(static_cast<std::size_t>(options_.max_landmarks));
  }
  return before - landmarks_.size();
}

}  // namespace dg::tracking
