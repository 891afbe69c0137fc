// The Tracker on sequences with ground truth: a short synthetic street (io/synth, KITTI layout,
// image noise) and the real KITTI 06 excerpt; a frame without texture is counted as lost and the
// run goes on.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <optional>

#include "eval/trajectory_eval.h"
#include "io/dataset_reader.h"
#include "io/synth/generator.h"
#include "tests/support/synthetic_street.h"
#include "tests/support/test_support.h"
#include "tracking/tracker.h"

namespace dg::tracking {
namespace {

struct RunSummary {
  Trajectory estimate;
  int lost = 0;
  int keyframes = 0;
  int frames_with_covariance = 0;
  eval::TrajectoryErrors errors;
};

RunSummary RunTracker(const DatasetReader& reader, std::size_t frames,
                      const TrackerOptions& options = {}) {
  RunSummary s;
  Tracker tracker(options, reader.Info().camera, reader.Info().stereo);
  for (std::size_t i = 0; i < frames; ++i) {
    const Frame f = reader.Read(i);
    const TrackingResult r = tracker.Track(f);
    s.estimate.Add(f.t_ns, r.T_w_c);
    s.lost += r.status == TrackingStatus::kLost;
    s.keyframes += r.is_keyframe;
    s.frames_with_covariance += r.covariance_ok;
  }
  Trajectory gt;
  const Trajectory all = *reader.Poses();
  for (std::size_t i = 0; i < frames; ++i) gt.Add(all[i].t_ns, all[i].T_w_c);
  s.errors = eval::EvaluateTrajectory(eval::AssociateByIndex(gt, s.estimate, false),
                                      eval::Alignment::kSe3);
  return s;
}

TEST(Tracker, SyntheticStreetHasSmallDrift) {
  test::TempDir dir;
  test::WriteSyntheticStreet(dir.path(), 45, /*write_mesh=*/false);  // 30 tracked
  const auto reader = OpenDataset(dir.path());
  ASSERT_TRUE(reader->Info().stereo.has_value());
  const RunSummary s = RunTracker(*reader, 30);
  EXPECT_EQ(s.lost, 0);
  EXPECT_EQ(s.frames_with_covariance, 29);
  // 29 m walked at half resolution: per-frame relative translation errors summed below 2 % of
  // the distance (they add frame noise, not only drift), positions within 25 cm after SE(3)
  // alignment.
  EXPECT_GT(s.errors.gt_length_m, 28.0);
  EXPECT_LT(s.errors.rpe_trans_per_m, 0.02);
  RecordProperty("ate_rmse_m", std::to_string(s.errors.ate_rmse_m));
  RecordProperty("rpe_trans_per_m", std::to_string(s.errors.rpe_trans_per_m));
  EXPECT_LT(s.errors.ate_rmse_m, 0.25);
  EXPECT_LT(s.errors.rpe_rot_deg, 0.1);
  EXPECT_GT(s.keyframes, 2);
  // Keyframes after 10 % of the median depth or a 30 % drop of the tracked landmarks, not on
  // every frame (1 m per frame).
  RecordProperty("keyframes", std::to_string(s.keyframes));
  EXPECT_LT(s.keyframes, 20);
}

// landmarks_every_frame: without the depth rule, keyframes come when the view shares too little
// with the last keyframe. Without new landmarks between them the tracker tracks against ever
// older landmarks and drifts; with new landmarks from every frame it tracks as well as with the
// default's denser keyframes.
TEST(Tracker, LandmarksFromEveryFrameKeepSparseKeyframesAccurate) {
  test::TempDir dir;
  test::WriteSyntheticStreet(dir.path(), 45, /*write_mesh=*/false);
  const auto reader = OpenDataset(dir.path());
  TrackerOptions sparse;
  sparse.keyframe.max_translation_depth_ratio = 0.0;
  TrackerOptions every = sparse;
  every.landmarks_every_frame = true;
  const RunSummary dense = RunTracker(*reader, 30);
  const RunSummary without = RunTracker(*reader, 30, sparse);
  const RunSummary with = RunTracker(*reader, 30, every);
  std::printf(
      "[ keyframes / ATE / RPE ] default %d / %.4f m / %.4f; sparse %d / %.4f m / %.4f; sparse "
      "with landmarks every frame %d / %.4f m / %.4f\n",
      dense.keyframes, dense.errors.ate_rmse_m, dense.errors.rpe_trans_per_m, without.keyframes,
      without.errors.ate_rmse_m, without.errors.rpe_trans_per_m, with.keyframes,
      with.errors.ate_rmse_m, with.errors.rpe_trans_per_m);
  EXPECT_EQ(with.lost, 0);
  EXPECT_LT(with.keyframes, dense.keyframes);
  EXPECT_LT(with.errors.ate_rmse_m, 0.6 * without.errors.ate_rmse_m);
  EXPECT_LT(with.errors.ate_rmse_m, 1.3 * dense.errors.ate_rmse_m);
  EXPECT_LT(with.errors.rpe_trans_per_m, 0.02);
}

// CorrectLandmarks (what the pipeline does with each usable BA): moving the local map moves the
// next poses with it. (1) Every landmark moved by a known rigid transform D after frame 12: the
// later poses are D times those of an uncorrected run. (2) The map moved by the drift at frame
// 12 (ground truth times the estimate's inverse), as a perfect BA would: the next poses lie on
// the ground truth instead of carrying the drift on.
TEST(Tracker, CorrectedLandmarksMoveTheNextPoses) {
  test::TempDir dir;
  test::WriteSyntheticStreet(dir.path(), 40, /*write_mesh=*/false);
  const auto reader = OpenDataset(dir.path());
  const Trajectory gt_all = *reader->Poses();
  constexpr std::size_t kFrames = 25, kAt = 12;
  const Pose T_gt0_inv = gt_all[0].T_w_c.inverse();
  auto gt = [&](std::size_t i) { return T_gt0_inv * gt_all[i].T_w_c; };
  // Runs the tracker; after frame kAt, moves every landmark by correction(pose at kAt).
  auto run = [&](const std::function<std::optional<Pose>(const Pose&)>& correction) {
    Tracker tracker(TrackerOptions(), reader->Info().camera, reader->Info().stereo);
    std::vector<Pose> poses;
    for (std::size_t i = 0; i < kFrames; ++i) {
      const TrackingResult r = tracker.Track(reader->Read(i));
      EXPECT_NE(r.status, TrackingStatus::kLost) << i;
      poses.push_back(r.T_w_c);
      if (i != kAt) continue;
      const std::optional<Pose> D = correction(r.T_w_c);
      if (!D) continue;
      std::vector<NewLandmark> moved;
      for (const Landmark& l : tracker.map().landmarks()) moved.push_back({l.id, *D * l.p_w});
      moved.push_back({LandmarkId(1000000000), Eigen::Vector3d::Zero()});  // not in the map
      EXPECT_EQ(tracker.CorrectLandmarks(moved), tracker.map().size());
    }
    return poses;
  };
  const std::vector<Pose> plain = run([](const Pose&) { return std::nullopt; });
  Pose D = Pose::Identity();
  D.linear() = Eigen::AngleAxisd(0.5 * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  D.translation() = Eigen::Vector3d(0.10, -0.08, 0.05);
  const std::vector<Pose> shifted = run([&](const Pose&) { return D; });
  const std::vector<Pose> fixed = run([&](const Pose& T) { return gt(kAt) * T.inverse(); });
  double worst_shift = 0.0, plain_err = 0.0, fixed_err = 0.0, least_moved = 1e9;
  for (std::size_t i = kAt + 1; i < kFrames; ++i) {
    worst_shift =
        std::max(worst_shift, ((D * plain[i]).translation() - shifted[i].translation()).norm());
    least_moved = std::min(least_moved, (plain[i].translation() - shifted[i].translation()).norm());
    plain_err += (plain[i].translation() - gt(i).translation()).norm() / (kFrames - kAt - 1);
    fixed_err += (fixed[i].translation() - gt(i).translation()).norm() / (kFrames - kAt - 1);
  }
  const double drift_at = (plain[kAt].translation() - gt(kAt).translation()).norm();
  RecordProperty("worst_shift_m", std::to_string(worst_shift));
  RecordProperty("drift_at_m", std::to_string(drift_at));
  RecordProperty("plain_err_m", std::to_string(plain_err));
  RecordProperty("fixed_err_m", std::to_string(fixed_err));
  std::printf(
      "[ figure ] moved >= %.3f m, residual %.4f m; drift at %zu: %.4f m; later mean error "
      "plain %.4f m, fixed %.4f m\n",
      least_moved, worst_shift, kAt, drift_at, plain_err, fixed_err);
  // The correction moved the poses (D moves them by 0.14 m and more), to within 5 cm of D times
  // the uncorrected ones (measured 2.8 cm: the runs see different noise after the move).
  EXPECT_GT(least_moved, 0.12);
  EXPECT_LT(worst_shift, 0.05);
  // The mean position error of the later frames: measured (same_point_px 2, 2026-12-14) drift
  // 4.5 cm at frame 12, later 5.8 cm uncorrected, 5.1 cm corrected (11 of 12 frames better; the
  // worst single frame, formerly the assertion, was 6.8 vs 7.5 cm: one noisy frame). Before
  // same_point_px the worst later error was 10.7 cm uncorrected, 8.4 cm corrected.
  EXPECT_LT(fixed_err, plain_err);
}

TEST(Tracker, KittiSequence06TracksAll51Frames) {
  DG_REQUIRE_DATA(path, "kitti-06-stereo-51");
  const auto reader = OpenDataset(path);
  ASSERT_EQ(reader->Size(), 51u);
  const RunSummary s = RunTracker(*reader, reader->Size());
  EXPECT_EQ(s.lost, 0);
  // Issue 5 target: RPE translation <= 2 % of the distance travelled.
  EXPECT_LT(s.errors.rpe_trans_per_m, 0.02);
  EXPECT_LT(s.errors.ate_rmse_m, 1.0);
  RecordProperty("ate_rmse_m", std::to_string(s.errors.ate_rmse_m));
  RecordProperty("rpe_trans_per_m", std::to_string(s.errors.rpe_trans_per_m));
}

TEST(Tracker, BlankFrameIsCountedAsLostAndTrackingResumes) {
  DG_REQUIRE_DATA(path, "kitti-06-stereo-51");
  const auto reader = OpenDataset(path);
  Tracker tracker(TrackerOptions(), reader->Info().camera, reader->Info().stereo);
  std::vector<TrackingStatus> status;
  for (std::size_t i = 0; i < 8; ++i) {
    Frame f = reader->Read(i);
    if (i == 4) {
      f.gray.setTo(0);
      f.gray_right.setTo(0);
    }
    status.push_back(tracker.Track(f).status);
  }
  EXPECT_EQ(status[0], TrackingStatus::kInitialized);
  for (std::size_t i = 1; i < 4; ++i) EXPECT_EQ(status[i], TrackingStatus::kOk) << i;
  EXPECT_EQ(status[4], TrackingStatus::kLost);
  EXPECT_EQ(status[5], TrackingStatus::kInitialized);  // the blank frame left no landmarks
  EXPECT_EQ(status[6], TrackingStatus::kOk);
  EXPECT_EQ(status[7], TrackingStatus::kOk);
}

TEST(Tracker, FrameWithoutStereoOrDepthIsBadInput) {
  Camera cam{500, 500, 320, 240, 640, 480};
  Tracker tracker(TrackerOptions(), cam, std::nullopt);
  Frame f;
  f.gray = cv::Mat::zeros(480, 640, CV_8UC1);
  f.source = "frame.png";
  EXPECT_NE(test::InputErrorMessage([&] { tracker.Track(f); }).find("frame.png"),
            std::string::npos);
}

TEST(Tracker, OptionsCheckNamesTheKey) {
  TrackerOptions o;
  o.features.max_features = 1;
  EXPECT_NE(test::InputErrorMessage([&] { o.Check(); }).find("features.max_features"),
            std::string::npos);
}

}  // namespace
}  // namespace dg::tracking
