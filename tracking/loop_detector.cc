#include "tracking/loop_detector.h"

#include <time.h>

#include <algorithm>
#include <cassert>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <unordered_map>

#include "core/error.h"
#include "tracking/features.h"

namespace dg::tracking {

void LoopDetectorOptions::Check() const {
  ransac.Check();
  refine.Check();
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (temporal_window_keyframes < 0) fail("loop.temporal_window_keyframes", "must be >= 0");
  if (neighbour_keyframes < 0) fail("loop.neighbour_keyframes", "must be >= 0");
  if (!(min_score_ratio >= 0.0)) fail("loop.min_score_ratio", "must be >= 0");
  if (!(min_score >= 0.0 && min_score <= 1.0)) fail("loop.min_score", "must be in [0, 1]");
  if (max_candidates < 1) fail("loop.max_candidates", "must be >= 1");
  if (match_node_level < 0) fail("loop.match_node_level", "must be >= 0");
  if (match_max_distance < 0 || match_max_distance > 256)
    fail("loop.match_max_distance", "must be 0..256");
  if (!(match_ratio > 0.0 && match_ratio <= 1.0)) fail("loop.match_ratio", "must be in (0, 1]");
  if (min_matches < 4) fail("loop.min_matches", "must be >= 4");
  if (min_inliers < 4) fail("loop.min_inliers", "must be >= 4");
}

namespace {

// The part of a keyframe a later query is verified against: its keypoints with a 3-D point.
struct StoredKeyframe {
  KeyframeId id;
  cv::Mat descriptors;                    // one row per stored point
  std::vector<Eigen::Vector3d> points_c;  // keyframe camera frame, metres
  std::vector<int> keypoint;              // index into the keyframe's features
  // Rows by vocabulary node (at LoopDetectorOptions::match_node_level).
  std::unordered_map<std::uint32_t, std::vector<int>> rows_by_node;
};

double ThreadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

StoredKeyframe Store(KeyframeId id, const KeyframeFeatures& f, const Vocabulary& vocabulary,
                     int node_level) {
  StoredKeyframe s;
  s.id = id;
  std::vector<int> rows;
  for (std::size_t k = 0; k < f.size() && k < f.points_c.size(); ++k)
    if (f.points_c[k].allFinite()) rows.push_back(static_cast<int>(k));
  s.descriptors.create(static_cast<int>(rows.size()), 32, CV_8UC1);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    f.descriptors.row(rows[r]).copyTo(s.descriptors.row(static_cast<int>(r)));
    s.points_c.push_back(f.points_c[static_cast<std::size_t>(rows[r])]);
  }
  s.keypoint = std::move(rows);
  for (int r = 0; r < s.descriptors.rows; ++r) {
    std::uint32_t node = 0;
    vocabulary.WordOf(s.descriptors.ptr(r), node_level, &node);
    s.rows_by_node[node].push_back(r);
  }
  return s;
}

}  // namespace

struct LoopDetector::Impl {
  // The database keeps the vectors of the reference-score neighbours only (Process).
  Impl(std::shared_ptr<const Vocabulary> v, std::size_t neighbours)
      : vocabulary(v), database(std::move(v), std::max<std::size_t>(neighbours, 1)) {}
  std::shared_ptr<const Vocabulary> vocabulary;
  PlaceDatabase database;
  std::vector<KeyframeId> ids;  // in the order processed (increasing)
  // Verification data: of every keyframe processed, or (with a feature source) of the
  // `cache_keyframes` fetched last, oldest first in `cache_order`.
  std::unordered_map<KeyframeId, StoredKeyframe> stored;
  LoopDetector::FeatureSource source;
  std::size_t cache_keyframes = 0;
  std::vector<KeyframeId> cache_order;
};

LoopDetector::LoopDetector(const LoopDetectorOptions& options,
                           std::shared_ptr<const Vocabulary> vocabulary,
                           const PinholeParams& camera)
    : options_(options), camera_(camera) {
  options_.Check();
  if (!vocabulary || vocabulary->words() == 0)
    throw InputError(ErrorContext{"", 0, "loop.vocabulary"},
                     "the loop detector needs a vocabulary");
  impl_ = std::make_unique<Impl>(std::move(vocabulary),
                                 static_cast<std::size_t>(options_.neighbour_keyframes));
}

