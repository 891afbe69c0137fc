#include "tracking/tracker.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <unordered_map>

#include "core/binary_io.h"
#include "core/error.h"

namespace dg::tracking {

void KeyframeOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (!(min_tracked_ratio >= 0.0 && min_tracked_ratio <= 1.0))
    fail("keyframe.min_tracked_ratio", "must be in [0, 1]");
  if (min_tracked < 0) fail("keyframe.min_tracked", "must be >= 0");
  if (max_frames < 1) fail("keyframe.max_frames", "must be >= 1");
  if (!(max_translation_m >= 0.0)) fail("keyframe.max_translation_m", "must be >= 0");
  if (!(max_rotation_deg >= 0.0)) fail("keyframe.max_rotation_deg", "must be >= 0");
  if (!(max_translation_depth_ratio >= 0.0))
    fail("keyframe.max_translation_depth_ratio", "must be >= 0");
  if (min_tracked_close < 0) fail("keyframe.min_tracked_close", "must be >= 0");
  if (min_new_close < 0) fail("keyframe.min_new_close", "must be >= 0");
  if (!(close_depth_baselines > 0.0)) fail("keyframe.close_depth_baselines", "must be > 0");
}

void TrackerOptions::Check() const {
  features.Check();
  stereo.Check();
  map.Check();
  ransac.Check();
  refine.Check();
  keyframe.Check();
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (!(search_radius_px > 0.0)) fail("search_radius_px", "must be > 0");
  if (!(wide_search_factor >= 1.0)) fail("wide_search_factor", "must be >= 1");
  if (min_matches < 0) fail("min_matches", "must be >= 0");
  if (match_max_distance < 0 || match_max_distance > 256)
    fail("match_max_distance", "must be 0..256");
  if (!(match_ratio > 0.0 && match_ratio <= 1.0)) fail("match_ratio", "must be in (0, 1]");
  if (!(second_search_radius_px >= 0.0)) fail("second_search_radius_px", "must be >= 0");
  if (!(same_point_px >= 0.0)) fail("same_point_px", "must be >= 0");
  if (!(second_search_ratio > 0.0 && second_search_ratio <= 1.0))
    fail("second_search_ratio", "must be in (0, 1]");
  if (second_search_max_distance < 0 || second_search_max_distance > 256)
    fail("second_search_max_distance", "must be 0..256");
  if (min_inliers < 6) fail("min_inliers", "must be >= 6");
  if (!(sigma_px > 0.0)) fail("sigma_px", "must be > 0");
  if (!(max_landmark_depth_baselines > 0.0)) fail("max_landmark_depth_baselines", "must be > 0");
  if (!(rgbd_min_depth_m > 0.0)) fail("rgbd_min_depth_m", "must be > 0");
  if (!(rgbd_max_depth_m > rgbd_min_depth_m))
    fail("rgbd_max_depth_m", "must be > rgbd_min_depth_m");
  if (!(rgbd_virtual_baseline_m > 0.0)) fail("rgbd_virtual_baseline_m", "must be > 0");
}

const char* TrackingStatusName(TrackingStatus status) {
  switch (status) {
    case TrackingStatus::kInitialized:
      return "initialized";
    case TrackingStatus::kOk:
      return "ok";
    case TrackingStatus::kLost:
      return "lost";
  }
  return "?";
}

namespace {

constexpr int kCellPx = 16;

// Keypoints binned in square cells for radius queries.
class KeypointGrid {
 public:
  KeypointGrid(const std::vector<cv::KeyPoint>& kps, int width, int height)
      : cols_((width + kCellPx - 1) / kCellPx),
        rows_((height + kCellPx - 1) / kCellPx),
        cells_(static_cast<std::size_t>(cols_ * rows_)) {
    for (std::size_t i = 0; i < kps.size(); ++i) {
      const int cx = std::clamp(static_cast<int>(kps[i].pt.x) / kCellPx, 0, cols_ - 1);
      const int cy = std::clamp(static_cast<int>(kps[i].pt.y) / kCellPx, 0, rows_ - 1);
      cells_[static_cast<std::size_t>(cy * cols_ + cx)].push_back(static_cast<int>(i));
    }
  }
  template <typename F>
  void ForEachNear(double u, double v, double r, F&& f) const {
    const int x0 = std::max(0, static_cast<int>(std::floor((u - r) / kCellPx)));
    const int x1 = std::min(cols_ - 1, static_cast<int>(std::floor((u + r) / kCellPx)));
    const int y0 = std::max(0, static_cast<int>(std::floor((v - r) / kCellPx)));
    const int y1 = std::min(rows_ - 1, static_cast<int>(std::floor((v + r) / kCellPx)));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x)
        for (int k : cells_[static_cast<std::size_t>(y * cols_ + x)]) f(k);
  }

