// The threads of `dualgrid run` (app/pipeline.h): queues, the supplied-pose path against a
// sequential reference, VO with BA and refresh on a synthetic street against ground truth,
// stop, and faults in the middle of a sequence.

#include <gtest/gtest.h>

#include <atomic>
#include <cstdio>
#include <stdexcept>
#include <thread>

#include "app/ba_landmarks.h"
#include "app/bounded_queue.h"
#include "app/pipeline.h"
#include "core/error.h"
#include "eval/surface_eval.h"
#include "eval/trajectory_eval.h"
#include "io/dataset_reader.h"
#include "io/ply.h"
#include "io/synth/generator.h"
#include "mapping/mesh_extraction.h"
#include "tests/support/street_pipeline.h"
#include "tests/support/synthetic_street.h"
#include "tests/support/test_support.h"

namespace dg::pipeline {
namespace {

TEST(BoundedQueue, EveryItemArrivesOnceAndCloseWakesEveryone) {
  BoundedQueue<int> q(3);
  std::atomic<long> sum{0};
  std::atomic<int> count{0};
  std::vector<std::thread> consumers;
  for (int c = 0; c < 2; ++c) {
    consumers.emplace_back([&] {
      while (std::optional<int> v = q.Pop()) {
        sum += *v;
        ++count;
      }
    });
  }
  std::vector<std::thread> producers;
  for (int p = 0; p < 2; ++p) {
    producers.emplace_back([&, p] {
      for (int i = 1; i <= 1000; ++i) ASSERT_TRUE(q.Push(p * 1000 + i));
    });
  }
  for (std::thread& t : producers) t.join();
  q.Close();
  for (std::thread& t : consumers) t.join();
  EXPECT_EQ(count.load(), 2000);
  EXPECT_EQ(sum.load(), 2001000L);  // sum of 1..2000
  EXPECT_LE(q.high_water(), 3u);
  EXPECT_FALSE(q.Push(7));  // closed: dropped
  EXPECT_FALSE(q.Pop().has_value());
}

TEST(BoundedQueue, CloseReleasesABlockedProducer) {
  BoundedQueue<int> q(1);
  ASSERT_TRUE(q.Push(1));
  std::atomic<bool> returned{false}, result{true};
  std::thread producer([&] {
    result = q.Push(2);  // blocks: full
    returned = true;
  });
  q.Close();
  producer.join();
  EXPECT_TRUE(returned);
  EXPECT_FALSE(result);
  EXPECT_EQ(q.Pop().value(), 1);  // what was queued before the close still drains
}

// A small room rendered with exact depth and poses (TUM layout).
std::string SmallRoom(const test::TempDir& dir, int frames) {
  synth::SynthOptions so;
  so.scene = synth::SceneKind::kRoom;
  so.frames = frames;
  so.camera = {131.25, 131.25, 79.5, 59.5, 160, 120};
  so.write_mesh = false;
  so.out_dir = dir.path();
  synth::GenerateSequence(so);
  return dir.path();
}

PipelineOptions SuppliedOptions() {
  PipelineOptions o;
  o.pose_source = PoseSource::kSupplied;
  o.integrator = "weighted";
  o.grid.voxel_size_m = 0.04;
  o.grid.truncation_m = 0.16;
  return o;
}

TEST(Pipeline, SuppliedPosesGiveTheSequentialFusionExactly) {
  test::TempDir dir;
  const auto reader = OpenDataset(SmallRoom(dir, 12));
  const PipelineOptions o = SuppliedOptions();
  Pipeline system(o, *reader);
  const PipelineResult r = system.Run();

  // Reference: the same frames fused one after the other on this thread.
  mapping::TsdfGrid reference(o.grid);
  const auto integrator = mapping::MakeIntegrator(o.integrator, o.integrator_options);
  const Trajectory poses = *reader->Poses();
  for (std::size_t i = 0; i < reader->Size(); ++i) {
    const Frame f = reader->Read(i);
    integrator->Integrate(f.depth, reader->Info().camera, poses[i].T_w_c, &reference);
  }
  EXPECT_EQ(r.counters.frames_read, 12u);
  EXPECT_EQ(r.counters.frames_fused_primary, 12u);
  EXPECT_EQ(r.counters.frames_in_final_grid, 12u);
  EXPECT_EQ(r.counters.refreshes, 0u);
  EXPECT_FALSE(r.interrupted);
  ASSERT_GT(reference.ActiveVoxelCount(), 1000u);
  EXPECT_EQ(r.grid->ActiveVoxelCount(), reference.ActiveVoxelCount());
  const Mesh a = mapping::ExtractMesh(*r.grid), b = mapping::ExtractMesh(reference);
  ASSERT_EQ(a.vertices.size(), b.vertices.size());
  double max_difference = 0.0;
  for (std::size_t i = 0; i < a.vertices.size(); ++i) {
    max_difference =
        std::max(max_difference, static_cast<double>((a.vertices[i] - b.vertices[i]).norm()));
  }
  EXPECT_EQ(max_difference, 0.0);
  // The trajectory is the supplied one, frame by frame.
  ASSERT_EQ(r.trajectory.size(), 12u);
  for (std::size_t i = 0; i < 12; ++i) {
    EXPECT_LT((r.trajectory[i].T_w_c.matrix() - poses[i].T_w_c.matrix()).norm(), 1e-12);
  }
}

// Wraps a reader: frame `bad_frame` fails with `kind` ("input": InputError, else runtime_error).
class FaultyReader : public DatasetReader {
 public:
  FaultyReader(std::unique_ptr<DatasetReader> inner, std::size_t bad_frame, std::string kind)
      : inner_(std::move(inner)), bad_(bad_frame), kind_(std::move(kind)) {}
  const DatasetInfo& Info() const override { return inner_->Info(); }
  Frame Read(std::size_t i) const override {
    if (i == bad_) {
      if (kind_ == "input") throw InputError("frame.png", "truncated PNG (injected)");
      throw std::runtime_error("disk on fire (injected)");
    }
    return inner_->Read(i);
  }
  std::optional<Trajectory> Poses() const override { return inner_->Poses(); }

