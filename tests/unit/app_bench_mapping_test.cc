// `dualgrid bench mapping` end to end on a tiny configuration (2 frames, 4 cm voxels, one
// thread) without its peers: the run reports each missing peer on one line, still exits 0 and
// writes bench_mapping.json with our figures; bad flags are one-line errors with exit 2. The full
// run with Open3D and PCL is a benchmark (docs/benchmarks.md), not a test.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "tests/support/test_support.h"

namespace dg::test {
namespace {

using ::testing::HasSubstr;

std::string Dualgrid() { return BinaryPath("dualgrid"); }

int CountLines(const std::string& text) {
  return static_cast<int>(std::count(text.begin(), text.end(), '\n'));
}

TEST(BenchMappingCli, MissingPeersAreSkippedOnOneLineEachAndOurFiguresWritten) {
  TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " bench mapping --frames 2 --sor-frames 1 --voxel-sizes 0.04" +
                           " --threads 1 --peers " + dir / "no_peers" + " --out " + dir / "bm",
                       &out),
            0)
      << out;
  EXPECT_THAT(out, HasSubstr("dg_bench_open3d not found"));
  EXPECT_THAT(out, HasSubstr("dg_bench_pcl_sor not found"));
  std::ifstream in(dir / "bm/bench_mapping.json");
  ASSERT_TRUE(in.good());
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["frames"], 2);
  EXPECT_FALSE(j["peers"]["open3d"].get<bool>());
  ASSERT_EQ(j["integration"].size(), 3u);  // weighted, rls, rfusion at 4 cm, one thread
  for (const auto& e : j["integration"]) {
    EXPECT_EQ(e["allocating_ms"].size(), 2u) << e["integrator"];
    EXPECT_GT(e["revisit_median_ms"].get<double>(), 0.0) << e["integrator"];
    EXPECT_GT(e["bytes_per_voxel"].get<double>(), 8.0) << e["integrator"];
    // Two Kinect-noise frames at 4 cm: the surface lies within a quarter voxel of the GT mesh.
    EXPECT_LT(e["surface"]["accuracy_median_m"].get<double>(), 0.01) << e["integrator"];
  }
  const auto& sorf = j["outlier_filter"]["sorf"];
  EXPECT_GT(sorf["outlier_recall"].get<double>(), 0.8);
  EXPECT_LT(sorf["inlier_loss"].get<double>(), 0.05);
  EXPECT_GT(j["peak_rss_mb"].get<double>(), 10.0);
}

TEST(BenchMappingCli, BadFlagsAreOneLineErrors) {
  for (const char* flags : {"--frames 0", "--frames 2 --sor-frames 3", "--threads 0",
                            "--voxel-sizes 0", "--noise loud"}) {
    TempDir dir;
    std::string out;
    EXPECT_EQ(RunCommand(Dualgrid() + " bench mapping --out " + dir / "bm " + flags, &out), 2)
        << flags;
    EXPECT_EQ(CountLines(out), 1) << flags << ": " << out;
  }
}

}  // namespace
}  // namespace dg::test
