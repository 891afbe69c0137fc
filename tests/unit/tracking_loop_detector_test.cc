// Loop-closure detection (tracking/loop_detector.h) on the synthetic street loop (io/synth street
// `loop`: a 1.1 km block driven at 2.93 m per frame that closes at frame 377, so frames 377..419
// revisit frames 0..42 0.3 m further on). Keyframes are rendered only where the test needs them:
// the first pass (frames 0..9), a stretch that revisits nothing (frames 100..109, 290-320 m
// along the same straight, same heading) and the revisit (frames 377..386); DG_LOOP_TEST_FULL=1
// renders 40 of each. The keyframe id is the frame index. Against ground truth: every
// accepted loop is a revisit (GT distance < 10 m, no loop on the non-revisiting stretch), recall
// over the revisit, and the verified relative pose against the ground-truth relative pose.

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <stdexcept>
#include <string>

#include "io/dataset_reader.h"
#include "io/trajectory_io.h"
#include "tests/support/test_support.h"
#include "tests/unit/tracking_loop_test_util.h"
#include "tracking/loop_detector.h"
#include "tracking/tracker.h"

namespace dg::tracking {
namespace {

constexpr int kLoopFrames = 420;

struct LoopRun {
  Trajectory path;
  std::map<int, std::optional<LoopCandidate>> loops;  // per processed frame
  LoopDetectorStats stats;
  std::vector<int> processed;
  double render_s = 0.0;
  // The same keyframes through a detector that reads candidates' features from a source.
  std::map<int, std::optional<LoopCandidate>> loops_sourced;
  std::size_t memory_bytes = 0, memory_bytes_sourced = 0, database_bytes = 0;
  int source_calls = 0;
  long candidates_sourced = 0;
};

// Keyframes per segment: 10 (about 15-20 s on the loaded machine), or 40 with DG_LOOP_TEST_FULL=1
// (the figures in docs/tracking.md).
int SegmentLength() {
  const char* full = std::getenv("DG_LOOP_TEST_FULL");
  return full != nullptr && std::string(full) == "1" ? 40 : 10;
}

std::vector<int> KeyframeFrames() {
  const int n = SegmentLength();
  std::vector<int> f;
  for (int i = 0; i < n; ++i) f.push_back(i);
  for (int i = 100; i < 100 + n; ++i) f.push_back(i);
  for (int i = 377; i < 377 + n; ++i) f.push_back(i);
  return f;
}

// Renders the keyframes once for all tests of this file.
const LoopRun& LoopRunResult() {
  static const LoopRun run = [] {
    LoopRun r;
    r.path = synth::MakeTrajectory(synth::SceneKind::kStreet, synth::TrajectoryKind::kLoop,
                                   kLoopFrames, 10.0);
    const looptest::SyntheticStreet street(r.path, 1);
    auto vocabulary =
        std::make_shared<const Vocabulary>(Vocabulary::Load(looptest::DefaultVocabularyPath()));
    LoopDetectorOptions o;
    o.temporal_window_keyframes = 30;  // ids are frame indices: 88 m
    LoopDetector detector(o, vocabulary, street.Pinhole());
    LoopDetector sourced(o, vocabulary, street.Pinhole());
    std::map<int, KeyframeFeatures> features;
    sourced.SetFeatureSource(
        [&](KeyframeId id) {
          ++r.source_calls;
          return features.at(static_cast<int>(id.value()));
        },
        4);
    for (int i : KeyframeFrames()) {
      const auto t0 = std::chrono::steady_clock::now();
      const KeyframeFeatures kf = street.Keyframe(r.path[static_cast<std::size_t>(i)].T_w_c,
                                                  static_cast<std::uint64_t>(i) + 1);
      r.render_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      r.loops[i] = detector.Process(KeyframeId(i), kf);
      r.loops_sourced[i] = sourced.Process(KeyframeId(i), kf);
      features[i] = kf;
      r.processed.push_back(i);
    }
    r.stats = detector.stats();
    r.memory_bytes = detector.MemoryBytes();
    r.memory_bytes_sourced = sourced.MemoryBytes();
    r.database_bytes = sourced.database().MemoryBytes();
    r.candidates_sourced = sourced.stats().candidates;
    EXPECT_THROW(sourced.SetFeatureSource({}), std::logic_error);
    return r;
  }();
  return run;
}

Pose TrueRelative(const LoopRun& r, const LoopCandidate& loop) {
  return r.path[static_cast<std::size_t>(loop.match.value())].T_w_c.inverse() *
         r.path[static_cast<std::size_t>(loop.query.value())].T_w_c;
}

TEST(LoopDetector, EveryAcceptedLoopIsARevisitAndNoneOnTheOpenStretch) {
  const LoopRun& r = LoopRunResult();
  int accepted = 0, true_loops = 0;
  for (const auto& [frame, loop] : r.loops) {
    if (!loop) continue;
    ++accepted;
    const Pose T = TrueRelative(r, *loop);
    const bool revisit = T.translation().norm() < 10.0 && loop->query.value() >= 377;
    true_loops += revisit;
    EXPECT_TRUE(revisit) << "false loop " << loop->query << " -> " << loop->match << " ("
                         << T.translation().norm() << " m apart)";
    EXPECT_GE(frame, 377) << "loop on the first pass or the open stretch";
  }
  const double precision = accepted > 0 ? static_cast<double>(true_loops) / accepted : 1.0;
  RecordProperty("precision", std::to_string(precision));
  const double q = static_cast<double>(std::max(1L, r.stats.queries));
  std::printf(
      "loop detector: %d accepted, precision %.3f; stats: queries %ld, candidates %ld, "
      "accepted %ld, rejected %ld (matches %ld, ransac %ld, inliers %ld), no candidate "
      "%ld; per query %.1f ms wall, %.1f ms thread CPU (verification %.1f); rendering "
      "%.1f s\n",
      accepted, precision, r.stats.queries, r.stats.candidates, r.stats.accepted, r.stats.rejected,
      r.stats.rejected_matches, r.stats.rejected_ransac, r.stats.rejected_inliers,
      r.stats.no_candidate, r.stats.query_ms_total / q, r.stats.query_cpu_ms_total / q,
      r.stats.verify_cpu_ms_total / q, r.render_s);
  EXPECT_EQ(r.stats.accepted, accepted);
  EXPECT_EQ(r.stats.rejected,
            r.stats.rejected_matches + r.stats.rejected_ransac + r.stats.rejected_inliers);
  EXPECT_EQ(r.stats.candidates, r.stats.accepted + r.stats.rejected);
  EXPECT_EQ(r.stats.queries, static_cast<long>(r.processed.size()));
}

// Reading candidates' features from a source (the keyframe store in `dualgrid run`) finds the
// same loops with the same poses, fetches only candidates, and keeps only the database.
TEST(LoopDetector, AFeatureSourceGivesTheSameLoopsWithoutKeepingTheFeatures) {
  const LoopRun& r = LoopRunResult();
  ASSERT_EQ(r.loops_sourced.size(), r.loops.size());
  int loops = 0;
  for (const auto& [frame, loop] : r.loops) {
    const auto& other = r.loops_sourced.at(frame);
    ASSERT_EQ(loop.has_value(), other.has_value()) << frame;
    if (!loop) continue;
    ++loops;
    EXPECT_EQ(loop->match, other->match) << frame;
    EXPECT_EQ(loop->inliers, other->inliers) << frame;
    EXPECT_EQ(loop->matches, other->matches) << frame;
    EXPECT_TRUE(loop->T_match_query.isApprox(other->T_match_query, 1e-12)) << frame;
  }
  EXPECT_GT(loops, 0);
  EXPECT_EQ(r.candidates_sourced, r.stats.candidates);
  EXPECT_GE(r.source_calls, 1);
  EXPECT_LE(r.source_calls, r.stats.candidates);  // one fetch per candidate at most
  // Beyond the database, the default keeps every keyframe's verification data, the sourced one
  // that of at most 4 (the cache).
  std::printf("loop detector memory: %zu bytes, with a feature source %zu bytes (database %zu)\n",
              r.memory_bytes, r.memory_bytes_sourced, r.database_bytes);
  const double per_keyframe = static_cast<double>(r.memory_bytes - r.database_bytes) /
                              static_cast<double>(r.processed.size());
  EXPECT_GT(per_keyframe, 10e3);  // ~1000 stored points of 60 bytes
  EXPECT_LE(static_cast<double>(r.memory_bytes_sourced - r.database_bytes),
            4.5 * per_keyframe + 1024.0);
}

TEST(LoopDetector, RevisitKeyframesAreDetected) {
  const LoopRun& r = LoopRunResult();
  int revisits = 0, detected = 0;
  for (int i = 377; i < 377 + SegmentLength(); ++i) {
    ++revisits;
    const auto& loop = r.loops.at(i);
    if (loop && TrueRelative(r, *loop).translation().norm() < 10.0) ++detected;
  }
  const double recall = static_cast<double>(detected) / revisits;
  RecordProperty("recall", std::to_string(recall));
  std::printf("loop detector: recall %d / %d = %.3f\n", detected, revisits, recall);
  EXPECT_GE(recall, 0.8);
}

TEST(LoopDetector, VerifiedRelativePoseMatchesGroundTruth) {
  const LoopRun& r = LoopRunResult();
  std::vector<double> t_err, r_err;
  for (const auto& [frame, loop] : r.loops) {
    if (!loop) continue;
    const Pose truth = TrueRelative(r, *loop);
    t_err.push_back(looptest::TranslationErrorM(loop->T_match_query, truth));
    r_err.push_back(looptest::RotationErrorDeg(loop->T_match_query, truth));
    EXPECT_GE(loop->inliers, 30);
    EXPECT_EQ(loop->matches.size(), static_cast<std::size_t>(loop->inliers));
  }
  ASSERT_FALSE(t_err.empty());
  std::sort(t_err.begin(), t_err.end());
  std::sort(r_err.begin(), r_err.end());
  const double t_med = t_err[t_err.size() / 2], r_med = r_err[r_err.size() / 2];
  RecordProperty("translation_error_median_m", std::to_string(t_med));
  RecordProperty("translation_error_max_m", std::to_string(t_err.back()));
  RecordProperty("rotation_error_median_deg", std::to_string(r_med));
  RecordProperty("rotation_error_max_deg", std::to_string(r_err.back()));
  std::printf(
      "loop detector: relative pose error over %zu loops: translation median %.4f m, "
      "max %.4f m; rotation median %.4f deg, max %.4f deg\n",
      t_err.size(), t_med, t_err.back(), r_med, r_err.back());
  EXPECT_LT(t_med, 0.05);
  EXPECT_LT(t_err.back(), 0.2);
  EXPECT_LT(r_med, 0.1);
  EXPECT_LT(r_err.back(), 0.5);
}

// The whole chain on a rendered sequence: the Tracker's keyframes (KeyframeFeatures filled by
// Track) into the detector. Opt-in, since rendering and tracking 420 frames takes minutes:
//   dualgrid synth --scene street --frames 420 --trajectory loop --format kitti
//     --image-noise 2 --no-mesh --out /tmp/street_loop   (one line)
//   DG_LOOP_SEQUENCE=/tmp/street_loop dg_tracking_tests --gtest_filter=LoopDetector.Tracker*
// (DG_LOOP_NODE_LEVEL=n sets LoopDetectorOptions::match_node_level.)
// A keyframe should close a loop when an older keyframe outside the temporal window is within
// 5 m and 30 degrees of it (ground truth); an accepted loop is true when within 10 m.
TEST(LoopDetector, TrackerKeyframesOnARenderedLoopSequence) {
  const char* sequence = std::getenv("DG_LOOP_SEQUENCE");
  if (sequence == nullptr) GTEST_SKIP() << "set DG_LOOP_SEQUENCE to a rendered street loop";
  const auto reader = OpenDataset(sequence);
  const Trajectory gt = *reader->Poses();
  Tracker tracker(TrackerOptions(), reader->Info().camera, reader->Info().stereo);
  const Camera& cam = reader->Info().camera;
  auto vocabulary =
      std::make_shared<const Vocabulary>(Vocabulary::Load(looptest::DefaultVocabularyPath()));
  LoopDetectorOptions options;
  if (const char* level = std::getenv("DG_LOOP_NODE_LEVEL"))
    options.match_node_level = std::atoi(level);
  LoopDetector detector(options, vocabulary,
                        {cam.fx, cam.fy, cam.cx, cam.cy, reader->Info().stereo->baseline_m});
  std::vector<std::size_t> kf_frame;  // frame index per keyframe id
  int should = 0, detected = 0, accepted = 0, correct = 0, lost = 0, features_ok = 0;
  std::vector<double> t_err, r_err, true_ratio, false_ratio;
  for (std::size_t i = 0; i < reader->Size(); ++i) {
    const TrackingResult tr = tracker.Track(reader->Read(i));
    lost += tr.status == TrackingStatus::kLost;
    if (!tr.is_keyframe) continue;
    const KeyframeFeatures& f = tr.keyframe_features;
    features_ok += f.size() > 0 && f.points_c.size() == f.size() &&
                   f.landmarks.size() == f.size() &&
                   f.descriptors.rows == static_cast<int>(f.size());
    ASSERT_EQ(tr.keyframe.value(), static_cast<std::int64_t>(kf_frame.size()));
    kf_frame.push_back(i);
    const Pose& T_w_q = gt[i].T_w_c;
    bool expected = false;
    for (std::int64_t m = 0; m + options.temporal_window_keyframes < tr.keyframe.value(); ++m) {
      const Pose T = gt[kf_frame[static_cast<std::size_t>(m)]].T_w_c.inverse() * T_w_q;
      if (T.translation().norm() < 5.0 && RotationAngleRad(T) < 30.0 * M_PI / 180.0)
        expected = true;
    }
    should += expected;
    {
      // Score of each database candidate relative to the best of the 3 previous keyframes, split
      // by ground truth (what min_score_ratio separates).
      const BowVector bow = vocabulary->Transform(f.descriptors);
      double reference = 0.0;
      for (std::int64_t k = tr.keyframe.value() - 1; k >= 0 && k >= tr.keyframe.value() - 3; --k)
        reference = std::max(reference, BowScore(bow, *detector.database().Find(KeyframeId(k))));
      const std::int64_t newest = tr.keyframe.value() - options.temporal_window_keyframes - 1;
      if (newest >= 0 && reference > 0.0) {
        for (const PlaceMatch& m : detector.database().Query(bow, 3, KeyframeId(newest))) {
          const Pose T =
              gt[kf_frame[static_cast<std::size_t>(m.keyframe.value())]].T_w_c.inverse() * T_w_q;
          (T.translation().norm() < 10.0 ? true_ratio : false_ratio).push_back(m.score / reference);
        }
      }
    }
    const auto loop = detector.Process(tr.keyframe, f);
    if (!loop) continue;
    ++accepted;
    const Pose truth =
        gt[kf_frame[static_cast<std::size_t>(loop->match.value())]].T_w_c.inverse() * T_w_q;
    const bool ok = truth.translation().norm() < 10.0;
    correct += ok;
    detected += ok && expected;
    EXPECT_TRUE(ok) << "false loop: keyframe " << loop->query << " (frame " << i << ") -> "
                    << loop->match << ", " << truth.translation().norm() << " m apart";
    t_err.push_back(looptest::TranslationErrorM(loop->T_match_query, truth));
    r_err.push_back(looptest::RotationErrorDeg(loop->T_match_query, truth));
  }
  const LoopDetectorStats& st = detector.stats();
  const double q = static_cast<double>(std::max(1L, st.queries));
  std::sort(t_err.begin(), t_err.end());
  std::sort(r_err.begin(), r_err.end());
  std::printf(
      "tracker + loop detector: %zu keyframes over %zu frames (%d lost); revisit keyframes "
      "%d, detected %d (recall %.3f); accepted %d, correct %d; candidates %ld, rejected "
      "%ld (matches %ld, ransac %ld, inliers %ld); per query %.1f ms wall, %.1f ms CPU "
      "(verification %.1f); pose error median %.4f m / %.4f deg, max %.4f m / %.4f deg\n",
      kf_frame.size(), reader->Size(), lost, should, detected,
      should > 0 ? static_cast<double>(detected) / should : 0.0, accepted, correct, st.candidates,
      st.rejected, st.rejected_matches, st.rejected_ransac, st.rejected_inliers,
      st.query_ms_total / q, st.query_cpu_ms_total / q, st.verify_cpu_ms_total / q,
      t_err.empty() ? 0.0 : t_err[t_err.size() / 2], r_err.empty() ? 0.0 : r_err[r_err.size() / 2],
      t_err.empty() ? 0.0 : t_err.back(), r_err.empty() ? 0.0 : r_err.back());
  std::sort(true_ratio.begin(), true_ratio.end());
  std::sort(false_ratio.begin(), false_ratio.end());
  auto quantile = [](const std::vector<double>& v, double q) {
    return v.empty() ? 0.0 : v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
  };
  std::printf(
      "score / best-neighbour score of the top-3 candidates: true %zu (min %.3f, p10 %.3f, "
      "median %.3f), false %zu (median %.3f, p90 %.3f, p99 %.3f, max %.3f)\n",
      true_ratio.size(), quantile(true_ratio, 0.0), quantile(true_ratio, 0.1),
      quantile(true_ratio, 0.5), false_ratio.size(), quantile(false_ratio, 0.5),
      quantile(false_ratio, 0.9), quantile(false_ratio, 0.99), quantile(false_ratio, 1.0));
  EXPECT_EQ(features_ok, static_cast<int>(kf_frame.size()));
  EXPECT_EQ(correct, accepted);
  ASSERT_GT(should, 0);
  EXPECT_GE(static_cast<double>(detected) / should, 0.8);
}

TEST(LoopDetector, OptionsCheckNamesTheKey) {
  LoopDetectorOptions o;
  o.min_inliers = 2;
  EXPECT_NE(dg::test::InputErrorMessage([&] { o.Check(); }).find("loop.min_inliers"),
            std::string::npos);
  o = LoopDetectorOptions();
  o.match_ratio = 0.0;
  EXPECT_NE(dg::test::InputErrorMessage([&] { o.Check(); }).find("loop.match_ratio"),
            std::string::npos);
  EXPECT_NE(dg::test::InputErrorMessage([] {
              LoopDetector d(LoopDetectorOptions(), nullptr, PinholeParams{});
            }).find("vocabulary"),
            std::string::npos);
}

// The real path of KITTI 00 (../shared/data/kitti-gt-poses, ground truth) driven through the
// synthetic street: its first revisit, frames 1566.. back over frames 126.. (the car passes the
// same place 1 440 frames later, 0.9-5 m apart, same heading). Keyframes every second frame:
// the first pass (120..138), a stretch that revisits nothing (600..618) and the revisit
// (1566..1584). Every accepted loop must be that revisit, most revisit keyframes must find it,
// and the verified relative pose must be the true one.
TEST(LoopDetectorRealPath, KittiZeroZeroRevisitThroughTheStreet) {
  DG_REQUIRE_DATA(poses, "kitti-gt-poses/00.txt");
  const Trajectory path = synth::KittiToStreetWorld(ReadTrajectory(poses));
  ASSERT_EQ(path.size(), 4541u);
  const looptest::SyntheticStreet street(path, 1);
  auto vocabulary =
      std::make_shared<const Vocabulary>(Vocabulary::Load(looptest::DefaultVocabularyPath()));
  LoopDetectorOptions o;
  o.temporal_window_keyframes = 30;  // ids are frame indices
  LoopDetector detector(o, vocabulary, street.Pinhole());
  constexpr int kRevisitStart = 1566;
  std::vector<int> frames;
  for (const int start : {120, 600, kRevisitStart}) {
    for (int k = 0; k < 10; ++k) frames.push_back(start + 2 * k);
  }
  int accepted = 0, found = 0;
  std::vector<double> t_err, r_err;
  for (const int i : frames) {
    const auto loop =
        detector.Process(KeyframeId(i), street.Keyframe(path[static_cast<std::size_t>(i)].T_w_c,
                                                        static_cast<std::uint64_t>(i) + 1));
    if (!loop) continue;
    ++accepted;
    const Pose truth = path[static_cast<std::size_t>(loop->match.value())].T_w_c.inverse() *
                       path[static_cast<std::size_t>(loop->query.value())].T_w_c;
    const bool revisit = i >= kRevisitStart && truth.translation().norm() < 10.0;
    EXPECT_TRUE(revisit) << "false loop " << loop->query << " -> " << loop->match << " ("
                         << truth.translation().norm() << " m apart)";
    if (!revisit) continue;
    ++found;
    t_err.push_back(looptest::TranslationErrorM(loop->T_match_query, truth));
    r_err.push_back(looptest::RotationErrorDeg(loop->T_match_query, truth));
  }
  std::sort(t_err.begin(), t_err.end());
  std::sort(r_err.begin(), r_err.end());
  std::printf(
      "loop detector, KITTI 00 path: %d accepted, %d of 10 revisit keyframes found; "
      "relative pose error median %.3f m / %.3f deg, max %.3f m\n",
      accepted, found, t_err.empty() ? -1.0 : t_err[t_err.size() / 2],
      r_err.empty() ? -1.0 : r_err[r_err.size() / 2], t_err.empty() ? -1.0 : t_err.back());
  EXPECT_GE(found, 6);
  ASSERT_FALSE(t_err.empty());
  EXPECT_LT(t_err[t_err.size() / 2], 0.05);
  EXPECT_LT(t_err.back(), 0.2);
  EXPECT_LT(r_err[r_err.size() / 2], 0.1);
  EXPECT_EQ(detector.stats().accepted, accepted);
}

}  // namespace
}  // namespace dg::tracking
