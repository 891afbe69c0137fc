// Trajectory metrics against hand-computed answers, plus the real files of ../shared/data
// (issue 3, docs/evaluation.md).

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "eval/trajectory_eval.h"
#include "io/trajectory_io.h"
#include "tests/support/test_support.h"

namespace dg::eval {
namespace {

Trajectory StraightLine(int n, double step_m) {
  Trajectory t;
  for (int i = 0; i < n; ++i) {
    Pose T = Pose::Identity();
    T.translation() = Eigen::Vector3d(step_m * i, 0, 0);
    t.Add(static_cast<TimeNs>(i) * 100'000'000, T);
  }
  return t;
}

Trajectory Transformed(const Trajectory& t, const Pose& A, double scale = 1.0) {
  Trajectory out;
  for (const auto& p : t.poses()) {
    Pose T = p.T_w_c;
    T.translation() *= scale;
    out.Add(p.t_ns, A * T);
  }
  return out;
}

Pose SomeRigidMotion() {
  Pose A = Pose::Identity();
  A.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  A.translation() = Eigen::Vector3d(1, -2, 3);
  return A;
}

TEST(TrajectoryEval, RigidlyMovedEstimateHasZeroErrorAfterSe3) {
  // A curved path so that the alignment is fully determined.
  Trajectory gt;
  for (int i = 0; i < 50; ++i) {
    Pose T = Pose::Identity();
    T.linear() = Eigen::AngleAxisd(0.05 * i, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(10 * std::sin(0.05 * i), 10 * std::cos(0.05 * i), 0.1 * i);
    gt.Add(i * 1000, T);
  }
  const Trajectory est = Transformed(gt, SomeRigidMotion());
  const auto pairs = AssociateByIndex(gt, est, false);
  const TrajectoryErrors e = EvaluateTrajectory(pairs, Alignment::kSe3);
  EXPECT_LT(e.ate_rmse_m, 1e-9);
  EXPECT_LT(e.rpe_trans_m, 1e-9);
  EXPECT_LT(e.rpe_rot_deg, 1e-6);
  // Without alignment the ATE is large, the relative errors unchanged.
  const TrajectoryErrors none = EvaluateTrajectory(pairs, Alignment::kNone);
  EXPECT_GT(none.ate_rmse_m, 1.0);
  EXPECT_LT(none.rpe_trans_m, 1e-9);
}

TEST(TrajectoryEval, ScaledEstimateNeedsSim3) {
  Trajectory gt;
  for (int i = 0; i < 40; ++i) {
    Pose T = Pose::Identity();
    T.translation() = Eigen::Vector3d(i, std::sin(0.3 * i), 0.2 * std::cos(0.2 * i));
    gt.Add(i, T);
  }
  const Trajectory est = Transformed(gt, SomeRigidMotion(), 0.5);
  const auto pairs = AssociateByIndex(gt, est, false);
  const TrajectoryErrors sim3 = EvaluateTrajectory(pairs, Alignment::kSim3);
  EXPECT_LT(sim3.ate_rmse_m, 1e-9);
  EXPECT_NEAR(sim3.scale, 2.0, 1e-9);
  EXPECT_GT(EvaluateTrajectory(pairs, Alignment::kSe3).ate_rmse_m, 1.0);
}

TEST(TrajectoryEval, ConstantOffsetWithoutAlignment) {
  const Trajectory gt = StraightLine(20, 1.0);
  Pose offset = Pose::Identity();
  offset.translation() = Eigen::Vector3d(0, 3, 4);  // |offset| = 5
  const auto pairs = AssociateByIndex(gt, Transformed(gt, offset), false);
  const TrajectoryErrors e = EvaluateTrajectory(pairs, Alignment::kNone);
  EXPECT_NEAR(e.ate_rmse_m, 5.0, 1e-12);
  EXPECT_NEAR(e.ate_max_m, 5.0, 1e-12);
  EXPECT_NEAR(EvaluateTrajectory(pairs, Alignment::kSe3).ate_rmse_m, 0.0, 1e-9);
}

TEST(TrajectoryEval, SingleJumpGivesHandComputedRpe) {
  const int n = 11;
  const Trajectory gt = StraightLine(n, 1.0);
  Trajectory est;
  for (int i = 0; i < n; ++i) {
    Pose T = gt[i].T_w_c;
    if (i >= 5) T.translation().y() += 0.1;  // one 0.1 m jump between frames 4 and 5
    est.Add(gt[i].t_ns, T);
  }
  const TrajectoryErrors e = EvaluateTrajectory(AssociateByIndex(gt, est, false), Alignment::kNone);
  EXPECT_NEAR(e.rpe_trans_m, std::sqrt(0.01 / (n - 1)), 1e-12);
  EXPECT_NEAR(e.rpe_trans_per_m, 0.1 / 10.0, 1e-12);
  EXPECT_NEAR(e.ate_rmse_m, std::sqrt(6 * 0.01 / n), 1e-12);
  EXPECT_FALSE(e.t_rel_pct.has_value()) << "10 m is shorter than the shortest KITTI segment";
}

TEST(TrajectoryEval, KittiTrelOfAOnePercentScaleError) {
  // 201 poses 1 m apart: only 100 m segments fit, starting at frames 0, 10, ..., 90 (the devkit's
  // last frame is the first beyond 100 m, i.e. 101 m away). Error per segment 1 % of 101 m.
  const Trajectory gt = StraightLine(201, 1.0);
  const Trajectory est = Transformed(gt, Pose::Identity(), 1.01);
  const TrajectoryErrors e = EvaluateTrajectory(AssociateByIndex(gt, est, false), Alignment::kNone);
  ASSERT_TRUE(e.t_rel_pct.has_value());
  EXPECT_EQ(e.kitti_segments, 10u);
  EXPECT_NEAR(*e.t_rel_pct, 1.01, 1e-9);
  EXPECT_NEAR(*e.r_rel_deg_per_100m, 0.0, 1e-9);
}

TEST(TrajectoryEval, KittiRrelOfAConstantYawRate) {
  // Estimate turns by an extra 0.001 rad per metre: over a segment of L metres the error is
  // 0.001 * L rad plus the lateral offset it causes; r_rel = 0.001 rad/m = 5.7296 deg/100 m.
  const Trajectory gt = StraightLine(301, 1.0);
  Trajectory est;
  for (int i = 0; i < 301; ++i) {
    Pose T = Pose::Identity();
    T.linear() = Eigen::AngleAxisd(0.001 * i, Eigen::Vector3d::UnitY()).toRotationMatrix();
    T.translation() = gt[i].T_w_c.translation();
    est.Add(gt[i].t_ns, T);
  }
  const TrajectoryErrors e = EvaluateTrajectory(AssociateByIndex(gt, est, false), Alignment::kNone);
  ASSERT_TRUE(e.r_rel_deg_per_100m.has_value());
  // Segments 100 m (20 starts) and 200 m (10 starts); the devkit divides 0.001*(L+1) by L.
  const double expected = (20 * 0.001 * 101 / 100 + 10 * 0.001 * 201 / 200) / 30 * 180 / M_PI * 100;
  EXPECT_NEAR(*e.r_rel_deg_per_100m, expected, 1e-9);
}

TEST(TrajectoryEval, AssociationByTimeSkipsUnmatched) {
  const Trajectory gt = StraightLine(10, 1.0);  // t = 0, 0.1, ..., 0.9 s
  Trajectory est;
  est.Add(5'000'000, gt[0].T_w_c);    // 5 ms off: matched
  est.Add(150'000'000, gt[1].T_w_c);  // 50 ms off both neighbours: not matched at 20 ms
  est.Add(310'000'000, gt[3].T_w_c);  // 10 ms off: matched
  const auto pairs = AssociateByTime(gt, est, 20'000'000);
  ASSERT_EQ(pairs.gt.size(), 2u);
  EXPECT_TRUE(pairs.gt[1].isApprox(gt[3].T_w_c));
  EXPECT_THROW(AssociateByIndex(gt, est, false), InputError);
}

TEST(TrajectoryEvalRealData, KittiZeroZeroOrbSlam) {
  DG_REQUIRE_DATA(dir, "trajectories");
  const Trajectory gt = ReadTrajectory(dir + "/KITTI_00_gt.txt");
  const Trajectory orb = ReadTrajectory(dir + "/KITTI_00_ORB.txt");
  const TrajectoryErrors e = EvaluateTrajectory(AssociateByIndex(gt, orb, false), Alignment::kSe3);
  EXPECT_EQ(e.pairs, 4541u);
  EXPECT_NEAR(e.gt_length_m, 3724.2, 2.0);  // KITTI 00 is 3.7 km long
  ASSERT_TRUE(e.t_rel_pct.has_value());
  // The ORB-SLAM2 paper (Mur-Artal & Tardos 2017, Table II, stereo, sequence 00) publishes
  // t_rel 0.70 % and r_rel 0.25 deg/100 m for this trajectory: the devkit metric must agree.
  EXPECT_NEAR(*e.t_rel_pct, 0.70, 0.01);
  EXPECT_NEAR(*e.r_rel_deg_per_100m, 0.25, 0.01);
  EXPECT_NEAR(e.ate_rmse_m, 1.30, 0.05);  // recorded in docs/evaluation.md
}

}  // namespace
}  // namespace dg::eval

namespace dg::eval {
namespace {

TEST(TrajectoryEvalRealData, TumFr2DeskOrbSlamWithRepeatedGroundTruthTimestamp) {
  DG_REQUIRE_DATA(dir, "trajectories");
  // The real TUM ground truth repeats one timestamp (line 10863): strict reading refuses it,
  // evaluation reading drops the repeat and says so.
  EXPECT_THROW(ReadTrajectory(dir + "/fr2_desk_groundtruth.txt"), InputError);
  TrajectoryReadOptions options;
  options.drop_duplicate_timestamps = true;
  TrajectoryFileInfo info;
  const Trajectory gt = ReadTrajectory(dir + "/fr2_desk_groundtruth.txt", options, &info);
  EXPECT_EQ(info.duplicates_dropped, 1u);
  EXPECT_EQ(gt.size(), 20957u - 1u);
  const Trajectory orb = ReadTrajectory(dir + "/fr2_desk_ORB.txt", options);
  const auto pairs = AssociateByTime(gt, orb, 20'000'000);
  const TrajectoryErrors e = EvaluateTrajectory(pairs, Alignment::kSe3);
  EXPECT_EQ(e.pairs, 2225u);
  // ORB-SLAM2 (RGB-D) publishes 0.009 m ATE RMSE on fr2/desk; this estimate gives 8.1 mm.
  EXPECT_NEAR(e.ate_rmse_m, 0.0081, 0.0005);
}

}  // namespace
}  // namespace dg::eval