LoopDetector::~LoopDetector() = default;
LoopDetector::LoopDetector(LoopDetector&&) noexcept = default;
LoopDetector& LoopDetector::operator=(LoopDetector&&) noexcept = default;

const PlaceDatabase& LoopDetector::database() const { return impl_->database; }

void LoopDetector::SetFeatureSource(FeatureSource source, std::size_t cache_keyframes) {
  if (!impl_->ids.empty())
    throw std::logic_error("LoopDetector::SetFeatureSource: call it before the first Process");
  impl_->source = std::move(source);
  impl_->cache_keyframes = cache_keyframes;
}

std::size_t LoopDetector::MemoryBytes() const {
  std::size_t bytes = impl_->database.MemoryBytes() + impl_->ids.capacity() * sizeof(KeyframeId) +
                      impl_->stored.bucket_count() * sizeof(void*) +
                      impl_->cache_order.capacity() * sizeof(KeyframeId);
  for (const auto& [id, k] : impl_->stored) {
    bytes += 2 * sizeof(void*) + sizeof(k);
    bytes += k.descriptors.total() * k.descriptors.elemSize() +
             k.points_c.capacity() * sizeof(Eigen::Vector3d) + k.keypoint.capacity() * sizeof(int) +
             k.rows_by_node.bucket_count() * sizeof(void*);
    for (const auto& [node, rows] : k.rows_by_node)
      bytes += 2 * sizeof(void*) + sizeof(node) + sizeof(rows) + rows.capacity() * sizeof(int);
  }
  return bytes;
}

std::optional<LoopCandidate> LoopDetector::Process(KeyframeId id,
                                                   const KeyframeFeatures& features) {
  assert((impl_->ids.empty() || impl_->ids.back() < id) && "ids must increase");
  const auto start = std::chrono::steady_clock::now();
  const double cpu_start = ThreadCpuMs();
  ++stats_.queries;
  const BowVector bow = impl_->vocabulary->Transform(features.descriptors);

  // Reference score: the best of the query's recent neighbours (DBoW2 normalises by the score of
  // the previous image, ORB-SLAM by the covisible keyframes').
  double reference = 0.0;
  const std::size_t n = impl_->ids.size();
  for (std::size_t i = 0; i < static_cast<std::size_t>(options_.neighbour_keyframes) && i < n;
       ++i) {
    const std::optional<BowVector> b = impl_->database.Find(impl_->ids[n - 1 - i]);
    if (b) reference = std::max(reference, BowScore(bow, *b));
  }
  const double threshold = std::max(options_.min_score, options_.min_score_ratio * reference);

  std::optional<LoopCandidate> loop;
  const std::int64_t newest = id.value() - options_.temporal_window_keyframes - 1;
  bool any = false;
  if (newest >= 0) {
    const std::vector<PlaceMatch> matches = impl_->database.Query(
        bow, static_cast<std::size_t>(options_.max_candidates), KeyframeId(newest));
    for (const PlaceMatch& m : matches) {
      if (m.score < threshold) break;  // best first
      any = true;
      loop = Verify(id, features, m.keyframe, m.score);
      if (loop) break;
    }
  }
  if (!any) ++stats_.no_candidate;

  impl_->database.Add(id, bow);
  impl_->ids.push_back(id);
  if (!impl_->source)
    impl_->stored.emplace(id, Store(id, features, *impl_->vocabulary, options_.match_node_level));
  stats_.query_ms_total +=
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  stats_.query_cpu_ms_total += ThreadCpuMs() - cpu_start;
  return loop;
}

