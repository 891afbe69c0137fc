#include <gtest/gtest.h>

#include <memory>
#include <vector>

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

TEST(StageTimes, ChunkMeansFollowTheOrderOfTheSamples) {
  StageTimes t;
  for (int i = 1; i <= 10; ++i) t.Add("track", i);  // 1..10 ms, in this order
  const std::vector<double> halves = t.ChunkMeans("track", 2);
  ASSERT_EQ(halves.size(), 2u);
  EXPECT_DOUBLE_EQ(halves[0], 3.0);  // (1+2+3+4+5)/5
  EXPECT_DOUBLE_EQ(halves[1], 8.0);
  const std::vector<double> thirds = t.ChunkMeans("track", 3);  // 3, 3 and 4 samples
  ASSERT_EQ(thirds.size(), 3u);
  EXPECT_DOUBLE_EQ(thirds[0], 2.0);
  EXPECT_DOUBLE_EQ(thirds[1], 5.0);
  EXPECT_DOUBLE_EQ(thirds[2], 8.5);
  EXPECT_TRUE(t.ChunkMeans("track", 11).empty());
  EXPECT_TRUE(t.ChunkMeans("missing", 2).empty());
}

TEST(Rss, CurrentRssSeesMemoryThatIsTouched) {
  const double before = CurrentRssMb();
  ASSERT_GT(before, 1.0);
  std::vector<char> block(256u << 20);  // 256 MiB, every page written
  for (std::size_t i = 0; i < block.size(); i += 4096) block[i] = static_cast<char>(i);
  const double during = CurrentRssMb();
  EXPECT_GT(during - before, 200.0);
  EXPECT_LT(during - before, 300.0);
  EXPECT_GE(PeakRssMb() + 1.0, during);
  volatile char sink = block[4096];
  (void)sink;
}

TEST(Heap, InUseFollowsAnAllocationAndItsRelease) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "the sanitizers replace malloc: mallinfo2 does not see their heap";
#endif
  const HeapUsage before = CurrentHeapUsage();
  ASSERT_GT(before.in_use_mb, 0.0);
  auto block = std::make_unique<char[]>(64u << 20);  // 64 MiB: malloc maps it, untouched
  block[0] = 1;
  const HeapUsage during = CurrentHeapUsage();
  EXPECT_NEAR(during.in_use_mb - before.in_use_mb, 64.0, 1.0);
  block.reset();
  const HeapUsage after = CurrentHeapUsage();
  EXPECT_NEAR(after.in_use_mb, before.in_use_mb, 1.0);
  EXPECT_GE(after.free_mb, 0.0);
}

}  // namespace
}  // namespace dg
