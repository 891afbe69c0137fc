// Incremental refresh (refresh.incremental, docs/pipeline.md "Incremental refresh"): with
// epsilon 0 every moved frame is re-integrated and each incremental build equals the full
// rebuild from the same poses to float precision; a larger epsilon re-integrates fewer frames.

#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "app/pipeline.h"
#include "core/error.h"
#include "io/dataset_reader.h"
#include "tests/support/street_pipeline.h"
#include "tests/support/synthetic_street.h"
#include "tests/support/test_support.h"

namespace dg::pipeline {
namespace {

// The 30-frame stereo street of app_pipeline_test.cc with a refresh after every usable BA.
PipelineOptions StreetOptions(const std::string& dir) {
  PipelineOptions o = test::StreetPipelineOptions(dir);
  o.refresh.incremental = true;
  return o;
}

struct IncrementalRun {
  PipelineCounters counters;
  std::vector<mapping::GridDifference> checks;
};

IncrementalRun RunStreet(const std::string& dir, double epsilon_m, double epsilon_deg,
                         bool verify) {
  const auto reader = OpenDataset(dir);
  PipelineOptions o = StreetOptions(dir);
  o.refresh.incremental_min_translation_m = epsilon_m;
  o.refresh.incremental_min_rotation_deg = epsilon_deg;
  o.refresh.incremental_verify = verify;
  Pipeline system(o, *reader);
  const PipelineResult r = system.Run();
  // The guarantees of every refresh hold: no frame is lost through base, catch-up and swap.
  EXPECT_EQ(r.counters.frames_read, 30u);
  EXPECT_EQ(r.counters.frames_in_final_grid, r.counters.frames_read);
  EXPECT_EQ(r.counters.keyframes_in_final_grid, r.counters.keyframes);
  return {r.counters, r.incremental_checks};
}

double ReintegratedShare(const PipelineCounters& c) {
  const double total = static_cast<double>(c.refresh_frames_reintegrated + c.refresh_frames_kept);
  return total > 0 ? static_cast<double>(c.refresh_frames_reintegrated) / total : 0.0;
}

TEST(PipelineIncrementalRefresh, EpsilonZeroEqualsTheFullRebuildAndLargerEpsilonKeepsMore) {
  test::TempDir dir;
  test::WriteSyntheticStreet(dir.path(), 45, /*write_mesh=*/false);

  const IncrementalRun exact = RunStreet(dir.path(), 0.0, 0.0, /*verify=*/true);
  const PipelineCounters& c = exact.counters;
  std::printf(
      "[ eps 0 ] %zu refreshes, %zu incremental, %zu frames re-integrated, %zu kept, "
      "%zu checks\n",
      c.refreshes, c.refreshes_incremental, c.refresh_frames_reintegrated, c.refresh_frames_kept,
      exact.checks.size());
  ASSERT_GE(c.refreshes, 2u) << "needs a full rebuild and at least one incremental refresh";
  EXPECT_GE(c.refreshes_incremental, 1u);
  EXPECT_EQ(c.refreshes_incremental + 1, c.refreshes);  // only the first is a full rebuild
  EXPECT_GT(c.refresh_frames_reintegrated, 0u);
  ASSERT_GE(exact.checks.size(), c.refreshes_incremental);
  for (const mapping::GridDifference& d : exact.checks) {
    std::printf("  check: %zu voxels, only in one %zu / %zu, max |dD| %.3g, max |dW|/W %.3g\n",
                d.common_voxels, d.only_in_a, d.only_in_b, d.max_abs_tsdf, d.max_rel_weight);
    EXPECT_GT(d.common_voxels, 5'000u);
    EXPECT_EQ(d.only_in_a, 0u);
    EXPECT_EQ(d.only_in_b, 0u);
    // w = 1 per measurement: the weights are integer sums (exact), D differs by the order of
    // the float operations only.
    EXPECT_LT(d.max_abs_tsdf, 1e-5);
    EXPECT_EQ(d.max_rel_weight, 0.0);
  }

  // epsilon 5 cm / 0.5 deg (a quarter voxel): the frames that BA moved less are kept (measured
  // 0-1 of ~220 re-integrated, against 153-170 of ~180 with epsilon 0). Not verified, to keep the
  // test short (with verification the last build differed from the full rebuild by mean |dD|
  // 0.013).
  const IncrementalRun coarse = RunStreet(dir.path(), 0.05, 0.5, /*verify=*/false);
  const PipelineCounters& k = coarse.counters;
  std::printf("[ eps 5 cm ] %zu refreshes, %zu incremental, %zu frames re-integrated, %zu kept\n",
              k.refreshes, k.refreshes_incremental, k.refresh_frames_reintegrated,
              k.refresh_frames_kept);
  EXPECT_TRUE(coarse.checks.empty());
  ASSERT_GE(k.refreshes_incremental, 1u);
  EXPECT_GT(k.refresh_frames_kept, 0u);
  EXPECT_LT(ReintegratedShare(k), ReintegratedShare(c));
}

TEST(PipelineIncrementalRefresh, NeedsAnIntegratorThatCanDeintegrate) {
  for (const char* name : {"rls", "rfusion"}) {
    PipelineOptions o;
    o.integrator = name;
    o.refresh.incremental = true;
    const std::string e = test::InputErrorMessage([&] { o.Check(); });
    EXPECT_NE(e.find("refresh.incremental"), std::string::npos) << e;
    EXPECT_NE(e.find(name), std::string::npos) << e;
  }
  PipelineOptions o;
  o.integrator = "weighted";
  o.refresh.incremental = true;
  EXPECT_NO_THROW(o.Check());
  o.refresh.incremental_min_translation_m = -1.0;
  const std::string e = test::InputErrorMessage([&] { o.Check(); });
  EXPECT_NE(e.find("refresh.incremental_min_translation_m"), std::string::npos) << e;
}

}  // namespace
}  // namespace dg::pipeline
