#include <gtest/gtest.h>

#include <string>

#include "core/error.h"
#include "core/trajectory.h"
#include "tests/support/test_support.h"

namespace dg {
namespace {

using test::InputErrorMessage;

Pose Translation(double x, double y, double z) {
  Pose T = Pose::Identity();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

// Poses at 1000, 2000, 3000 ns.
Trajectory ThreePoses() {
  Trajectory t;
  t.Add(1000, Translation(0, 0, 0));
  t.Add(2000, Translation(1, 0, 0));
  t.Add(3000, Translation(2, 0, 0));
  return t;
}

TEST(TrajectoryTest, BasicAccessors) {
  Trajectory t;
  EXPECT_TRUE(t.empty());
  t = ThreePoses();
  EXPECT_FALSE(t.empty());
  ASSERT_EQ(t.size(), 3u);
  EXPECT_EQ(t[1].t_ns, 2000);
  EXPECT_EQ(t[2].T_w_c.translation().x(), 2.0);
  EXPECT_EQ(t.poses().size(), 3u);
}

TEST(TrajectoryTest, NearestExact) {
  const Trajectory t = ThreePoses();
  EXPECT_EQ(t.Nearest(1000, 0), std::optional<std::size_t>(0));
  EXPECT_EQ(t.Nearest(2000, 0), std::optional<std::size_t>(1));
  EXPECT_EQ(t.Nearest(3000, 0), std::optional<std::size_t>(2));
}

TEST(TrajectoryTest, NearestWithinTolerance) {
  const Trajectory t = ThreePoses();
  EXPECT_EQ(t.Nearest(2400, 400), std::optional<std::size_t>(1));  // boundary is inclusive
  EXPECT_EQ(t.Nearest(2600, 400), std::optional<std::size_t>(2));  // nearer to 3000
  EXPECT_EQ(t.Nearest(1499, 1000), std::optional<std::size_t>(0));
  EXPECT_EQ(t.Nearest(1501, 1000), std::optional<std::size_t>(1));
}

TEST(TrajectoryTest, NearestOutsideTolerance) {
  const Trajectory t = ThreePoses();
  EXPECT_FALSE(t.Nearest(2401, 400).has_value());
  EXPECT_FALSE(t.Nearest(1500, 499).has_value());
}

TEST(TrajectoryTest, NearestBeforeFirstAndAfterLast) {
  const Trajectory t = ThreePoses();
  EXPECT_EQ(t.Nearest(900, 100), std::optional<std::size_t>(0));
  EXPECT_FALSE(t.Nearest(899, 100).has_value());
  EXPECT_EQ(t.Nearest(-5, 1005), std::optional<std::size_t>(0));
  EXPECT_EQ(t.Nearest(3100, 100), std::optional<std::size_t>(2));
  EXPECT_FALSE(t.Nearest(3101, 100).has_value());
  EXPECT_FALSE(Trajectory().Nearest(0, 1'000'000).has_value());
}

TEST(TrajectoryTest, NearestWithRealTimestamps) {
  Trajectory t;
  const TimeNs t0 = 1'305'031'102'175'304'000;
  for (TimeNs i = 0; i < 100; ++i) t.Add(t0 + i * 33'333'333, Pose::Identity());
  EXPECT_EQ(t.Nearest(t0 + TimeNs{50} * 33'333'333 + 10'000'000, 20'000'000),
            std::optional<std::size_t>(50));
  EXPECT_EQ(t.Nearest(t0 + TimeNs{50} * 33'333'333 + 20'000'000, 20'000'000),
            std::optional<std::size_t>(51));
}

TEST(TrajectoryTest, CheckStrictlyIncreasingAcceptsIncreasing) {
  EXPECT_NO_THROW(ThreePoses().CheckStrictlyIncreasing("gt.txt"));
  EXPECT_NO_THROW(Trajectory().CheckStrictlyIncreasing("gt.txt"));
}

TEST(TrajectoryTest, CheckStrictlyIncreasingReportsDuplicate) {
  Trajectory t = ThreePoses();
  t.Add(3000, Pose::Identity());
  EXPECT_EQ(InputErrorMessage([&] { t.CheckStrictlyIncreasing("gt.txt"); }),
            "gt.txt:4: duplicate timestamp");
  // With a line map, the file line of the offending entry is reported.
  EXPECT_EQ(InputErrorMessage([&] {
              t.CheckStrictlyIncreasing("gt.txt", {4, 5, 7, 12});
            }),
            "gt.txt:12: duplicate timestamp");
}

TEST(TrajectoryTest, CheckStrictlyIncreasingReportsDecrease) {
  Trajectory t;
  t.Add(1000, Pose::Identity());
  t.Add(3000, Pose::Identity());
  t.Add(2000, Pose::Identity());
  t.Add(4000, Pose::Identity());
  const std::string msg = InputErrorMessage([&] { t.CheckStrictlyIncreasing("traj.txt"); });
  EXPECT_EQ(msg, "traj.txt:3: timestamps are not increasing (earlier than the previous entry)");
  EXPECT_EQ(InputErrorMessage([&] {
              t.CheckStrictlyIncreasing("traj.txt", {2, 3, 5, 6});
            }).rfind("traj.txt:5: ", 0),
            0u);
}

TEST(TrajectoryTest, LengthM) {
  Trajectory t;
  EXPECT_EQ(t.LengthM(), 0.0);
  t.Add(0, Translation(0, 0, 0));
  EXPECT_EQ(t.LengthM(), 0.0);
  t.Add(1, Translation(3, 4, 0));   // 5 m
  t.Add(2, Translation(3, 4, 12));  // 12 m
  t.Add(3, Translation(3, 4, 12));  // 0 m
  t.Add(4, Translation(0, 0, 12));  // 5 m
  EXPECT_DOUBLE_EQ(t.LengthM(), 22.0);
}

}  // namespace
}  // namespace dg
