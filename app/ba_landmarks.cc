#include "app/ba_landmarks.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <unordered_set>

namespace dg::pipeline {

void BaLandmarks::AddKeyframe(KeyframeId id,
                              std::vector<optimization::BaObservation> observations) {
  if (HasKeyframe(id)) {
    throw std::logic_error("BaLandmarks::AddKeyframe: keyframe " + std::to_string(id.value()) +
                           " added twice");
  }
  const auto held =
      std::remove_if(observations.begin(), observations.end(),
                     [&](const optimization::BaObservation& ob) { return !Contains(ob.landmark); });
  dropped_observations_ += static_cast<std::size_t>(observations.end() - held);
  observations.erase(held, observations.end());
  observations.shrink_to_fit();
  for (const auto& ob : observations) observers_[ob.landmark.value()].push_back(id.value());
  observations_[id.value()] = std::move(observations);
}

bool BaLandmarks::AddObservation(const optimization::BaObservation& observation) {
  const auto it = observations_.find(observation.keyframe.value());
  if (it == observations_.end() || !Contains(observation.landmark)) return false;
  it->second.push_back(observation);
  observers_[observation.landmark.value()].push_back(observation.keyframe.value());
  return true;
}

std::size_t BaLandmarks::CullSingleView(KeyframeId keyframe) {
  const auto it = observations_.find(keyframe.value());
  if (it == observations_.end()) return 0;
  std::vector<optimization::BaObservation>& obs = it->second;
  std::size_t culled = 0;
  const auto kept =
      std::remove_if(obs.begin(), obs.end(), [&](const optimization::BaObservation& ob) {
        const auto oit = observers_.find(ob.landmark.value());
        if (oit == observers_.end() || oit->second.size() != 1) return false;
        observers_.erase(oit);
        positions_.erase(ob.landmark.value());
        ++culled;
        return true;
      });
  obs.erase(kept, obs.end());
  obs.shrink_to_fit();
  return culled;
}

std::vector<std::pair<std::size_t, std::size_t>> GlobalBaChunks(std::size_t keyframes,
                                                                std::size_t max_keyframes) {
  if (max_keyframes == 0 || keyframes <= max_keyframes) return {{0, keyframes}};
  const std::size_t stride = std::max<std::size_t>(1, max_keyframes / 2);
  std::vector<std::pair<std::size_t, std::size_t>> chunks;
  for (std::size_t begin = 0;; begin += stride) {
    const std::size_t end = std::min(begin + max_keyframes, keyframes);
    chunks.emplace_back(begin, end);
    if (end == keyframes) break;
  }
  return chunks;
}

optimization::BaProblem BaLandmarks::Problem(const std::vector<std::pair<KeyframeId, Pose>>& poses,
                                             std::size_t first_free,
                                             const optimization::PinholeParams& camera,
                                             std::size_t end_free, bool later_fixed) const {
  optimization::BaProblem problem;
  problem.camera = camera;
  const bool bounded = end_free > 0;
  const std::size_t end = bounded ? std::min(end_free, poses.size()) : poses.size();
  std::unordered_set<std::int64_t> used_landmarks, used_keyframes;
  for (std::size_t k = first_free; k < end; ++k) {
    used_keyframes.insert(poses[k].first.value());
    for (const auto& ob : observations_.at(poses[k].first.value())) {
      // A landmark one keyframe sees is fitted exactly by its position and constrains no pose:
      // left out (MoveSingleView keeps it with its keyframe).
      if (observers_.at(ob.landmark.value()).size() < 2) continue;
      if (used_landmarks.insert(ob.landmark.value()).second) {
        problem.landmarks.push_back({ob.landmark, positions_.at(ob.landmark.value()), false});
      }
    }
  }
  for (std::int64_t l : used_landmarks) {
    for (std::int64_t k : observers_.at(l)) used_keyframes.insert(k);
  }
  // A chunk of the first pass leaves out the keyframes after it: a sweep from the oldest has not
  // solved them yet. A later pass holds them fixed.
  const std::size_t last = bounded && later_fixed ? poses.size() : end;
  for (std::size_t k = 0; k < last; ++k) {
    const std::int64_t id = poses[k].first.value();
    if (!used_keyframes.count(id)) continue;
    const bool fixed = k == 0 || (bounded && (k < first_free || k >= end));
    problem.keyframes.push_back({poses[k].first, poses[k].second, fixed});
    for (const auto& ob : observations_.at(id)) {
      if (used_landmarks.count(ob.landmark.value())) problem.observations.push_back(ob);
    }
  }
  return problem;
}

void BaLandmarks::Update(const optimization::BaProblem& solved) {
  for (const auto& l : solved.landmarks) positions_[l.id.value()] = l.p_w;
}

void BaLandmarks::MoveSingleView(KeyframeId keyframe, const Pose& correction) {
  const auto it = observations_.find(keyframe.value());
  if (it == observations_.end()) return;
  for (const auto& ob : it->second) {
    if (observers_.at(ob.landmark.value()).size() != 1) continue;
    Eigen::Vector3d& p = positions_.at(ob.landmark.value());
    p = correction * p;
  }
}

void BaLandmarks::MoveWithFirstObserver(const std::unordered_map<std::int64_t, Pose>& correction) {
  for (auto& [id, p] : positions_) {
    const auto it = observers_.find(id);
    if (it == observers_.end() || it->second.empty()) continue;
    const auto cit = correction.find(it->second.front());
    if (cit != correction.end()) p = cit->second * p;
  }
}

std::vector<std::pair<LandmarkId, Eigen::Vector3d>> BaLandmarks::All() const {
  std::vector<std::pair<LandmarkId, Eigen::Vector3d>> all;
  all.reserve(positions_.size());
  for (const auto& [id, p] : positions_) all.emplace_back(LandmarkId(id), p);
  return all;
}

std::size_t BaLandmarks::MemoryBytes() const {
  std::size_t bytes =
      (positions_.size() + observers_.size() + observations_.size()) *
          (sizeof(void*) + sizeof(std::int64_t)) +
      positions_.size() * sizeof(Eigen::Vector3d) +
      (positions_.bucket_count() + observers_.bucket_count() + observations_.bucket_count()) *
          sizeof(void*);
  for (const auto& [id, kfs] : observers_)
    bytes += sizeof(kfs) + kfs.capacity() * sizeof(std::int64_t);
  for (const auto& [id, obs] : observations_)
    bytes += sizeof(obs) + obs.capacity() * sizeof(optimization::BaObservation);
  return bytes;
}

BaLandmarks::TrackStats BaLandmarks::Tracks(std::size_t culled) const {
  TrackStats t;
  std::vector<std::size_t> lengths(culled, 1);
  lengths.reserve(observers_.size() + culled);
  for (const auto& [id, kfs] : observers_) lengths.push_back(kfs.size());
  if (lengths.empty()) return t;
  std::sort(lengths.begin(), lengths.end());
  double sum = 0.0;
  std::size_t three = 0;
  for (std::size_t n : lengths) {
    sum += static_cast<double>(n);
    if (n >= 3) ++three;
  }
  const auto count = static_cast<double>(lengths.size());
  t.landmarks = lengths.size();
  t.mean_keyframes = sum / count;
  t.p50 = lengths[lengths.size() / 2];
  t.p90 = lengths[lengths.size() * 9 / 10];
  t.max = lengths.back();
  t.share_in_three_or_more = static_cast<double>(three) / count;
  std::size_t stereo = 0;
  for (const auto& [id, obs] : observations_) {
    for (const auto& ob : obs) {
      ++t.observations;
      if (std::isfinite(ob.u_right)) ++stereo;
    }
  }
  if (t.observations > 0)
    t.stereo_share = static_cast<double>(stereo) / static_cast<double>(t.observations);
  return t;
}

}  // namespace dg::pipeline
