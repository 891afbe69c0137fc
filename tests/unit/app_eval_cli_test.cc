// `dualgrid synth` and `dualgrid eval` end to end through the CLI: the files a user gets and the
// keys the issue promises, with values checked against ground truth.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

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

// Writes KITTI poses (12 numbers per line, T_w_c row-major).
void WriteKitti(const std::string& path, const std::vector<Eigen::Isometry3d>& poses) {
  std::ofstream out(path);
  out.precision(12);
  for (const Eigen::Isometry3d& T : poses) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) out << T.matrix()(r, c) << (r == 2 && c == 3 ? "\n" : " ");
    }
  }
}

TEST(ScalePoseErrorsScript, ScalesTheAlignedErrorAndAgreesWithEvalTraj) {
  // scripts/scale_pose_errors.py (docs/benchmarks.md "What pose accuracy the map needs"): a
  // curved ground truth, an estimate in another world frame (B) with a known per-pose error.
  // s = 1 must be the estimate as `eval traj` aligns it (same ATE), s = 0.5 half its position
  // error (the script's ATE before any re-alignment; eval's own alignment can only lower it) and
  // s = 0 the ground truth itself.
  TempDir dir;
  std::vector<Eigen::Isometry3d> gt, est;
  Eigen::Isometry3d B = Eigen::Isometry3d::Identity();
  B.rotate(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()));
  B.pretranslate(Eigen::Vector3d(5.0, -2.0, 1.0));
  for (int i = 0; i < 40; ++i) {
    Eigen::Isometry3d G = Eigen::Isometry3d::Identity();
    G.rotate(Eigen::AngleAxisd(0.05 * i, Eigen::Vector3d::UnitY()));
    G.pretranslate(Eigen::Vector3d(2.0 * i, 0.0, 0.1 * i * i));
    Eigen::Isometry3d error = Eigen::Isometry3d::Identity();
    error.rotate(Eigen::AngleAxisd(0.01 * std::sin(i / 4.0), Eigen::Vector3d::UnitX()));
    error.pretranslate(Eigen::Vector3d(0.3 * std::sin(i / 3.0), 0.1 * std::cos(i / 5.0), 0.05));
    gt.push_back(G);
    est.push_back(B.inverse() * G * error);
  }
  WriteKitti(dir / "gt.txt", gt);
  WriteKitti(dir / "est.txt", est);
  std::string out;
  ASSERT_EQ(RunCommand("/usr/bin/python3 " + SourcePath("scripts/scale_pose_errors.py") + " --gt " +
                           dir / "gt.txt" + " --est " + dir / "est.txt" +
                           " --scales 0,0.5,1 --out-dir " + dir / "s",
                       &out),
            0)
      << out;
  auto script_ate = [&](const std::string& s) {
    const std::size_t at = out.find("s=" + s + ": ATE ");
    EXPECT_NE(at, std::string::npos) << out;
    return at == std::string::npos ? -1.0 : std::stod(out.substr(at + s.size() + 7));
  };
  auto eval_ate = [&](const std::string& est_path) {
    std::string log;
    EXPECT_EQ(RunCommand(Dualgrid() + " eval traj --no-plots --format kitti --gt " +
                             dir / "gt.txt" + " --est " + est_path + " --out " + dir / "e",
                         &log),
              0)
        << log;
    return Json(dir / "e/traj.json")["ate_rmse_m"].get<double>();
  };
  const double ate = eval_ate(dir / "est.txt");
  EXPECT_GT(ate, 0.1);
  EXPECT_NEAR(script_ate("1"), ate, 1e-4);
  EXPECT_NEAR(eval_ate(dir / "s/poses_s1.txt"), ate, 1e-6);
  EXPECT_NEAR(script_ate("0.5"), 0.5 * ate, 1e-4);
  const double half = eval_ate(dir / "s/poses_s0.5.txt");
  EXPECT_LE(half, 0.5 * ate + 1e-6);
  EXPECT_GT(half, 0.4 * ate);
  EXPECT_LT(eval_ate(dir / "s/poses_s0.txt"), 1e-6);

  // Bad input: one line naming the file, non-zero exit.
  WriteKitti(dir / "short.txt", {gt.begin(), gt.begin() + 5});
  EXPECT_NE(
      RunCommand("/usr/bin/python3 " + SourcePath("scripts/scale_pose_errors.py") + " --gt " +
                     dir / "gt.txt" + " --est " + dir / "short.txt" + " --out-dir " + dir / "s2",
                 &out),
      0);
  EXPECT_THAT(out, ::testing::HasSubstr("short.txt: 5 poses"));
}

}  // namespace
}  // namespace dg::test
