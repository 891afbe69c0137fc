// Landmark track lengths (issue 6, docs/tracking.md "Landmark tracks"): how many keyframes
// observe each landmark the tracker creates, i.e. what bundle adjustment gets from the tracker,
// measured on a synthetic street with exact poses. DG_TRACKS_SEQUENCE=DIR runs the diagnosis on a
// whole sequence (KITTI layout) and prints why landmarks were not found again.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "eval/trajectory_eval.h"
#include "io/dataset_reader.h"
#include "tests/support/synthetic_street.h"
#include "tests/support/test_support.h"
#include "tracking/features.h"
#include "tracking/tracker.h"

namespace dg::tracking {
namespace {

struct TrackStats {
  std::size_t frames = 0, keyframes = 0, lost = 0;
  std::size_t landmarks = 0;    ///< created
  double mean_keyframes = 0.0;  ///< keyframes per landmark (observations on keyframes)
  std::size_t p50 = 0, p90 = 0;
  double share_three = 0.0;  ///< landmarks in >= 3 keyframes
  std::size_t two_or_more = 0, three_or_more = 0;
  std::size_t observations_multi = 0;  ///< keyframe observations of landmarks in >= 2 keyframes
  double mean_frames = 0.0;            ///< frames per landmark (every frame's inliers)
  double ate_rmse_m = 0.0;
  double rpe_trans_per_m = 0.0;
  // Diagnosis of the landmarks created at keyframes (new landmark next to an older one).
  std::size_t created_at_keyframes = 0;  ///< after the first keyframe
  std::size_t dup_in_map = 0;            ///< an older landmark of the local map is there
  std::size_t dup_culled = 0;            ///< an older landmark was there, already culled
  std::map<std::string, std::size_t> dup_reason;
  std::map<int, std::size_t> dup_hamming;  ///< Hamming / 10 of the pair
  // Culling: landmarks removed from the map, by rule.
  std::size_t culled_unseen = 0, culled_ratio = 0, culled_size = 0;
  std::vector<std::size_t> cull_age_found;  ///< `found` at removal
  // Visible landmarks at keyframes (projected inside the image at the final pose) and how many
  // were inliers.
  std::size_t visible = 0, visible_inliers = 0, visible_no_keypoint = 0, visible_desc_far = 0;
  /// Visible, not an inlier, a keypoint within 12 px with Hamming <= 50 (likely the same point):
  /// its offset from the projection, px, and the landmark's depth (m), by bins.
  std::map<int, std::size_t> near_offset_px, near_depth_m;
  std::map<int, std::size_t> inlier_depth_m;
  std::map<std::string, std::size_t> near_reason;  ///< offset <= 2 px: why not an inlier
};

TrackStats RunTracks(const DatasetReader& reader, std::size_t frames, const TrackerOptions& options,
                     bool diagnose) {
  TrackStats st;
  const Camera cam = reader.Info().camera;
  const double fb = cam.fx * reader.Info().stereo->baseline_m;
  Tracker tracker(options, cam, reader.Info().stereo);
  std::unordered_map<std::int64_t, std::unordered_set<std::int64_t>> kf_of;  // landmark -> kfs
  std::unordered_map<std::int64_t, int> frames_of;
  std::unordered_map<std::int64_t, Landmark> history;  // every landmark, last state in the map
  Trajectory est;
  for (std::size_t i = 0; i < frames; ++i) {
    const Frame f = reader.Read(i);
    std::unordered_map<std::int64_t, Landmark> before;
    if (diagnose) {
      for (const Landmark& l : tracker.map().landmarks()) before.emplace(l.id.value(), l);
    }
    const TrackingResult r = tracker.Track(f);
    est.Add(f.t_ns, r.T_w_c);
    ++st.frames;
    st.lost += r.status == TrackingStatus::kLost;
    for (const Observation& o : r.observations) ++frames_of[o.landmark.value()];
    if (r.is_keyframe) {
      ++st.keyframes;
      for (const Observation& o : r.observations)
        kf_of[o.landmark.value()].insert(r.keyframe.value());
    }
    if (!diagnose) continue;
    std::unordered_map<std::int64_t, Landmark> after;
    for (const Landmark& l : tracker.map().landmarks()) after.emplace(l.id.value(), l);
    // Culled this frame.
    for (const auto& [id, l] : before) {
      if (after.count(id)) continue;
      const bool seen_now =
          std::any_of(r.observations.begin(), r.observations.end(),
                      [&](const Observation& o) { return o.landmark.value() == id; });
      const std::int64_t last = seen_now ? static_cast<std::int64_t>(i) : l.last_seen_frame;
      if (static_cast<std::int64_t>(i) - last > options.map.max_unseen_frames)
        ++st.culled_unseen;
      else if (r.status != TrackingStatus::kOk)
        ++st.culled_size;  // map restart
      else
        ++st.culled_ratio;
      st.cull_age_found.push_back(static_cast<std::size_t>(l.found));
    }
    for (const auto& [id, l] : after) history[id] = l;
    if (!r.is_keyframe || r.status != TrackingStatus::kOk) continue;
    const Pose T_c_w = r.T_w_c.inverse();
    std::unordered_set<std::int64_t> observed;
    for (const Observation& o : r.observations) observed.insert(o.landmark.value());
    std::unordered_set<std::int64_t> created;
    for (const NewLandmark& n : r.new_landmarks) created.insert(n.id.value());
    const KeyframeFeatures& kf = r.keyframe_features;
    // Visible landmarks of the map before this frame: inliers, or why not.
    for (const auto& [id, l] : before) {
      const Eigen::Vector3d p = T_c_w * l.p_w;
      if (p.z() < 0.1) continue;
      const Eigen::Vector2d uv = cam.Project(p);
      if (!cam.InImage(uv)) continue;
      ++st.visible;
      if (observed.count(id)) {
        ++st.visible_inliers;
        ++st.inlier_depth_m[static_cast<int>(p.z() / 5.0)];
        continue;
      }
      {
        double off = 1e9;
        std::size_t off_k = 0;
        for (std::size_t k = 0; k < kf.size(); ++k) {
          const double du = kf.keypoints[k].pt.x - uv.x(), dv = kf.keypoints[k].pt.y - uv.y();
          const double dd = std::sqrt(du * du + dv * dv);
          if (dd > 12.0 || dd >= off) continue;
          if (DescriptorDistance(l.descriptor.data(),
                                 kf.descriptors.ptr<unsigned char>(static_cast<int>(k))) > 50)
            continue;
          off = dd;
          off_k = k;
        }
        if (off <= 2.0) {
          std::string why;
          const LandmarkId other = kf.landmarks[off_k];
          if (other.valid() && created.count(other.value()))
            why = "keypoint made a new landmark";
          else if (other.valid())
            why = "keypoint is another landmark's inlier";
          else if (std::abs(kf.keypoints[off_k].octave - l.octave) > 2)
            why = "octave";
          else if (!std::isfinite(kf.points_c[off_k].z()))
            why = "no stereo, unmatched";
          else if (std::abs(kf.points_c[off_k].z() - p.z()) > 3.0 * p.z() * p.z() / fb + 0.05)
            why = "stereo depth differs > 3 px disparity";
          else
            why = "other (ratio / outlier)";
          ++st.near_reason[why];
        }
        if (off <= 12.0) {
          ++st.near_offset_px[static_cast<int>(off)];
          ++st.near_depth_m[static_cast<int>(p.z() / 5.0)];
        }
      }
      double best_px = 1e9;
      int best_d = 256;
      for (std::size_t k = 0; k < kf.size(); ++k) {
        const double du = kf.keypoints[k].pt.x - uv.x(), dv = kf.keypoints[k].pt.y - uv.y();
        const double d2 = std::sqrt(du * du + dv * dv);
        if (d2 > 3.0) continue;
        best_px = std::min(best_px, d2);
        best_d = std::min(
            best_d, DescriptorDistance(l.descriptor.data(),
                                       kf.descriptors.ptr<unsigned char>(static_cast<int>(k))));
      }
      if (best_px > 3.0)
        ++st.visible_no_keypoint;
      else if (best_d > options.match_max_distance)
        ++st.visible_desc_far;
    }
    // New landmarks next to an older one (2-D within 3 px at the final pose, depth within 3
    // sigma_z + 5 cm): a missed re-observation.
    for (const Observation& o : r.observations) {
      if (!created.count(o.landmark.value())) continue;
      if (st.keyframes <= 1) continue;
      ++st.created_at_keyframes;
      std::size_t k = 0;
      for (; k < kf.size(); ++k)
        if (kf.landmarks[k] == o.landmark) break;
      if (k == kf.size()) continue;
      const Eigen::Vector3d& pc = kf.points_c[k];
      const double tol = 3.0 * pc.z() * pc.z() * (kf.keypoints[k].size / 31.0) / fb + 0.05;
      const Landmark* dup = nullptr;
      bool in_map = false;
      double dup_px = 1e9;
      auto consider = [&](const Landmark& l, bool map) {
        if (l.id == o.landmark || created.count(l.id.value())) return;
        const Eigen::Vector3d p = T_c_w * l.p_w;
        if (p.z() < 0.1 || std::abs(p.z() - pc.z()) > tol) return;
        const Eigen::Vector2d uv = cam.Project(p);
        const double px = std::hypot(uv.x() - o.u, uv.y() - o.v);
        if (px > 3.0) return;
        if (map && !in_map) dup_px = 1e9;
        if ((map || !in_map) && px < dup_px) {
          dup = &l;
          dup_px = px;
          in_map = in_map || map;
        }
      };
      for (const auto& [id, l] : before) consider(l, true);
      if (!in_map) {
        for (const auto& [id, l] : history)
          if (!before.count(id)) consider(l, false);
      }
      if (!dup) continue;
      if (!in_map) {
        ++st.dup_culled;
        continue;
      }
      ++st.dup_in_map;
      const int d = DescriptorDistance(dup->descriptor.data(),
                                       kf.descriptors.ptr<unsigned char>(static_cast<int>(k)));
      const int doct = std::abs(dup->octave - kf.keypoints[k].octave);
      if (!observed.count(dup->id.value())) ++st.dup_hamming[d / 10];
      std::string why;
      if (observed.count(dup->id.value()))
        why = "old one matched another keypoint";
      else if (doct > 2)
        why = "octave differs > 2";
      else if (d > options.match_max_distance)
        why = "hamming > max";
      else
        why = "radius / ratio / outlier";
      ++st.dup_reason[why];
    }
  }
  std::vector<std::size_t> lengths;
  for (const auto& [id, kfs] : kf_of) lengths.push_back(kfs.size());
  std::sort(lengths.begin(), lengths.end());
  st.landmarks = lengths.size();
  if (!lengths.empty()) {
    double sum = 0.0;
    std::size_t three = 0;
    for (std::size_t n : lengths) {
      sum += static_cast<double>(n);
      three += n >= 3;
      st.two_or_more += n >= 2;
      st.three_or_more += n >= 3;
      if (n >= 2) st.observations_multi += n;
    }
    st.mean_keyframes = sum / static_cast<double>(lengths.size());
    st.p50 = lengths[lengths.size() / 2];
    st.p90 = lengths[lengths.size() * 9 / 10];
    st.share_three = static_cast<double>(three) / static_cast<double>(lengths.size());
  }
  double fsum = 0.0;
  for (const auto& [id, n] : frames_of) fsum += n;
  st.mean_frames = frames_of.empty() ? 0.0 : fsum / static_cast<double>(frames_of.size());
  Trajectory gt;
  const Trajectory all = *reader.Poses();
  for (std::size_t i = 0; i < frames; ++i) gt.Add(all[i].t_ns, all[i].T_w_c);
  const eval::TrajectoryErrors e =
      eval::EvaluateTrajectory(eval::AssociateByIndex(gt, est, false), eval::Alignment::kSe3);
  st.ate_rmse_m = e.ate_rmse_m;
  st.rpe_trans_per_m = e.rpe_trans_per_m;
  return st;
}

void Print(const TrackStats& s) {
  std::printf(
      "frames %zu keyframes %zu lost %zu | landmarks %zu, keyframes per landmark mean %.2f p50 %zu "
      "p90 %zu, >=3: %.1f %% | frames per landmark %.2f | ATE %.3f m, RPE %.2f %%\n",
      s.frames, s.keyframes, s.lost, s.landmarks, s.mean_keyframes, s.p50, s.p90,
      100.0 * s.share_three, s.mean_frames, s.ate_rmse_m, 100.0 * s.rpe_trans_per_m);
  std::printf("landmarks in >= 2 keyframes %zu, >= 3 %zu; their keyframe observations %zu\n",
              s.two_or_more, s.three_or_more, s.observations_multi);
  if (s.created_at_keyframes == 0) return;
  std::printf(
      "created at keyframes %zu: next to a map landmark %zu (%.1f %%), next to a culled one %zu "
      "(%.1f %%)\n",
      s.created_at_keyframes, s.dup_in_map,
      100.0 * static_cast<double>(s.dup_in_map) / static_cast<double>(s.created_at_keyframes),
      s.dup_culled,
      100.0 * static_cast<double>(s.dup_culled) / static_cast<double>(s.created_at_keyframes));
  for (const auto& [why, n] : s.dup_reason) std::printf("  %s: %zu\n", why.c_str(), n);
  std::printf("  Hamming of the pair (old one unmatched), by tens:");
  for (const auto& [d, n] : s.dup_hamming) std::printf(" %d:%zu", d * 10, n);
  std::printf("\n");
  std::printf("culled: unseen %zu, found/visible %zu, restart %zu\n", s.culled_unseen,
              s.culled_ratio, s.culled_size);
  std::map<std::size_t, std::size_t> hist;
  for (std::size_t f : s.cull_age_found) ++hist[std::min<std::size_t>(f, 10)];
  std::printf("  found at removal:");
  for (const auto& [f, n] : hist) std::printf(" %zu:%zu", f, n);
  std::printf("\nvisible, not inlier, keypoint <= 12 px with Hamming <= 50: offset px:");
  for (const auto& [b, n] : s.near_offset_px) std::printf(" %d:%zu", b, n);
  for (const auto& [why, n] : s.near_reason)
    std::printf("\n  offset <= 2 px, %s: %zu", why.c_str(), n);
  std::printf("\n  depth (5 m bins):");
  for (const auto& [b, n] : s.near_depth_m) std::printf(" %d:%zu", b * 5, n);
  std::printf("\n  inliers by depth (5 m bins):");
  for (const auto& [b, n] : s.inlier_depth_m) std::printf(" %d:%zu", b * 5, n);
  std::printf(
      "\nvisible at keyframes %zu: inliers %.1f %%, no keypoint within 3 px %.1f %%, "
      "keypoint but hamming > max %.1f %%\n",
      s.visible, 100.0 * static_cast<double>(s.visible_inliers) / static_cast<double>(s.visible),
      100.0 * static_cast<double>(s.visible_no_keypoint) / static_cast<double>(s.visible),
      100.0 * static_cast<double>(s.visible_desc_far) / static_cast<double>(s.visible));
}

TEST(TrackerTracks, DiagnoseSequence) {
  const char* dir = std::getenv("DG_TRACKS_SEQUENCE");
  if (!dir) GTEST_SKIP() << "DG_TRACKS_SEQUENCE not set";
  const auto reader = OpenDataset(dir);
  std::size_t frames = reader->Size();
  if (const char* n = std::getenv("DG_TRACKS_FRAMES"))
    frames = std::min<std::size_t>(frames, std::stoul(n));
  // DG_TRACKS_SET="key=value,key=value" for a few TrackerOptions fields.
  TrackerOptions o;
  if (const char* set = std::getenv("DG_TRACKS_SET")) {
    std::string all = set;
    std::size_t pos = 0;
    while (pos < all.size()) {
      std::size_t end = all.find(',', pos);
      if (end == std::string::npos) end = all.size();
      const std::string kv = all.substr(pos, end - pos);
      pos = end + 1;
      const std::size_t eq = kv.find('=');
      ASSERT_NE(eq, std::string::npos) << kv;
      const std::string key = kv.substr(0, eq);
      const double v = std::stod(kv.substr(eq + 1));
      if (key == "same_point_px")
        o.same_point_px = v;
      else if (key == "no_duplicate_landmarks")
        o.no_duplicate_landmarks = v != 0.0;
      else if (key == "match_max_distance")
        o.match_max_distance = static_cast<int>(v);
      else if (key == "match_ratio")
        o.match_ratio = v;
      else if (key == "search_radius_px")
        o.search_radius_px = v;
      else if (key == "second_search_radius_px")
        o.second_search_radius_px = v;
      else if (key == "max_features")
        o.features.max_features = static_cast<int>(v);
      else if (key == "fast_threshold")
        o.features.fast_threshold = static_cast<int>(v);
      else if (key == "oversample")
        o.features.oversample = v;
      else if (key == "grid_cell_px")
        o.features.grid_cell_px = static_cast<int>(v);
      else if (key == "second_search_ratio")
        o.second_search_ratio = v;
      else if (key == "second_search_max_distance")
        o.second_search_max_distance = static_cast<int>(v);
      else if (key == "max_unseen_frames")
        o.map.max_unseen_frames = static_cast<int>(v);
      else if (key == "min_found_ratio")
        o.map.min_found_ratio = v;
      else if (key == "max_translation_depth_ratio")
        o.keyframe.max_translation_depth_ratio = v;
      else
        FAIL() << "unknown key " << key;
    }
  }
  const bool diagnose = std::getenv("DG_TRACKS_FAST") == nullptr;
  Print(RunTracks(*reader, frames, o, diagnose));
}

}  // namespace
}  // namespace dg::tracking

