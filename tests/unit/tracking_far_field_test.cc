// Far-field stereo (docs/tracking.md "Far-field stereo"). A rig whose disparities are all off by
// the same fraction of a pixel makes the visual odometry's steps too long or too short, the more
// so the farther the points: the test street seen through a right image shifted along the rows
// shows it, `stereo.disparity_offset_px` removes it, and EstimateDisparityOffset measures the
// shift from the tracks and the true poses. DG_FAR_DUMP=DIR with DG_FAR_SEQUENCE=DIR (KITTI
// layout with poses.txt) writes every stereo observation of a tracker run for offline analysis.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "eval/trajectory_eval.h"
#include "io/dataset_reader.h"
#include "tests/support/synthetic_street.h"
#include "tests/support/test_support.h"
#include "tracking/disparity_offset.h"
#include "tracking/tracker.h"

namespace dg::tracking {
namespace {

using Tracks = std::unordered_map<std::int64_t, std::vector<TrackObservation>>;

// Adds the observations of one tracking result: the inliers, and on keyframes the stereo point
// that created each new landmark.
void AddObservations(const TrackingResult& r, std::int64_t frame, double fb, Tracks* tracks) {
  for (const Observation& o : r.observations)
    (*tracks)[o.landmark.value()].push_back({frame, o.u, o.v, o.u_right});
  if (!r.is_keyframe) return;
  std::unordered_set<std::int64_t> created;
  for (const NewLandmark& n : r.new_landmarks) created.insert(n.id.value());
  const KeyframeFeatures& kf = r.keyframe_features;
  for (std::size_t k = 0; k < kf.landmarks.size(); ++k) {
    if (!kf.landmarks[k].valid() || !created.count(kf.landmarks[k].value())) continue;
    if (!std::isfinite(kf.points_c[k].z())) continue;
    const cv::Point2f& pt = kf.keypoints[k].pt;
    (*tracks)[kf.landmarks[k].value()].push_back(
        {frame, pt.x, pt.y, pt.x - fb / kf.points_c[k].z()});
  }
}

optimization::PinholeParams Pinhole(const DatasetInfo& info) {
  return {info.camera.fx, info.camera.fy, info.camera.cx, info.camera.cy, info.stereo->baseline_m};
}

// --- EstimateDisparityOffset on exact geometry ---------------------------------------------

// Points 8-120 m ahead of a camera driving 1 m per frame along z (a slight curve), seen in 8
// frames; left pixels with 0.5 px noise, disparities with 0.3 px noise plus `offset_px`.
Tracks SyntheticTracks(double offset_px, const optimization::PinholeParams& cam,
                       std::vector<Pose>* T_w_c) {
  std::mt19937 rng(7);
  std::normal_distribution<double> pixel(0.0, 0.5), disparity(0.0, 0.3);
  std::uniform_real_distribution<double> x(-30.0, 30.0), y(-3.0, 2.0), z(8.0, 120.0);
  T_w_c->clear();
  for (int f = 0; f < 20; ++f) {
    Pose T = Pose::Identity();
    T.linear() = Eigen::AngleAxisd(0.01 * f, Eigen::Vector3d::UnitY()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(0.02 * f * f, 0.0, 1.0 * f);
    T_w_c->push_back(T);
  }
  Tracks tracks;
  for (int id = 0; id < 600; ++id) {
    const int first = id % 12;
    const Eigen::Vector3d p_w =
        (*T_w_c)[static_cast<std::size_t>(first)] * Eigen::Vector3d(x(rng), y(rng), z(rng));
    for (int f = first; f < first + 8; ++f) {
      const Eigen::Vector3d p = (*T_w_c)[static_cast<std::size_t>(f)].inverse() * p_w;
      if (p.z() < 2.0) continue;
      const double u = cam.fx * p.x() / p.z() + cam.cx + pixel(rng);
      const double v = cam.fy * p.y() / p.z() + cam.cy + pixel(rng);
      const double d = cam.fx * cam.baseline_m / p.z() + offset_px + disparity(rng);
      tracks[id].push_back({f, u, v, u - d});
    }
  }
  return tracks;
}

TEST(DisparityOffset, RecoversAKnownOffsetFromExactPoses) {
  const optimization::PinholeParams cam{718.856, 718.856, 607.19, 185.22, 0.537};
  std::vector<Pose> poses;
  for (const double offset : {0.0, -0.8, 0.4}) {
    const DisparityOffsetEstimate e =
        EstimateDisparityOffset(SyntheticTracks(offset, cam, &poses), poses, cam, {});
    ASSERT_TRUE(e.ok);
    EXPECT_GT(e.samples, 1000u);
    // Thousands of samples of 0.3 px disparity noise: the mean within a few hundredths.
    EXPECT_NEAR(e.offset_px, offset, 0.03) << offset;
    EXPECT_NEAR(e.line_offset_px, offset, 0.06) << offset;
    EXPECT_NEAR(e.line_slope, 1.0, 0.01) << offset;
  }
}

TEST(DisparityOffset, FewTracksGiveNoEstimate) {
  const optimization::PinholeParams cam{718.856, 718.856, 607.19, 185.22, 0.537};
  std::vector<Pose> poses;
  Tracks tracks = SyntheticTracks(0.0, cam, &poses);
  Tracks few;
  for (int id = 0; id < 3; ++id) few[id] = tracks[id];
  EXPECT_FALSE(EstimateDisparityOffset(few, poses, cam, {}).ok);
  // Frames without a pose are ignored, not read out of range.
  poses.resize(2);
  EXPECT_FALSE(EstimateDisparityOffset(tracks, poses, cam, {}).ok);
  DisparityOffsetOptions bad;
  bad.min_track_frames = 1;
  EXPECT_NE(test::InputErrorMessage([&] {
              EstimateDisparityOffset(tracks, poses, cam, bad);
            }).find("disparity_offset.min_track_frames"),
            std::string::npos);
}

// --- The tracker on the test street with a shifted right image ------------------------------

struct ShiftedRun {
  double ratio_median = 0.0;  ///< per-frame |t_est| / |t_true|
  double length_ratio = 0.0;  ///< path length estimated / true
  double ate_rmse_m = 0.0;    ///< after SE(3) alignment
  double rpe_trans_m = 0.0;   ///< per frame
  DisparityOffsetEstimate estimate;
};

// Tracks `frames` frames; the right image moved by `shift_px` along the rows first (content to
// the right: every disparity smaller by shift_px).
ShiftedRun RunShifted(const DatasetReader& reader, std::size_t frames, double shift_px,
                      const TrackerOptions& options) {
  const DatasetInfo& info = reader.Info();
  Tracker tracker(options, info.camera, info.stereo);
  const double fb = info.camera.fx * info.stereo->baseline_m;
  std::vector<Pose> est, truth;
  Tracks tracks;
  for (std::size_t i = 0; i < frames; ++i) {
    Frame f = reader.Read(i);
    if (shift_px != 0.0) {
      const cv::Mat m = (cv::Mat_<double>(2, 3) << 1, 0, shift_px, 0, 1, 0);
      cv::Mat shifted;
      cv::warpAffine(f.gray_right, shifted, m, f.gray_right.size(), cv::INTER_LINEAR,
                     cv::BORDER_REPLICATE);
      f.gray_right = shifted;
    }
    const TrackingResult r = tracker.Track(f);
    EXPECT_NE(r.status, TrackingStatus::kLost) << "frame " << i;
    est.push_back(r.T_w_c);
    truth.push_back(*f.T_w_c);
    AddObservations(r, static_cast<std::int64_t>(i), fb, &tracks);
  }
  ShiftedRun run;
  std::vector<double> ratios;
  double le = 0.0, lt = 0.0;
  for (std::size_t i = 1; i < frames; ++i) {
    const double de = (est[i].translation() - est[i - 1].translation()).norm();
    const double dt = (truth[i].translation() - truth[i - 1].translation()).norm();
    ratios.push_back(de / dt);
    le += de;
    lt += dt;
  }
  std::nth_element(ratios.begin(), ratios.begin() + static_cast<std::ptrdiff_t>(ratios.size() / 2),
                   ratios.end());
  run.ratio_median = ratios[ratios.size() / 2];
  run.length_ratio = le / lt;
  run.estimate = EstimateDisparityOffset(tracks, truth, Pinhole(info), {});
  Trajectory te, tt;
  for (std::size_t i = 0; i < frames; ++i) {
    te.Add(static_cast<TimeNs>(i), est[i]);
    tt.Add(static_cast<TimeNs>(i), truth[i]);
  }
  const eval::TrajectoryErrors errors =
      eval::EvaluateTrajectory(eval::AssociateByIndex(tt, te, false), eval::Alignment::kSe3);
  run.ate_rmse_m = errors.ate_rmse_m;
  run.rpe_trans_m = errors.rpe_trans_m;
  return run;
}

TrackerOptions WithOffset(double disparity_offset_px) {
  TrackerOptions o;
  o.stereo.disparity_offset_px = disparity_offset_px;
  return o;
}

TEST(TrackerFarField, ShiftedRightImageBiasesTheStepsAndTheOffsetRemovesIt) {
  test::TempDir dir;
  test::WriteSyntheticStreet(dir.path(), 30, /*write_mesh=*/false);
  const auto reader = OpenDataset(dir.path());
  ASSERT_TRUE(reader->Info().stereo.has_value());
  constexpr std::size_t kFrames = 16;
  constexpr double kShiftPx = 0.75;  // disparities 0.75 px too small
  const ShiftedRun exact = RunShifted(*reader, kFrames, 0.0, WithOffset(0.0));
  const ShiftedRun biased = RunShifted(*reader, kFrames, kShiftPx, WithOffset(0.0));
  const ShiftedRun corrected = RunShifted(*reader, kFrames, kShiftPx, WithOffset(-kShiftPx));
  std::printf(
      "step ratio median / length ratio / offset estimate: exact %.4f / %.4f / %+.3f px, "
      "shifted %.4f / %.4f / %+.3f px, corrected %.4f / %.4f / %+.3f px\n",
      exact.ratio_median, exact.length_ratio, exact.estimate.offset_px, biased.ratio_median,
      biased.length_ratio, biased.estimate.offset_px, corrected.ratio_median,
      corrected.length_ratio, corrected.estimate.offset_px);
  // The shift makes every step too long (the depths too large, more so far away) ...
  EXPECT_GT(biased.length_ratio, 1.03);
  EXPECT_GT(biased.ratio_median, 1.03);
  // ... the matching correction gives the steps of the unshifted pair back.
  EXPECT_NEAR(corrected.length_ratio, 1.0, 0.01);
  EXPECT_NEAR(corrected.length_ratio, exact.length_ratio, 0.01);
  EXPECT_NEAR(exact.length_ratio, 1.0, 0.01);
  // The estimate against the true poses finds the shift, and nothing on the exact pair or
  // after the correction.
  ASSERT_TRUE(exact.estimate.ok && biased.estimate.ok && corrected.estimate.ok);
  EXPECT_NEAR(biased.estimate.offset_px, -kShiftPx, 0.1);
  EXPECT_NEAR(exact.estimate.offset_px, 0.0, 0.1);
  EXPECT_NEAR(corrected.estimate.offset_px, 0.0, 0.1);
}

// KITTI 01 (highway, frames 0-25): the rig of its calibration measures disparities too small
// (configs/track_kitti_00-02.yaml has the offset), and its close points leave the view within a
// few frames of the curve.
TEST(TrackerFarField, KittiSequence01ScaleAndCloseKeyframes) {
  DG_REQUIRE_DATA(path, "kitti-01-stereo-26");
  const auto reader = OpenDataset(path);
  ASSERT_TRUE(reader->Info().stereo.has_value());
  const std::size_t n = reader->Size();
  TrackerOptions offset_only = WithOffset(-0.85);
  TrackerOptions fixed = offset_only;
  fixed.keyframe.min_tracked_close = 70;
  const ShiftedRun before = RunShifted(*reader, n, 0.0, TrackerOptions{});
  const ShiftedRun offset = RunShifted(*reader, n, 0.0, offset_only);
  const ShiftedRun after = RunShifted(*reader, n, 0.0, fixed);
  std::printf(
      "KITTI 01: step ratio median / ATE / RPE per frame / offset residual: defaults "
      "%.4f / %.3f m / %.3f m / %+.3f px, offset %.4f / %.3f m / %.3f m / %+.3f px, "
      "offset + close keyframes %.4f / %.3f m / %.3f m / %+.3f px\n",
      before.ratio_median, before.ate_rmse_m, before.rpe_trans_m, before.estimate.offset_px,
      offset.ratio_median, offset.ate_rmse_m, offset.rpe_trans_m, offset.estimate.offset_px,
      after.ratio_median, after.ate_rmse_m, after.rpe_trans_m, after.estimate.offset_px);
  // The defaults: every step too long, and the estimate finds the rig's offset.
  EXPECT_GT(before.ratio_median, 1.05);
  EXPECT_GT(before.length_ratio, 1.05);
  ASSERT_TRUE(before.estimate.ok);
  EXPECT_NEAR(before.estimate.offset_px, -0.85, 0.1);
  // The offset and the close-point keyframes: the scale of the ground truth, nothing left to
  // correct.
  EXPECT_NEAR(after.ratio_median, 1.0, 0.02);
  EXPECT_NEAR(after.length_ratio, 1.0, 0.02);
  EXPECT_LT(after.ate_rmse_m, 0.25);
  ASSERT_TRUE(after.estimate.ok);
  EXPECT_NEAR(after.estimate.offset_px, 0.0, 0.1);
  // The close-point keyframes take out the frame-to-frame jumps of the offset alone.
  EXPECT_LT(after.rpe_trans_m, 0.5 * offset.rpe_trans_m);
  EXPECT_LT(after.rpe_trans_m, 0.04);
}

TEST(TrackerFarField, DumpObservations) {
  const char* seq = std::getenv("DG_FAR_SEQUENCE");
  const char* dump = std::getenv("DG_FAR_DUMP");
  if (seq == nullptr || dump == nullptr) GTEST_SKIP() << "DG_FAR_SEQUENCE / DG_FAR_DUMP not set";
  const auto reader = OpenDataset(seq, DatasetOptions{}, std::nullopt);
  TrackerOptions options;
  if (const char* h = std::getenv("DG_FAR_REFINE_HALF"))
    options.stereo.refine_window_half_px = std::atoi(h);
  if (const char* o = std::getenv("DG_FAR_OFFSET"))
    options.stereo.disparity_offset_px = std::atof(o);
  Tracker tracker(options, reader->Info().camera, reader->Info().stereo);
  const double fb = reader->Info().camera.fx * reader->Info().stereo->baseline_m;
  FILE* f = std::fopen((std::string(dump) + "/obs.csv").c_str(), "w");
  FILE* fp = std::fopen((std::string(dump) + "/est.txt").c_str(), "w");
  ASSERT_NE(f, nullptr);
  ASSERT_NE(fp, nullptr);
  std::fprintf(f, "frame,landmark,u,v,u_right\n");
  for (std::size_t i = 0; i < reader->Size(); ++i) {
    const TrackingResult r = tracker.Track(reader->Read(i));
    Tracks tracks;
    AddObservations(r, static_cast<std::int64_t>(i), fb, &tracks);
    for (const auto& [id, obs] : tracks)
      for (const TrackObservation& o : obs)
        std::fprintf(f, "%zu,%lld,%.4f,%.4f,%.4f\n", i, static_cast<long long>(id), o.u, o.v,
                     o.u_right);
    const Eigen::Matrix<double, 3, 4> m = r.T_w_c.matrix().topRows<3>();
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 4; ++b)
        std::fprintf(fp, "%.9g%c", m(a, b), a == 2 && b == 3 ? '\n' : ' ');
  }
  std::fclose(f);
  std::fclose(fp);
}

}  // namespace
}  // namespace dg::tracking
