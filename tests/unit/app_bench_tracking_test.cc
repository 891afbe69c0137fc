// `dualgrid bench tracking` end to end on a tiny configuration: a few synthetic street frames,
// the KITTI excerpt skipped with one line when the folder is missing, one dense stereo frame,
// the JSON with the per-stage medians; bad flags are one-line errors with exit 2. The full run
// is a benchmark (docs/benchmarks.md), not a test.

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

TEST(BenchTrackingCli, SyntheticStreetFiguresAndKittiSkippedOnOneLine) {
  TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " bench tracking --data " + dir / "no_kitti" +
                           " --synthetic-frames 4 --dense-frames 1 --work-dir " + dir / "street" +
                           " --out " + dir / "bt.json",
                       &out),
            0)
      << out;
  EXPECT_THAT(out, HasSubstr("no_kitti not found, KITTI skipped\n"));
  EXPECT_THAT(out, HasSubstr("frames/s"));
  std::ifstream in(dir / "bt.json");
  ASSERT_TRUE(in.good());
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["threads"], 1);
  ASSERT_EQ(j["sequences"].size(), 1u);
  const auto& s = j["sequences"][0];
  EXPECT_EQ(s["name"], "synthetic-street");
  EXPECT_EQ(s["width"], 1241);
  EXPECT_EQ(s["height"], 376);
  EXPECT_EQ(s["frames"], 4);
  EXPECT_EQ(s["lost"], 0);
  EXPECT_GE(s["keyframes"].get<int>(), 1);
  for (const char* stage : {"features", "stereo", "match", "pose", "total"})
    EXPECT_GT(s["median_ms"][stage].get<double>(), 0.0) << stage;
  EXPECT_GT(s["frames_per_s"].get<double>(), 0.0);
  EXPECT_GT(s["frames_per_s_cpu"].get<double>(), 0.0);
  // 3 m walked: the pose is within a few centimetres of the ground truth.
  EXPECT_LT(s["accuracy"]["ate_rmse_m"].get<double>(), 0.1);
  ASSERT_EQ(j["dense_stereo"].size(), 2u);  // full and half resolution
  EXPECT_EQ(j["dense_stereo"][1]["width"], 620);
  EXPECT_EQ(j["dense_stereo"][0]["max_disparity_px"], 128);
  EXPECT_GT(j["dense_stereo"][0]["density"].get<double>(), 0.3);
}

TEST(BenchTrackingCli, BadFlagsAreOneLineErrors) {
  for (const char* flags : {"--synthetic-frames 1", "--kitti-frames -1", "--dense-frames -2",
                            "--dense-max-disparity 8", "--set no_such_key=1"}) {
    std::string out;
    EXPECT_EQ(RunCommand(Dualgrid() + " bench tracking --data none " + flags, &out), 2) << flags;
    EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << flags << ": " << out;
  }
}

}  // namespace
}  // namespace dg::test