namespace dg::tracking {
namespace {

// The same corner found on two pyramid levels is one point (TrackerOptions::same_point_px): on
// the test street (22 frames, 1 m per frame, exact poses) landmarks are seen by more keyframes,
// about half as many are made (the duplicates), and the trajectory is as accurate as with the
// option off. Measured 2026-12-14: keyframes per landmark 1.40 -> 1.59, in >= 3 keyframes
// 8.5 -> 14.1 %, landmarks 6816 -> 3485, ATE 0.014 -> 0.015 m, RPE 1.47 -> 1.57 % per metre
// (30 frames: 1.46 -> 1.67, ATE 0.026 -> 0.024 m, RPE 1.70 -> 1.98 %).
TEST(TrackerTracks, SamePointOnTwoLevelsMakesLongerTracks) {
  test::TempDir dir;
  test::WriteSyntheticStreet(dir.path(), 36, /*write_mesh=*/false);  // 22 tracked
  const auto reader = OpenDataset(dir.path());
  TrackerOptions off;
  off.same_point_px = 0.0;
  const TrackStats before = RunTracks(*reader, 22, off, false);
  const TrackStats after = RunTracks(*reader, 22, TrackerOptions(), false);
  RecordProperty("keyframes_per_landmark_before", std::to_string(before.mean_keyframes));
  RecordProperty("keyframes_per_landmark_after", std::to_string(after.mean_keyframes));
  RecordProperty("ate_before_m", std::to_string(before.ate_rmse_m));
  RecordProperty("ate_after_m", std::to_string(after.ate_rmse_m));
  EXPECT_EQ(before.lost, 0u);
  EXPECT_EQ(after.lost, 0u);
  EXPECT_EQ(after.keyframes, before.keyframes);
  EXPECT_LT(before.mean_keyframes, 1.5);
  EXPECT_GT(after.mean_keyframes, 1.52);
  EXPECT_GT(after.share_three, 0.12);
  EXPECT_LT(static_cast<double>(after.landmarks), 0.6 * static_cast<double>(before.landmarks));
  // Accuracy against the exact poses: ATE under 2.5 cm and within 5 mm of the option off; the
  // per-frame RPE (frame noise, 1.5-2.0 % over 20-30 frames) within 25 %.
  EXPECT_LT(after.ate_rmse_m, 0.025);
  EXPECT_LT(after.ate_rmse_m, before.ate_rmse_m + 0.005);
  EXPECT_LT(after.rpe_trans_per_m, 1.25 * before.rpe_trans_per_m);
}

}  // namespace
}  // namespace dg::tracking