 private:
  std::unique_ptr<DatasetReader> inner_;
  std::size_t bad_;
  std::string kind_;
};

TEST(Pipeline, AFrameThatFailsToDecodeIsSkippedAndCounted) {
  test::TempDir dir;
  FaultyReader reader(OpenDataset(SmallRoom(dir, 8)), 3, "input");
  Pipeline system(SuppliedOptions(), reader);
  const PipelineResult r = system.Run();
  EXPECT_EQ(r.counters.frames_read, 8u);
  EXPECT_EQ(r.counters.frames_skipped, 1u);
  EXPECT_EQ(r.counters.frames_fused_primary, 7u);
  EXPECT_EQ(r.trajectory.size(), 7u);
}

TEST(Pipeline, AnErrorInAThreadStopsTheOthersAndIsRethrown) {
  test::TempDir dir;
  FaultyReader reader(OpenDataset(SmallRoom(dir, 8)), 4, "runtime");
  Pipeline system(SuppliedOptions(), reader);
  EXPECT_THROW(system.Run(), std::runtime_error);
}

TEST(Pipeline, StopFlagEndsTheRunWithTheFramesReadSoFar) {
  test::TempDir dir;
  const auto reader = OpenDataset(SmallRoom(dir, 40));
  PipelineOptions o = SuppliedOptions();
  o.queue_capacity = 1;
  Pipeline system(o, *reader);
  std::atomic<bool> stop{false};
  // Stop as soon as the progress callback sees 5 frames read.
  const PipelineResult r = system.Run(
      &stop, [&](const PipelineProgress& p) { stop = stop || p.frames_read >= 5; }, 0.001);
  if (!r.interrupted) GTEST_SKIP() << "the machine read all 40 frames before the first report";
  EXPECT_LT(r.counters.frames_read, 40u);
  EXPECT_EQ(r.counters.frames_fused_primary, r.counters.frames_read);
  EXPECT_EQ(r.trajectory.size(), r.counters.frames_read);
}

TEST(Pipeline, SuppliedPosesWithoutPosesIsBadInput) {
  test::TempDir dir;
  synth::SynthOptions so;
  so.scene = synth::SceneKind::kStreet;
  so.frames = 3;
  so.camera = {359.428, 359.428, 309.5, 93.5, 620, 188};
  so.format = synth::OutputFormat::kKitti;
  so.write_mesh = false;
  so.out_dir = dir.path();
  synth::GenerateSequence(so);
  std::filesystem::remove(dir / "poses.txt");
  const auto reader = OpenDataset(dir.path());
  const std::string e = test::InputErrorMessage([&] { Pipeline(SuppliedOptions(), *reader); });
  EXPECT_NE(e.find("pose_source"), std::string::npos) << e;
}

// Stereo VO on a synthetic street with BA and forced refreshes: every keyframe ends in the final
// grid, the trajectory is at least as good as odometry alone, and the map lies on the street.
// A short synthetic stereo street at half KITTI resolution (45 frames rendered: the street ends
// with the path, the last views look into the void).
void MakeStreet(const std::string& dir) {
  test::WriteSyntheticStreet(dir, 45, /*write_mesh=*/true);
}

// Stereo VO + BA + refresh after every usable BA on that street, 30 frames.
PipelineOptions StreetOptions(const std::string& dir) { return test::StreetPipelineOptions(dir); }

eval::TrajectoryErrors ErrorsAgainstGt(const DatasetReader& reader, const Trajectory& est) {
  Trajectory gt;
  const Trajectory all = *reader.Poses();
  for (std::size_t i = 0; i < est.size(); ++i) gt.Add(all[i].t_ns, all[i].T_w_c);
  return eval::EvaluateTrajectory(eval::AssociateByIndex(gt, est, false), eval::Alignment::kSe3);
}

TEST(Pipeline, StereoStreetWithBundleAdjustmentAndRefresh) {
  test::TempDir dir;
  MakeStreet(dir.path());
  const auto reader = OpenDataset(dir.path());
  PipelineOptions o = StreetOptions(dir.path());
  // ba.covariance (without pose_aware_weights it does not change the map): the usable local
  // BAs' covariances go to the store (how many depends on how many local BAs the BA thread got
  // to before the final global one, i.e. on the machine's load).
  o.ba.local.compute_covariance = true;
  // The bounded global BA (ba.global_max_keyframes): the final BA over the street's keyframes
  // (more than 6) runs as chunks of 6 free keyframes; the map and trajectory bounds below hold.
  o.ba.global_max_keyframes = 6;
  // Single-view culling (on by default) starts local window + map.max_unseen_frames + 1 keyframes
  // behind the newest: 5 + 2 + 1 here, so the street's keyframes reach it.
  o.tracker.map.max_unseen_frames = 2;
  Pipeline system(o, *reader);
  const PipelineResult r = system.Run();
  const PipelineCounters& c = r.counters;
  EXPECT_GT(c.keyframes, 8u);  // so the final BA was chunked and landmarks were culled
  EXPECT_GT(r.landmarks_culled, 0u);
  RecordProperty("landmarks_culled", std::to_string(r.landmarks_culled));
  EXPECT_GT(c.ba_covariances, 0u);
  EXPECT_LE(c.ba_covariances,
            c.ba_usable * static_cast<std::size_t>(o.ba.local.local_window_keyframes));
  RecordProperty("keyframes", std::to_string(c.keyframes));
  RecordProperty("ba_runs", std::to_string(c.ba_runs));
  RecordProperty("refreshes", std::to_string(c.refreshes));
  EXPECT_EQ(c.frames_read, 30u);
  EXPECT_EQ(c.frames_lost, 0u);
  EXPECT_EQ(c.frames_fused_primary, 30u);
  EXPECT_GE(c.keyframes, 3u);
  // Local BAs + the final global one. Under load the BA thread takes the keyframes that queued
  // up while it was solving into one problem, so the count depends on the machine: at least one
  // local and the global, at most one run per keyframe after the first plus the final one.
  EXPECT_GE(c.ba_runs, 2u);
  // ... plus the final BA's chunks after its first, in each of its passes.
  EXPECT_LE(c.ba_runs, c.keyframes +
                           static_cast<std::size_t>(o.ba.global_chunk_passes) *
                               GlobalBaChunks(c.keyframes, 6).size() -
                           1);
  EXPECT_GE(c.global_ba_runs, 1u);
  EXPECT_GE(c.refreshes, 1u);
  // No frame is lost through the snapshots, catch-ups and swaps: every frame read (none lost or
  // skipped here) is in the final, refreshed grid, keyframes and the frames between them.
  EXPECT_EQ(c.keyframes_in_final_grid, c.keyframes);
  EXPECT_EQ(c.frames_in_final_grid, c.frames_read);
  EXPECT_LT(c.keyframes, c.frames_read);  // so frames between keyframes are counted too
  EXPECT_EQ(r.keyframe_stats.fused_frames, c.frames_read);
  RecordProperty("swap_stall_p99_ms", std::to_string(r.times.Summary("swap_stall").p99_ms));

  const eval::TrajectoryErrors final_errors = ErrorsAgainstGt(*reader, r.trajectory);
  // The run's odometry (trajectory_vo) is tracked against the BA's landmarks
  // (ba.correct_tracker); VO alone is the same tracker without BA.
  Trajectory vo_alone;
  {
    tracking::Tracker tracker(o.tracker, reader->Info().camera, reader->Info().stereo);
    for (std::size_t i = 0; i < 30; ++i) {
      const Frame f = reader->Read(i);
      vo_alone.Add(f.t_ns, tracker.Track(f).T_w_c);
    }
  }
  const eval::TrajectoryErrors vo_errors = ErrorsAgainstGt(*reader, vo_alone);
  const eval::TrajectoryErrors odometry_errors = ErrorsAgainstGt(*reader, r.trajectory_vo);
  RecordProperty("ate_final_m", std::to_string(final_errors.ate_rmse_m));
  RecordProperty("ate_vo_m", std::to_string(vo_errors.ate_rmse_m));
  RecordProperty("ate_odometry_m", std::to_string(odometry_errors.ate_rmse_m));
  std::printf("[ figure ] ATE final %.4f m, odometry of the run %.4f m, VO alone %.4f m\n",
              final_errors.ate_rmse_m, odometry_errors.ate_rmse_m, vo_errors.ate_rmse_m);
  EXPECT_LT(final_errors.ate_rmse_m, 0.25);
  EXPECT_LT(final_errors.ate_rmse_m, 1.1 * vo_errors.ate_rmse_m + 0.01);
  EXPECT_LT(odometry_errors.ate_rmse_m, 1.1 * vo_errors.ate_rmse_m + 0.01);

  // The final (refreshed) map against the street's ground-truth mesh, in the GT frame: the first
  // camera is the world of both (identity at frame 0).
  const Mesh mesh = mapping::ExtractMesh(*r.grid);
  ASSERT_GT(mesh.vertices.size(), 1000u);
  const Mesh gt_mesh = ReadPly(dir / "gt_mesh.ply");
  Mesh moved = mesh;
  const Pose T_gt_est = (*reader->Poses())[0].T_w_c;
  for (auto& v : moved.vertices) v = (T_gt_est * v.cast<double>()).cast<float>();
  const eval::SurfaceEvalResult sr = eval::EvaluateSurface(gt_mesh, moved, {});
  RecordProperty("accuracy_mean_m", std::to_string(sr.accuracy.mean_m));
  // 0.2 m voxels, SGBM depth: measured 0.045 m mean (0.043 m when the same run fuses every frame
  // with the ground-truth poses, 0.047 m with VO and no BA/refresh).
  EXPECT_LT(sr.accuracy.mean_m, 0.08);
}

// tracker.landmarks_every_frame: the landmarks the tracker creates between keyframes reach the BA
// with the first keyframe that observes them, so the keyframes' observations of them are held
// (a BA that never learnt them drops a large share of every keyframe's observations).
TEST(Pipeline, LandmarksCreatedBetweenKeyframesReachTheBa) {
  test::TempDir dir;
  MakeStreet(dir.path());
  const auto reader = OpenDataset(dir.path());
  PipelineOptions o = StreetOptions(dir.path());
  o.tracker.landmarks_every_frame = true;
  o.tracker.keyframe.max_translation_depth_ratio = 0.0;  // keyframes apart: frames between
  Pipeline system(o, *reader);
  const PipelineResult r = system.Run();
  const PipelineCounters& c = r.counters;
  std::size_t observations = 0;
  for (const KeyframeId id : system.store()->Ids()) {
    observations += system.store()->Info(id).observations.size();
  }
  std::printf("[ every frame ] %zu keyframes of %zu frames, %zu observations, %zu not held\n",
              c.keyframes, c.frames_read, observations, r.observations_not_held);
  EXPECT_LT(2 * c.keyframes, c.frames_read);
  EXPECT_GT(observations, 1000u);
  EXPECT_LT(r.observations_not_held, observations / 50);
  EXPECT_EQ(c.frames_in_final_grid, c.frames_read);
  EXPECT_LT(ErrorsAgainstGt(*reader, r.trajectory).ate_rmse_m, 0.25);
}

// VO + BA + refresh resumed from a checkpoint: the tracker, the BA landmarks and the keyframe
// store continue, every frame ends in the final grid, and the trajectory is as good as one run.
TEST(Pipeline, StereoStreetResumesFromACheckpoint) {
  test::TempDir dir;
  MakeStreet(dir.path());
  const auto reader = OpenDataset(dir.path());
  PipelineOptions o = StreetOptions(dir.path());
  o.checkpoint.every_frames = 10;
  o.checkpoint.dir = dir / "checkpoint";
  o.checkpoint.fingerprint = "data=street\n";
  // Single-view culling (on by default) on both sides of the checkpoint: it starts 5 + 2 + 1
  // keyframes behind the newest (see StereoStreetWithBundleAdjustmentAndRefresh).
  o.tracker.map.max_unseen_frames = 2;
  o.max_frames = 18;  // stops after the checkpoint of frames 0..9 (a run cut short)
  {
    Pipeline first(o, *reader);
    const PipelineResult r = first.Run();
    EXPECT_EQ(r.counters.checkpoints, 1u);
    EXPECT_GT(r.landmarks_culled, 0u);
  }
  o.max_frames = 30;
  o.checkpoint.resume = true;
  Pipeline resumed(o, *reader);
  const PipelineResult r = resumed.Run();
  const PipelineCounters& c = r.counters;
  EXPECT_EQ(r.resumed_at_frame, 10u);
  EXPECT_GT(r.landmarks_culled, 0u);
  EXPECT_EQ(c.frames_read, 30u);
  EXPECT_EQ(c.frames_lost, 0u);
  EXPECT_EQ(c.frames_fused_primary, 30u);
  EXPECT_EQ(c.frames_in_final_grid, 30u);
  EXPECT_EQ(c.keyframes_in_final_grid, c.keyframes);
  EXPECT_EQ(r.keyframe_stats.fused_frames, 30u);
  ASSERT_EQ(r.trajectory.size(), 30u);
  const eval::TrajectoryErrors final_errors = ErrorsAgainstGt(*reader, r.trajectory);
  const eval::TrajectoryErrors vo_errors = ErrorsAgainstGt(*reader, r.trajectory_vo);
  RecordProperty("ate_final_m", std::to_string(final_errors.ate_rmse_m));
  RecordProperty("ate_vo_m", std::to_string(vo_errors.ate_rmse_m));
  // As in the uninterrupted run above: the tracker continued (its odometry is not restarted).
  EXPECT_LT(vo_errors.ate_rmse_m, 0.25);
  EXPECT_LT(final_errors.ate_rmse_m, 0.25);
  EXPECT_LT(final_errors.ate_rmse_m, 1.1 * vo_errors.ate_rmse_m + 0.01);

  // Another fingerprint is refused, naming the key.
  o.checkpoint.fingerprint = "data=elsewhere\n";
  try {
    Pipeline other(o, *reader);
    ADD_FAILURE() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.context().key, "data");
  }
}

}  // namespace
}  // namespace dg::pipeline
