#include <gtest/gtest.h>

#include "core/timing.h"

namespace dg {
namespace {

TEST(StageTimes, NearestRankSummary) {
  StageTimes t;
  for (int i = 1; i <= 20; ++i) t.Add("integrate", i);  // 1..20 ms
  const TimingSummary s = t.Summary("integrate");
  EXPECT_EQ(s.count, 20u);
  EXPECT_DOUBLE_EQ(s.mean_ms, 10.5);
  EXPECT_DOUBLE_EQ(s.p50_ms, 10.0);  // rank ceil(10) = 10
  EXPECT_DOUBLE_EQ(s.p95_ms, 19.0);  // rank ceil(19) = 19
  EXPECT_DOUBLE_EQ(s.p99_ms, 20.0);  // rank ceil(19.8) = 20
  EXPECT_DOUBLE_EQ(s.total_ms, 210.0);
  EXPECT_EQ(t.Summary("missing").count, 0u);
}

TEST(StageTimes, ScopedTimerRecordsOneSample) {
  StageTimes t;
  { ScopedTimer timer(&t, "mesh"); }
  ASSERT_EQ(t.Summary("mesh").count, 1u);
  EXPECT_GE(t.Summary("mesh").mean_ms, 0.0);
  EXPECT_GT(PeakRssMb(), 1.0);
}

}  // namespace
}  // namespace dg
