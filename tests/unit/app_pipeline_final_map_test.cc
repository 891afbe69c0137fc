// The final map is the map of the final poses (docs/pipeline.md "When a refresh runs"): after a
// run with BA, the grid that is meshed and saved equals a fresh fusion of every fused frame at its
// pose in the final trajectory, although no pose moved enough for a refresh during the run.

#include <gtest/gtest.h>

#include <cstdio>
#include <string>
#include <unordered_map>

#include "app/keyframe_store.h"
#include "app/pipeline.h"
#include "io/dataset_reader.h"
#include "mapping/integrator.h"
#include "mapping/tsdf_grid.h"
#include "tests/support/street_pipeline.h"
#include "tests/support/synthetic_street.h"
#include "tests/support/test_support.h"

namespace dg::pipeline {
namespace {

// Every frame in `store`, fused afresh in store order at the pose `trajectory` gives its frame.
mapping::TsdfGrid FuseStoreAt(const PipelineOptions& o, const KeyframeStore& store,
                              const Trajectory& trajectory, const std::vector<FrameId>& frames,
                              const Camera& camera) {
  std::unordered_map<std::int64_t, std::size_t> index;
  for (std::size_t i = 0; i < frames.size(); ++i) index[frames[i].value()] = i;
  const auto integrator = mapping::MakeIntegrator(o.integrator, o.integrator_options);
  mapping::TsdfGrid grid(o.grid);
  for (const FusedFrameInfo& f : store.FusedFrames()) {
    const auto images = store.FusedImages(f.sequence);
    if (images->depth.empty()) continue;
    const Pose& T_w_c = trajectory[index.at(f.frame.value())].T_w_c;
    integrator->Integrate(images->depth, camera, T_w_c, &grid, images->color, {});
  }
  return grid;
}

struct FinalMapRun {
  PipelineCounters counters;
  MapPoseDifference difference;
  mapping::GridDifference against_final_poses, against_odometry_poses;
};

// The 30-frame test street with BA, a mid-run refresh threshold no BA correction reaches, and the
// given integrator and end-of-run refresh.
FinalMapRun RunStreet(const std::string& dir, const std::string& integrator, bool at_end) {
  const auto reader = OpenDataset(dir);
  PipelineOptions o = test::StreetPipelineOptions(dir);
  o.integrator = integrator;
  o.refresh.min_shift_voxels = 1e9;
  o.refresh.at_end = at_end;
  Pipeline system(o, *reader);
  const PipelineResult r = system.Run();
  FinalMapRun run;
  run.counters = r.counters;
  run.difference = r.map_pose_difference;
  const Camera& camera = reader->Info().camera;
  run.against_final_poses = mapping::CompareGrids(
      *r.grid, FuseStoreAt(o, *system.store(), r.trajectory, r.trajectory_frames, camera));
  run.against_odometry_poses = mapping::CompareGrids(
      *r.grid, FuseStoreAt(o, *system.store(), r.trajectory_vo, r.trajectory_frames, camera));
  const mapping::GridDifference& d = run.against_final_poses;
  std::printf(
      "[ %s, at_end %d ] %zu refreshes; map vs trajectory %.3g m / %.3g deg over %zu frames; "
      "grid vs fusion at the final poses: %zu voxels, %zu / %zu only in one, max |dD| %.3g, "
      "max |dW|/W %.3g, colour %d; vs the odometry poses: max |dD| %.3g\n",
      integrator.c_str(), at_end ? 1 : 0, r.counters.refreshes, run.difference.max_translation_m,
      run.difference.max_rotation_deg, run.difference.frames, d.common_voxels, d.only_in_a,
      d.only_in_b, d.max_abs_tsdf, d.max_rel_weight, d.max_abs_color,
      run.against_odometry_poses.max_abs_tsdf);
  return run;
}

// Only the final refresh ran, and the final grid equals the fresh fusion at the final poses to the
// last bit, while the same frames at the odometry poses differ (so the comparison sees the BA).
void ExpectTheMapOfTheFinalPoses(const FinalMapRun& run) {
  const PipelineCounters& c = run.counters;
  EXPECT_EQ(c.refreshes, 1u);
  EXPECT_EQ(c.frames_in_final_grid, c.frames_read);
  EXPECT_EQ(run.difference.frames, c.frames_read);
  EXPECT_EQ(run.difference.max_shift_voxels, 0.0);
  const mapping::GridDifference& d = run.against_final_poses;
  EXPECT_GT(d.common_voxels, 5'000u);
  EXPECT_EQ(d.only_in_a, 0u);
  EXPECT_EQ(d.only_in_b, 0u);
  EXPECT_LE(d.max_abs_tsdf, 1e-6);
  EXPECT_LE(d.max_rel_weight, 1e-6);
  EXPECT_LE(d.max_abs_color, 1);
  EXPECT_GT(run.against_odometry_poses.max_abs_tsdf, 1e-3);
}

TEST(PipelineFinalMap, WeightedEqualsTheFusionOfEveryFrameAtItsFinalPose) {
  test::TempDir dir;
  test::WriteSyntheticStreet(dir.path(), 45, /*write_mesh=*/false);
  ExpectTheMapOfTheFinalPoses(RunStreet(dir.path(), "weighted", /*at_end=*/true));
}

// RFusion solves each frame's band in the same order in the refresh as in a fresh fusion.
TEST(PipelineFinalMap, RFusionEqualsTheFusionOfEveryFrameAtItsFinalPose) {
  test::TempDir dir;
  test::WriteSyntheticStreet(dir.path(), 45, /*write_mesh=*/false);
  ExpectTheMapOfTheFinalPoses(RunStreet(dir.path(), "rfusion", /*at_end=*/true));
}

TEST(PipelineFinalMap, WithoutTheFinalRefreshTheRunSaysHowFarTheMapIsFromItsTrajectory) {
  test::TempDir dir;
  test::WriteSyntheticStreet(dir.path(), 45, /*write_mesh=*/false);
  const FinalMapRun run = RunStreet(dir.path(), "weighted", /*at_end=*/false);
  EXPECT_EQ(run.counters.refreshes, 0u);
  EXPECT_EQ(run.difference.frames, run.counters.frames_read);
  // The primary grid holds the frames at the poses they had when fused, which the BA moved.
  EXPECT_GT(run.difference.max_translation_m, 1e-4);
  EXPECT_GT(run.difference.max_shift_voxels, 1e-3);
}

}  // namespace
}  // namespace dg::pipeline