 private:
  int cols_, rows_;
  std::vector<std::vector<int>> cells_;
};

double KeypointScale(const cv::KeyPoint& k) { return k.size / 31.0; }

}  // namespace

struct Tracker::State {
  explicit State(const TrackerOptions& o) : extractor(o.features), map(o.map) {}
  FeatureExtractor extractor;
  LocalMap map;
  bool initialized = false;
  bool ever_initialized = false;
  Pose T_w_c_last = Pose::Identity();
  Pose velocity = Pose::Identity();  // T_last_current of the last step (constant-velocity prior)
  Pose T_w_kf = Pose::Identity();
  int kf_reference = 0;
  std::int64_t last_kf_frame = 0;
  std::int64_t frame_index = 0;
  std::int64_t next_keyframe = 0;
};

Tracker::Tracker(const TrackerOptions& options, const Camera& camera,
                 const std::optional<StereoRig>& rig)
    : options_(options), camera_(camera), rig_(rig) {
  options_.Check();
  camera_.Check("tracker camera");
  if (rig_) rig_->Check("tracker stereo rig");
  state_ = std::make_unique<State>(options_);
}

Tracker::~Tracker() = default;
Tracker::Tracker(Tracker&&) noexcept = default;
Tracker& Tracker::operator=(Tracker&&) noexcept = default;

const LocalMap& Tracker::map() const { return state_->map; }
std::int64_t Tracker::landmarks_created() const { return state_->map.created(); }

std::size_t Tracker::CorrectLandmarks(const std::vector<NewLandmark>& positions) {
  if (positions.empty()) return 0;
  std::vector<Landmark>& lms = state_->map.landmarks();
  std::unordered_map<std::int64_t, std::size_t> index;
  index.reserve(lms.size());
  for (std::size_t i = 0; i < lms.size(); ++i) index.emplace(lms[i].id.value(), i);
  std::size_t moved = 0;
  for (const NewLandmark& p : positions) {
    const auto it = index.find(p.id.value());
    if (it == index.end() || !p.p_w.allFinite()) continue;
    lms[it->second].p_w = p.p_w;
    ++moved;
  }
  return moved;
}