std::optional<LoopCandidate> LoopDetector::Verify(KeyframeId query,
                                                  const KeyframeFeatures& features,
                                                  KeyframeId match, double score) {
  if (!impl_->database.Contains(match)) return std::nullopt;  // not processed
  auto it = impl_->stored.find(match);
  if (it == impl_->stored.end()) {
    if (!impl_->source) return std::nullopt;
    if (impl_->cache_order.size() >= std::max<std::size_t>(impl_->cache_keyframes, 1)) {
      impl_->stored.erase(impl_->cache_order.front());
      impl_->cache_order.erase(impl_->cache_order.begin());
    }
    it = impl_->stored
             .emplace(match, Store(match, impl_->source(match), *impl_->vocabulary,
                                   options_.match_node_level))
             .first;
    impl_->cache_order.push_back(match);
  }
  ++stats_.candidates;
  const StoredKeyframe& m = it->second;
  struct CpuTimer {
    double* total;
    double start = ThreadCpuMs();
    ~CpuTimer() { *total += ThreadCpuMs() - start; }
  } timer{&stats_.verify_cpu_ms_total};

  // Nearest stored point per query keypoint (ratio test), one query keypoint per point.
  const int rows = m.descriptors.rows;
  std::vector<int> point_query(static_cast<std::size_t>(rows), -1);
  std::vector<int> point_dist(static_cast<std::size_t>(rows), std::numeric_limits<int>::max());
  for (int q = 0; q < features.descriptors.rows; ++q) {
    const unsigned char* dq = features.descriptors.ptr(q);
    std::uint32_t node = 0;
    impl_->vocabulary->WordOf(dq, options_.match_node_level, &node);
    const auto bucket = m.rows_by_node.find(node);
    if (bucket == m.rows_by_node.end()) continue;
    int best = std::numeric_limits<int>::max(), second = best, best_j = -1;
    for (int j : bucket->second) {
      const int d = DescriptorDistance(dq, m.descriptors.ptr(j));
      if (d < best) {
        second = best;
        best = d;
        best_j = j;
      } else if (d < second) {
        second = d;
      }
    }
    if (best_j < 0 || best > options_.match_max_distance) continue;
    if (second != std::numeric_limits<int>::max() && best > options_.match_ratio * second) continue;
    const auto bj = static_cast<std::size_t>(best_j);
    if (best < point_dist[bj]) {
      point_dist[bj] = best;
      point_query[bj] = q;
    }
  }
  std::vector<PoseCorrespondence> corrs;
  std::vector<std::pair<int, int>> pairs;  // (query keypoint, match keypoint)
  for (int j = 0; j < rows; ++j) {
    const int q = point_query[static_cast<std::size_t>(j)];
    if (q < 0) continue;
    const cv::KeyPoint& kp = features.keypoints[static_cast<std::size_t>(q)];
    PoseCorrespondence c;
    c.p_w = m.points_c[static_cast<std::size_t>(j)];  // "world" = the match keyframe's camera
    c.u = kp.pt.x;
    c.v = kp.pt.y;
    if (static_cast<std::size_t>(q) < features.points_c.size()) {
      const Eigen::Vector3d& p = features.points_c[static_cast<std::size_t>(q)];
      if (p.allFinite() && p.z() > 0.0)
        c.u_right = kp.pt.x - camera_.fx * camera_.baseline_m / p.z();
    }
    c.sigma_px = kp.size / 31.0;  // the pyramid level's scale (ORB patch 31 px at level 0)
    corrs.push_back(c);
    pairs.emplace_back(q, m.keypoint[static_cast<std::size_t>(j)]);
  }
  if (static_cast<int>(corrs.size()) < options_.min_matches) {
    ++stats_.rejected;
    ++stats_.rejected_matches;
    return std::nullopt;
  }
  // T_w_c of the solvers is T_match_query here.
  const RansacResult rr = EstimatePoseRansac(corrs, camera_, options_.ransac);
  if (!rr.ok) {
    ++stats_.rejected;
    ++stats_.rejected_ransac;
    return std::nullopt;
  }
  std::vector<char> use(corrs.size(), 0);
  for (int i : rr.inliers) use[static_cast<std::size_t>(i)] = 1;
  const PoseRefineResult refined = RefinePose(corrs, camera_, rr.T_w_c, options_.refine, &use);
  if (!refined.ok || refined.num_inliers < options_.min_inliers) {
    ++stats_.rejected;
    ++stats_.rejected_inliers;
    return std::nullopt;
  }
  ++stats_.accepted;
  LoopCandidate loop;
  loop.query = query;
  loop.match = match;
  loop.T_match_query = refined.T_w_c;
  loop.inliers = refined.num_inliers;
  loop.score = score;
  loop.covariance = refined.covariance;
  loop.covariance_ok = refined.covariance_ok;
  for (std::size_t i = 0; i < corrs.size(); ++i)
    if (refined.inlier[i]) loop.matches.push_back(pairs[i]);
  return loop;
}

}  // namespace dg::tracking
