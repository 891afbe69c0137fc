// `dualgrid synth` and `dualgrid eval` end to end through the CLI: the files a user gets and the
// keys the issue promises, with values checked against ground truth.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/support/test_support.h"

namespace dg::test {
namespace {

nlohmann::json Json(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

std::string Dualgrid() { return BinaryPath("dualgrid"); }

TEST(EvalCli, SurfaceOfTheGroundTruthAgainstItselfIsZero) {
  TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " synth --scene room --frames 2 --out " + dir / "room", &out),
            0)
      << out;
  for (const char* f :
       {"gt_mesh.ply", "synth.json", "rgb.txt", "depth.txt", "groundtruth.txt", "camera.txt",
        "rgb/000001.png", "depth/000001.png", "outliers/000001.png"}) {
    EXPECT_TRUE(std::filesystem::exists(dir / ("room/" + std::string(f)))) << f;
  }
  EXPECT_EQ(Json(dir / "room/synth.json")["seed"], 1);
  ASSERT_EQ(
      RunCommand(Dualgrid() + " eval surface --gt " + dir / "room/gt_mesh.ply" + " --mesh " +
                     dir / "room/gt_mesh.ply" + " --samples 20000 --no-plots --out " + dir / "eval",
                 &out),
      0)
      << out;
  const nlohmann::json j = Json(dir / "eval/surface.json");
  for (const char* side : {"accuracy", "completeness"}) {
    for (const char* key : {"mean_m", "median_m", "rms_m", "std_m", "min_m", "max_m", "p90_m",
                            "p95_m", "within_1cm"}) {
      ASSERT_TRUE(j[side].contains(key)) << side << "." << key;
    }
    EXPECT_LT(j[side]["max_m"].get<double>(), 1e-6) << side;
    EXPECT_DOUBLE_EQ(j[side]["within_1cm"].get<double>(), 1.0);
  }
  EXPECT_EQ(j["completeness"]["count"], 20000);
  for (const char* f : {"heatmap.ply", "surface_histogram.csv", "surface_cdf.csv"}) {
    EXPECT_TRUE(std::filesystem::exists(dir / ("eval/" + std::string(f)))) << f;
  }
  EXPECT_THAT(out, ::testing::HasSubstr("accuracy"));
}

TEST(EvalCli, MissingMeshIsOneLineBadInput) {
  TempDir dir;
  std::string out;
  EXPECT_EQ(
      RunCommand(Dualgrid() +
                     " eval surface --gt /nonexistent/gt.ply --mesh /nonexistent/m.ply --out " +
                     dir.path(),
                 &out),
      2);
  EXPECT_THAT(out, ::testing::HasSubstr("/nonexistent/gt.ply"));
}

TEST(EvalCliRealData, TrajectoryKittiZeroZeroWithPlots) {
  DG_REQUIRE_DATA(trajectories, "trajectories");
  TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " eval traj --gt " + trajectories + "/KITTI_00_gt.txt --est " +
                           trajectories + "/KITTI_00_ORB.txt --out " + dir.path(),
                       &out),
            0)
      << out;
  const nlohmann::json j = Json(dir / "traj.json");
  EXPECT_EQ(j["pairs"], 4541);
  EXPECT_NEAR(j["t_rel_pct"].get<double>(), 0.70, 0.01);
  EXPECT_NEAR(j["r_rel_deg_per_100m"].get<double>(), 0.25, 0.01);
  for (const char* key : {"ate_rmse_m", "rpe_trans_m", "rpe_rot_deg"}) EXPECT_TRUE(j.contains(key));
  // The PNG plots come from matplotlib; Debian's python3-matplotlib is in install-deps.sh.
  EXPECT_TRUE(std::filesystem::exists(dir / "traj_top.png"));
  EXPECT_TRUE(std::filesystem::exists(dir / "traj_error.png"));
}

TEST(EvalCli, ShortTrajectoryHasNullKittiMetrics) {
  TempDir dir;
  std::string out;
  ASSERT_EQ(
      RunCommand(Dualgrid() + " synth --scene room --frames 3 --no-mesh --out " + dir / "r", &out),
      0);
  ASSERT_EQ(RunCommand(Dualgrid() + " eval traj --no-plots --gt " + dir / "r/groundtruth.txt" +
                           " --est " + dir / "r/groundtruth.txt --out " + dir / "e",
                       &out),
            0)
      << out;
  const nlohmann::json j = Json(dir / "e/traj.json");
  EXPECT_TRUE(j["t_rel_pct"].is_null());
  EXPECT_TRUE(j["r_rel_deg_per_100m"].is_null());
  EXPECT_LT(j["ate_rmse_m"].get<double>(), 1e-9);
}

}  // namespace
}  // namespace dg::test