TrackingResult Tracker::Track(const Frame& frame) {
  ScopedTimer total_timer(&times_, "total");
  // match / pose may run more than once per frame: sum them into one sample per frame.
  StageTimes frame_times;
  struct Flush {
    StageTimes* from;
    StageTimes* to;
    ~Flush() {
      for (const char* stage : {"match", "pose"}) to->Add(stage, from->Summary(stage).total_ms);
    }
  } flush{&frame_times, &times_};
  State& s = *state_;
  const std::int64_t fi = s.frame_index++;
  TrackingResult result;
  result.frame = frame.id;
  result.t_ns = frame.t_ns;

  const bool stereo = frame.IsStereo();
  if (frame.gray.empty() || (!stereo && !frame.HasDepth())) {
    throw InputError(frame.source, "tracking needs a stereo pair or a grey image with depth");
  }
  if (stereo && !rig_) throw InputError(frame.source, "stereo frame but the tracker has no rig");

  Features left, right;
  {
    ScopedTimer t(&times_, "features");
    left = s.extractor.Extract(frame.gray);
    if (stereo) right = s.extractor.Extract(frame.gray_right);
  }
  StereoPoints sp;
  PinholeParams cam{camera_.fx, camera_.fy, camera_.cx, camera_.cy,
                    stereo ? rig_->baseline_m : options_.rgbd_virtual_baseline_m};
  double max_landmark_depth_m = 0.0;
  {
    ScopedTimer t(&times_, "stereo");
    if (stereo) {
      sp = MatchStereo(left, right, frame.gray, frame.gray_right, *rig_, options_.stereo);
      max_landmark_depth_m = options_.max_landmark_depth_baselines * rig_->baseline_m;
    } else {
      sp = PointsFromDepth(left, frame.depth, camera_, options_.rgbd_virtual_baseline_m,
                           options_.rgbd_min_depth_m, options_.rgbd_max_depth_m);
      max_landmark_depth_m = options_.rgbd_max_depth_m;
    }
  }
  result.features = static_cast<int>(left.size());
  result.stereo_matches = static_cast<int>(sp.matched);

  const double level_scale = options_.features.pyramid_scale;
  auto measurement_weight = [&](double z, double scale) {
    // sigma_z = z^2 sigma_d / (f B) (docs/synthetic.md stereo law), sigma_d = sigma_px * scale.
    const double sigma_z = z * z * options_.sigma_px * scale / (cam.fx * cam.baseline_m);
    return 1.0 / (sigma_z * sigma_z);
  };
  const KeypointGrid grid(left.keypoints, camera_.width, camera_.height);
  // Landmark associated with each left keypoint (for the keyframe's KeyframeFeatures).
  std::vector<LandmarkId> kp_landmark(left.size());
  // Creates landmarks from keypoints with a 3-D point that are not in `taken`, except next to a
  // keypoint that has one (the same corner on another pyramid level: a duplicate landmark).
  auto create_landmarks = [&](const Pose& T_w_c, const std::vector<int>& taken) {
    int created = 0;
    std::vector<char> occupied(left.size(), 0);
    for (std::size_t k = 0; k < left.size(); ++k) occupied[k] = taken[k] >= 0;
    for (std::size_t k = 0; k < left.size(); ++k) {
      if (!std::isfinite(sp.u_right[k]) || taken[k] >= 0) continue;
      const Eigen::Vector3d& p_c = sp.p_c[k];
      if (p_c.z() > max_landmark_depth_m) continue;
      if (options_.same_point_px > 0.0 && options_.no_duplicate_landmarks) {
        const cv::Point2f pt = left.keypoints[k].pt;
        const double r = options_.same_point_px * KeypointScale(left.keypoints[k]);
        bool duplicate = false;
        grid.ForEachNear(pt.x, pt.y, r, [&](int j) {
          const cv::Point2f q = left.keypoints[static_cast<std::size_t>(j)].pt;
          if (occupied[static_cast<std::size_t>(j)] &&
              (q.x - pt.x) * (q.x - pt.x) + (q.y - pt.y) * (q.y - pt.y) <= r * r)
            duplicate = true;
        });
        if (duplicate) continue;
      }
      occupied[k] = 1;
      Landmark l;
      l.p_w = T_w_c * p_c;
      std::memcpy(l.descriptor.data(), left.descriptors.ptr<unsigned char>(static_cast<int>(k)),
                  32);
      l.octave = left.keypoints[k].octave;
      l.created_frame = fi;
      l.last_seen_frame = fi;
      l.visible = 1;
      l.found = 1;
      l.weight = measurement_weight(p_c.z(), KeypointScale(left.keypoints[k]));
      const LandmarkId id = s.map.Add(l);
      kp_landmark[k] = id;
      result.new_landmarks.push_back({id, l.p_w});
      result.observations.push_back({id, left.keypoints[k].pt.x, left.keypoints[k].pt.y,
                                     sp.u_right[k], left.keypoints[k].octave});
      ++created;
    }
    return created;
  };
  auto make_keyframe = [&](const Pose& T_w_c, int reference) {
    result.is_keyframe = true;
    result.keyframe = KeyframeId(s.next_keyframe++);
    ++keyframes_;
    s.T_w_kf = T_w_c;
    s.kf_reference = reference;
    s.last_kf_frame = fi;
    KeyframeFeatures& kf = result.keyframe_features;
    kf.keypoints = left.keypoints;
    kf.descriptors = left.descriptors;
    kf.points_c = sp.p_c;
    kf.landmarks = kp_landmark;
  };
  auto restart_map = [&](const Pose& T_w_c) {
    s.map.Clear();
    const std::vector<int> none(left.size(), -1);
    const int created = create_landmarks(T_w_c, none);
    make_keyframe(T_w_c, created);
    return created;
  };

  if (!s.initialized) {
    // The first frame defines the world; after a loss the map restarts at the motion prior.
    const Pose T_w_c = s.ever_initialized ? s.T_w_c_last * s.velocity : Pose::Identity();
    const int created = restart_map(T_w_c);
    s.initialized = created >= options_.min_inliers;
    if (!s.initialized) {
      s.map.Clear();
      result.new_landmarks.clear();
      result.observations.clear();
      result.keyframe_features.landmarks.assign(left.size(), LandmarkId());
    }
    s.ever_initialized = s.ever_initialized || s.initialized;
    result.status = s.initialized ? TrackingStatus::kInitialized : TrackingStatus::kLost;
    result.T_w_c = T_w_c;
    s.T_w_c_last = result.T_w_c;
    return result;
  }

  const Pose T_w_c_prior = s.T_w_c_last * s.velocity;
  std::vector<Landmark>& lms = s.map.landmarks();
  // kp_to_lm[k]: index of the landmark matched to keypoint k (-1 none); kp_dist its distance.
  std::vector<int> kp_to_lm(left.size(), -1);
  std::vector<int> kp_dist(left.size(), std::numeric_limits<int>::max());
  std::vector<char> lm_matched(lms.size(), 0);

  std::vector<std::pair<int, int>> candidates;  // (keypoint, Hamming) of one landmark's search
  auto search_by_projection = [&](const Pose& T_w_c, double radius_px, double ratio,
                                  int max_distance) {
    const Pose T_c_w = T_w_c.inverse();
    for (std::size_t li = 0; li < lms.size(); ++li) {
      if (lm_matched[li]) continue;
      const Landmark& l = lms[li];
      const Eigen::Vector3d p = T_c_w * l.p_w;
      if (p.z() < 0.1) continue;
      const Eigen::Vector2d uv = camera_.Project(p);
      if (!camera_.InImage(uv)) continue;
      const double r = radius_px * std::pow(level_scale, l.octave);
      const double ur_pred = uv.x() - cam.fx * cam.baseline_m / p.z();
      int best = std::numeric_limits<int>::max(), best_k = -1;
      candidates.clear();
      grid.ForEachNear(uv.x(), uv.y(), r, [&](int k) {
        const cv::KeyPoint& kp = left.keypoints[static_cast<std::size_t>(k)];
        if (std::abs(kp.octave - l.octave) > 2) return;
        const double du = kp.pt.x - uv.x(), dv = kp.pt.y - uv.y();
        if (du * du + dv * dv > r * r) return;
        const double ur = sp.u_right[static_cast<std::size_t>(k)];
        if (std::isfinite(ur) && std::abs(ur - ur_pred) > r) return;
        const int d =
            DescriptorDistance(l.descriptor.data(), left.descriptors.ptr<unsigned char>(k));
        candidates.emplace_back(k, d);
        if (d < best) {
          best = d;
          best_k = k;
        }
      });
      if (best_k < 0 || best > max_distance) continue;
      // Ratio test against the best candidate that is another point: a keypoint within
      // same_point_px of the best one is the same corner detected on another pyramid level
      // (docs/tracking.md "Landmark tracks").
      const cv::Point2f best_pt = left.keypoints[static_cast<std::size_t>(best_k)].pt;
      const double same_r = options_.same_point_px * std::pow(level_scale, l.octave);
      int second = std::numeric_limits<int>::max();
      for (const auto& [k, d] : candidates) {
        if (k == best_k || d >= second) continue;
        const cv::Point2f q = left.keypoints[static_cast<std::size_t>(k)].pt;
        const double dx = q.x - best_pt.x, dy = q.y - best_pt.y;
        if (same_r > 0.0 && dx * dx + dy * dy <= same_r * same_r) continue;
        second = d;
      }
      if (second != std::numeric_limits<int>::max() && best > ratio * second) continue;
      const auto bk = static_cast<std::size_t>(best_k);
      if (best < kp_dist[bk]) {
        if (kp_to_lm[bk] >= 0) lm_matched[static_cast<std::size_t>(kp_to_lm[bk])] = 0;
        kp_to_lm[bk] = static_cast<int>(li);
        kp_dist[bk] = best;
        lm_matched[li] = 1;
      }
    }
  };
  auto count_matches = [&] {
    return static_cast<int>(
        std::count_if(kp_to_lm.begin(), kp_to_lm.end(), [](int x) { return x >= 0; }));
  };
  auto search_by_descriptor = [&] {
    // Re-localisation against the whole local map: nearest descriptor with a ratio test.
    for (std::size_t k = 0; k < left.size(); ++k) {
      if (kp_to_lm[k] >= 0) continue;
      const unsigned char* dk = left.descriptors.ptr<unsigned char>(static_cast<int>(k));
      int best = std::numeric_limits<int>::max(), second = best, best_l = -1;
      for (std::size_t li = 0; li < lms.size(); ++li) {
        const int d = DescriptorDistance(lms[li].descriptor.data(), dk);
        if (d < best) {
          second = best;
          best = d;
          best_l = static_cast<int>(li);
        } else if (d < second) {
          second = d;
        }
      }
      if (best_l < 0 || best > options_.match_max_distance || best > options_.match_ratio * second)
        continue;
      if (lm_matched[static_cast<std::size_t>(best_l)]) continue;
      kp_to_lm[k] = best_l;
      kp_dist[k] = best;
      lm_matched[static_cast<std::size_t>(best_l)] = 1;
    }
  };

  std::vector<int> match_kp;  // keypoint of correspondence i
  std::vector<PoseCorrespondence> corrs;
  auto build_correspondences = [&] {
    match_kp.clear();
    corrs.clear();
    for (std::size_t k = 0; k < left.size(); ++k) {
      if (kp_to_lm[k] < 0) continue;
      const cv::KeyPoint& kp = left.keypoints[k];
      PoseCorrespondence c;
      c.p_w = lms[static_cast<std::size_t>(kp_to_lm[k])].p_w;
      c.u = kp.pt.x;
      c.v = kp.pt.y;
      c.u_right = sp.u_right[k];
      c.sigma_px = options_.sigma_px * KeypointScale(kp);
      corrs.push_back(c);
      match_kp.push_back(static_cast<int>(k));
    }
  };

  PoseRefineResult refined;
  auto estimate_pose = [&](const Pose& prior, bool use_ransac) {
    build_correspondences();
    Pose init = prior;
    std::vector<char> use(corrs.size(), 1);
    if (use_ransac) {
      const RansacResult rr = EstimatePoseRansac(corrs, cam, options_.ransac);
      result.ransac_ok = rr.ok;
      if (rr.ok) {
        init = rr.T_w_c;
        std::fill(use.begin(), use.end(), 0);
        for (int i : rr.inliers) use[static_cast<std::size_t>(i)] = 1;
      }
    }
    refined = RefinePose(corrs, cam, init, options_.refine, &use);
    return refined.ok && refined.num_inliers >= options_.min_inliers;
  };

  bool ok = false;
  {
    ScopedTimer t(&frame_times, "match");
    search_by_projection(T_w_c_prior, options_.search_radius_px, options_.match_ratio,
                         options_.match_max_distance);
    if (count_matches() < options_.min_matches) {
      search_by_projection(T_w_c_prior, options_.search_radius_px * options_.wide_search_factor,
                           options_.match_ratio, options_.match_max_distance);
    }
    result.matches = count_matches();
  }
  {
    ScopedTimer t(&frame_times, "pose");
    ok = estimate_pose(T_w_c_prior, true);
  }
  if (!ok) {
    // Re-localisation against the local map by descriptors alone.
    {
      ScopedTimer t(&frame_times, "match");
      std::fill(kp_to_lm.begin(), kp_to_lm.end(), -1);
      std::fill(kp_dist.begin(), kp_dist.end(), std::numeric_limits<int>::max());
      std::fill(lm_matched.begin(), lm_matched.end(), 0);
      search_by_descriptor();
      result.matches = count_matches();
    }
    ScopedTimer t(&frame_times, "pose");
    ok = estimate_pose(T_w_c_prior, true);
  }
  if (ok && options_.second_search_radius_px > 0.0) {
    // Drop the outliers, then look for the landmarks the prior missed at the refined pose.
    for (std::size_t i = 0; i < corrs.size(); ++i) {
      if (refined.inlier[i]) continue;
      const auto k = static_cast<std::size_t>(match_kp[i]);
      lm_matched[static_cast<std::size_t>(kp_to_lm[k])] = 0;
      kp_to_lm[k] = -1;
      kp_dist[k] = std::numeric_limits<int>::max();
    }
    const Pose first = refined.T_w_c;
    {
      ScopedTimer t(&frame_times, "match");
      search_by_projection(first, options_.second_search_radius_px, options_.second_search_ratio,
                           options_.second_search_max_distance);
    }
    ScopedTimer t(&frame_times, "pose");
    const PoseRefineResult keep = refined;
    if (!estimate_pose(first, false)) {
      refined = keep;  // the second pass made it worse: keep the first
      build_correspondences();
    }
  }

  if (!ok) {
    result.status = TrackingStatus::kLost;
    result.T_w_c = T_w_c_prior;
    // Re-initialise from this frame's stereo points; with too few (a blank frame) the next frame
    // initialises instead.
    if (restart_map(T_w_c_prior) < options_.min_inliers) {
      s.map.Clear();
      s.initialized = false;
    }
    s.T_w_c_last = result.T_w_c;
    return result;
  }

  result.status = TrackingStatus::kOk;
  result.T_w_c = refined.T_w_c;
  result.inliers = refined.num_inliers;
  result.covariance = refined.covariance;
  result.covariance_ok = refined.covariance_ok;

  // Landmark statistics: visible at the final pose, found when an inlier.
  const Pose T_c_w = result.T_w_c.inverse();
  for (Landmark& l : lms) {
    const Eigen::Vector3d p = T_c_w * l.p_w;
    if (p.z() <= 0.1 || !camera_.InImage(camera_.Project(p))) continue;
    ++l.visible;
  }
  std::vector<int> taken(left.size(), -1);
  // Inliers on landmarks that existed at the last keyframe: what the tracked-ratio rule compares
  // with the keyframe's own (landmarks created since, with landmarks_every_frame, say nothing of
  // how much the view still shares with the keyframe).
  int inliers_since_keyframe = 0;
  for (std::size_t i = 0; i < corrs.size(); ++i) {
    if (!refined.inlier[i]) continue;
    const auto k = static_cast<std::size_t>(match_kp[i]);
    Landmark& l = lms[static_cast<std::size_t>(kp_to_lm[k])];
    if (l.created_frame <= s.last_kf_frame) ++inliers_since_keyframe;
    ++l.found;
    l.last_seen_frame = fi;
    std::memcpy(l.descriptor.data(), left.descriptors.ptr<unsigned char>(static_cast<int>(k)), 32);
    l.octave = left.keypoints[k].octave;
    taken[k] = kp_to_lm[k];
    kp_landmark[k] = l.id;
    result.observations.push_back(
        {l.id, left.keypoints[k].pt.x, left.keypoints[k].pt.y, sp.u_right[k], l.octave});
  }

  // Keyframe choice (issue 5: tracked ratio, translation / rotation, frame count).
  const Pose T_kf_c = s.T_w_kf.inverse() * result.T_w_c;
  const KeyframeOptions& ko = options_.keyframe;
  const double moved_m = T_kf_c.translation().norm();
  auto too_far_for_depth = [&] {
    if (ko.max_translation_depth_ratio <= 0.0) return false;
    std::vector<double> z;
    z.reserve(sp.matched);
    for (const Eigen::Vector3d& p : sp.p_c)
      if (std::isfinite(p.z())) z.push_back(p.z());
    if (z.empty()) return false;
    std::nth_element(z.begin(), z.begin() + z.size() / 2, z.end());
    return moved_m > ko.max_translation_depth_ratio * z[z.size() / 2];
  };
  auto few_close_tracked = [&] {
    if (!stereo || ko.min_tracked_close <= 0) return false;
    const double close_m = ko.close_depth_baselines * rig_->baseline_m;
    int tracked = 0, untracked = 0;
    for (std::size_t k = 0; k < left.size(); ++k) {
      if (!(sp.p_c[k].z() < close_m)) continue;  // NaN (no stereo point) is not close
      (taken[k] >= 0 ? tracked : untracked) += 1;
    }
    return tracked < ko.min_tracked_close && untracked > ko.min_new_close;
  };
  const bool need_keyframe = inliers_since_keyframe < ko.min_tracked_ratio * s.kf_reference ||
                             result.inliers < ko.min_tracked ||
                             fi - s.last_kf_frame >= ko.max_frames ||
                             (ko.max_translation_m > 0.0 && moved_m > ko.max_translation_m) ||
                             (ko.max_rotation_deg > 0.0 &&
                              RotationAngleRad(T_kf_c) * 180.0 / M_PI > ko.max_rotation_deg) ||
                             too_far_for_depth() || few_close_tracked();
  if (need_keyframe) {
    if (options_.update_landmarks) {
      for (std::size_t k = 0; k < left.size(); ++k) {
        if (taken[k] < 0 || !std::isfinite(sp.u_right[k])) continue;
        if (sp.p_c[k].z() > max_landmark_depth_m) continue;
        Landmark& l = lms[static_cast<std::size_t>(taken[k])];
        const double w = measurement_weight(sp.p_c[k].z(), KeypointScale(left.keypoints[k]));
        l.p_w = (l.weight * l.p_w + w * (result.T_w_c * sp.p_c[k])) / (l.weight + w);
        l.weight += w;
      }
    }
    const int created = create_landmarks(result.T_w_c, taken);
    make_keyframe(result.T_w_c, result.inliers + (ko.reference_counts_new ? created : 0));
  } else if (options_.landmarks_every_frame) {
    create_landmarks(result.T_w_c, taken);
  }
  s.map.Cull(fi);

  s.velocity = s.T_w_c_last.inverse() * result.T_w_c;
  s.T_w_c_last = result.T_w_c;
  return result;
}

}  // namespace dg::tracking

