// The Tracker on sequences with ground truth: a short synthetic street (io/synth, KITTI layout,
// image noise) and the real KITTI 06 excerpt; a frame without texture is counted as lost and the
// run goes on.

#include <gtest/gtest.h>

#include <cmath>

#include "eval/trajectory_eval.h"
#include "io/dataset_reader.h"
#include "io/synth/generator.h"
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
  synth::SynthOptions so;
  so.scene = synth::SceneKind::kStreet;
  so.trajectory = "walk";
  // Half KITTI resolution keeps the test fast; the street ends with the path, so 15 frames more
  // are rendered than tracked (the last views look into the void).
  so.frames = 45;
  so.camera = {359.428, 359.428, 309.5, 93.5, 620, 188};
  so.format = synth::OutputFormat::kKitti;
  so.image_noise_sigma = 2.0;
  so.write_mesh = false;
  so.out_dir = dir.path();
  synth::GenerateSequence(so);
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