namespace dg::tracking {
namespace {
constexpr char kStateMagic[4] = {'D', 'G', 'T', 'S'};
constexpr std::uint32_t kStateVersion = 1;
}  // namespace

std::string Tracker::SaveState() const {
  const State& st = *state_;
  BinaryWriter w;
  w.Magic(kStateMagic, kStateVersion);
  w.Pod<std::uint8_t>(st.initialized ? 1 : 0);
  w.Pod<std::uint8_t>(st.ever_initialized ? 1 : 0);
  w.Pose12(st.T_w_c_last);
  w.Pose12(st.velocity);
  w.Pose12(st.T_w_kf);
  w.Pod<std::int32_t>(st.kf_reference);
  w.Pod(st.last_kf_frame);
  w.Pod(st.frame_index);
  w.Pod(st.next_keyframe);
  w.Pod<std::uint64_t>(keyframes_);
  w.Pod<std::int64_t>(st.map.created());
  w.Pod<std::uint64_t>(st.map.size());
  for (const Landmark& l : st.map.landmarks()) {
    w.Pod<std::int64_t>(l.id.value());
    for (int i = 0; i < 3; ++i) w.Pod(l.p_w[i]);
    w.Pod(l.descriptor);
    w.Pod<std::int32_t>(l.octave);
    w.Pod(l.created_frame);
    w.Pod(l.last_seen_frame);
    w.Pod<std::int32_t>(l.visible);
    w.Pod<std::int32_t>(l.found);
    w.Pod(l.weight);
  }
  return w.Finish();
}

void Tracker::LoadState(const std::string& bytes, const std::string& source) {
  BinaryReader r(bytes, source);
  r.Magic(kStateMagic, kStateVersion, "tracker state");
  State& st = *state_;
  st.initialized = r.Pod<std::uint8_t>() != 0;
  st.ever_initialized = r.Pod<std::uint8_t>() != 0;
  st.T_w_c_last = r.Pose12();
  st.velocity = r.Pose12();
  st.T_w_kf = r.Pose12();
  st.kf_reference = r.Pod<std::int32_t>();
  st.last_kf_frame = r.Pod<std::int64_t>();
  st.frame_index = r.Pod<std::int64_t>();
  st.next_keyframe = r.Pod<std::int64_t>();
  const auto keyframes = r.Pod<std::uint64_t>();
  const auto next_id = r.Pod<std::int64_t>();
  std::vector<Landmark> landmarks(r.Count(8 + 24 + 32 + 4 + 8 + 8 + 4 + 4 + 8));
  for (Landmark& l : landmarks) {
    l.id = LandmarkId(r.Pod<std::int64_t>());
    for (int i = 0; i < 3; ++i) l.p_w[i] = r.Pod<double>();
    l.descriptor = r.Pod<std::array<std::uint8_t, 32>>();
    l.octave = r.Pod<std::int32_t>();
    l.created_frame = r.Pod<std::int64_t>();
    l.last_seen_frame = r.Pod<std::int64_t>();
    l.visible = r.Pod<std::int32_t>();
    l.found = r.Pod<std::int32_t>();
    l.weight = r.Pod<double>();
    if (!l.id.valid() || l.id.value() >= next_id || !l.p_w.allFinite()) {
      r.Fail("landmark " + std::to_string(l.id.value()) + " is not valid");
    }
  }
  r.ExpectEnd();
  keyframes_ = static_cast<std::size_t>(keyframes);
  st.map.Restore(std::move(landmarks), next_id);
}

}  // namespace dg::tracking
