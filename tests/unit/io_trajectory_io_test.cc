// Trajectory files: parsing of every format, detection, errors naming file and line, round trips
// through the writers, and the real files of trajectories/ and kitti-gt-poses/.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>

#include "core/error.h"
#include "io/trajectory_io.h"
#include "tests/support/test_support.h"
#include "tests/unit/io_reader_test_util.h"

namespace dg::test {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;

std::string ReadError(const std::string& path, const TrajectoryReadOptions& options = {}) {
  return InputErrorMessage([&] { ReadTrajectory(path, options); });
}

Trajectory RandomTrajectory(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Trajectory trajectory;
  TimeNs t = 1'305'031'102'160'407'123;
  for (std::size_t i = 0; i < n; ++i) {
    Pose T = Pose::Identity();
    T.linear() = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
    T.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng)) * 300.0;
    trajectory.Add(t, T);
    t += 33'333'333 + static_cast<TimeNs>(i);
  }
  return trajectory;
}

void ExpectSamePoses(const Trajectory& a, const Trajectory& b, double tolerance, bool times) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (times) {
      EXPECT_EQ(a[i].t_ns, b[i].t_ns) << i;
    }
    EXPECT_LT((a[i].T_w_c.linear() - b[i].T_w_c.linear()).cwiseAbs().maxCoeff(), tolerance) << i;
    EXPECT_LT((a[i].T_w_c.translation() - b[i].T_w_c.translation()).norm(),
              tolerance * (1.0 + a[i].T_w_c.translation().norm()))
        << i;
  }
}

// ---- time parsing ----

TEST(TrajectoryTime, ParsesDecimalSecondsExactly) {
  EXPECT_EQ(ParseSecondsToNs("1305031102.160407", "f", 1, "t"), 1'305'031'102'160'407'000);
  EXPECT_EQ(ParseSecondsToNs("0", "f", 1, "t"), 0);
  EXPECT_EQ(ParseSecondsToNs("0.1037359", "f", 1, "t"), 103'735'900);
  EXPECT_EQ(ParseSecondsToNs("-2.5", "f", 1, "t"), -2'500'000'000);
  EXPECT_EQ(ParseSecondsToNs("+.5", "f", 1, "t"), 500'000'000);
  EXPECT_EQ(ParseSecondsToNs("7.", "f", 1, "t"), 7'000'000'000);
  EXPECT_EQ(ParseSecondsToNs("1.0000000004", "f", 1, "t"), 1'000'000'000);
  EXPECT_EQ(ParseSecondsToNs("1.0000000005", "f", 1, "t"), 1'000'000'001);
  EXPECT_EQ(ParseSecondsToNs("1.044989e-01", "f", 1, "t"), 104'498'900);
  EXPECT_EQ(ParseSecondsToNs("1.403715529112143517e+09", "f", 1, "t"),
            SecondsToNs(1.403715529112143517e+09));
}

TEST(TrajectoryTime, RejectsGarbageWithFileAndLine) {
  EXPECT_THAT(InputErrorMessage([] { ParseSecondsToNs("12a", "times.txt", 4, "time"); }),
              AllOf(HasSubstr("times.txt:4"), HasSubstr("12a")));
  EXPECT_THAT(InputErrorMessage([] { ParseSecondsToNs("nan", "times.txt", 2, "time"); }),
              HasSubstr("times.txt:2"));
  EXPECT_THAT(InputErrorMessage([] { ParseSecondsToNs("99999999999", "times.txt", 3, "time"); }),
              AllOf(HasSubstr("times.txt:3"), HasSubstr("out of range")));
}

TEST(TrajectoryTime, FormatsNsExactly) {
  EXPECT_EQ(FormatNsAsSeconds(1'305'031'102'160'407'000), "1305031102.160407000");
  EXPECT_EQ(FormatNsAsSeconds(5), "0.000000005");
  EXPECT_EQ(FormatNsAsSeconds(-1'500'000'000), "-1.500000000");
}

TEST(TrajectoryFormatNames, RoundTrip) {
  for (TrajectoryFormat f :
       {TrajectoryFormat::kAuto, TrajectoryFormat::kKitti, TrajectoryFormat::kKittiStamped,
        TrajectoryFormat::kTum, TrajectoryFormat::kEuroc}) {
    EXPECT_EQ(ParseTrajectoryFormat(TrajectoryFormatName(f)), f);
  }
  EXPECT_THAT(InputErrorMessage([] { ParseTrajectoryFormat("vicon"); }), HasSubstr("vicon"));
}

// ---- detection and reading ----

TEST(TrajectoryRead, DetectsEachFormat) {
  TempDir dir;
  WriteTextFile(dir / "k.txt", KittiPoseLine(0) + "\n");
  WriteTextFile(dir / "ks.txt", "0.5 " + KittiPoseLine(0) + "\n");
  WriteTextFile(dir / "t.txt", "# header\n1.0 0 0 0 0 0 0 1\n");
  WriteTextFile(dir / "e.csv", "#timestamp [ns],p_x,p_y,p_z,q_w,q_x,q_y,q_z\n100,0,0,0,1,0,0,0\n");
  EXPECT_EQ(DetectTrajectoryFormat(dir / "k.txt"), TrajectoryFormat::kKitti);
  EXPECT_EQ(DetectTrajectoryFormat(dir / "ks.txt"), TrajectoryFormat::kKittiStamped);
  EXPECT_EQ(DetectTrajectoryFormat(dir / "t.txt"), TrajectoryFormat::kTum);
  EXPECT_EQ(DetectTrajectoryFormat(dir / "e.csv"), TrajectoryFormat::kEuroc);
}

TEST(TrajectoryRead, UndetectableFormatNamesLine) {
  TempDir dir;
  WriteTextFile(dir / "x.txt", "# comment\n1 2 3 4 5\n");
  EXPECT_THAT(ReadError(dir / "x.txt"), AllOf(HasSubstr("x.txt:2"), HasSubstr("5 fields")));
}

TEST(TrajectoryRead, EmptyFile) {
  TempDir dir;
  WriteTextFile(dir / "x.txt", "# only a comment\n");
  EXPECT_THAT(ReadError(dir / "x.txt"), HasSubstr("x.txt"));
}

TEST(TrajectoryRead, MissingFile) {
  TempDir dir;
  EXPECT_THAT(ReadError(dir / "none.txt"), HasSubstr("none.txt"));
}

TEST(TrajectoryRead, KittiWithoutTimesIsTenHertz) {
  TempDir dir;
  WriteTextFile(dir / "k.txt",
                KittiPoseLine(0) + "\n" + KittiPoseLine(1) + "\n" + KittiPoseLine(2));
  TrajectoryFileInfo info;
  const Trajectory t = ReadTrajectory(dir / "k.txt", {}, &info);
  EXPECT_EQ(info.format, TrajectoryFormat::kKitti);
  EXPECT_FALSE(info.has_timestamps);
  ASSERT_EQ(t.size(), 3u);
  EXPECT_EQ(t[2].t_ns, 200'000'000);
  EXPECT_DOUBLE_EQ(t[2].T_w_c.translation().z(), 2.0);
  EXPECT_EQ(info.lines, (std::vector<int>{1, 2, 3}));
}

TEST(TrajectoryRead, KittiWithTimesFile) {
  TempDir dir;
  WriteTextFile(dir / "k.txt", KittiPoseLine(0) + "\n" + KittiPoseLine(1) + "\n");
  WriteTextFile(dir / "times.txt", "0.000000e+00\n1.037359e-01\n");
  TrajectoryReadOptions options;
  options.times_path = dir / "times.txt";
  TrajectoryFileInfo info;
  const Trajectory t = ReadTrajectory(dir / "k.txt", options, &info);
  EXPECT_TRUE(info.has_timestamps);
  EXPECT_EQ(t[1].t_ns, 103'735'900);
}

TEST(TrajectoryRead, KittiTimesCountDiffers) {
  TempDir dir;
  WriteTextFile(dir / "k.txt", KittiPoseLine(0) + "\n" + KittiPoseLine(1) + "\n");
  WriteTextFile(dir / "times.txt", "0\n0.1\n0.2\n");
  TrajectoryReadOptions options;
  options.times_path = dir / "times.txt";
  EXPECT_THAT(ReadError(dir / "k.txt", options),
              AllOf(HasSubstr("times.txt"), HasSubstr("3 times")));
}

TEST(TrajectoryRead, TumWithCommentsAndCrlf) {
  TempDir dir;
  WriteTextFile(dir / "t.txt",
                "# ground truth\r\n1305031098.6659 1 2 3 0 0 0 1\r\n\r\n1305031098.6758 1 2 4 0 0 "
                "0.7071068 0.7071068\r\n");
  TrajectoryFileInfo info;
  const Trajectory t = ReadTrajectory(dir / "t.txt", {}, &info);
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(info.lines, (std::vector<int>{2, 4}));
  EXPECT_EQ(t[0].t_ns, 1'305'031'098'665'900'000);
  EXPECT_EQ(t[1].T_w_c.translation(), Eigen::Vector3d(1, 2, 4));
  // 90 degrees about z: x axis goes to y.
  EXPECT_TRUE(
      (t[1].T_w_c.linear() * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitY(), 1e-6));
}

TEST(TrajectoryRead, EurocQuaternionIsWFirstAndTimeInNs) {
  TempDir dir;
  WriteTextFile(dir / "e.csv",
                "#timestamp [ns],p_x [m],p_y [m],p_z [m],q_w [],q_x [],q_y [],q_z [],v_x\n"
                "1403715524907143168,0.5,1.5,2.5,0.7071068,0,0,0.7071068,0.1\n"
                "1403715524912143104, 0.6, 1.5, 2.5, 1, 0, 0, 0, 0.1\n");
  const Trajectory t = ReadTrajectory(dir / "e.csv");
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[0].t_ns, 1403715524907143168);
  EXPECT_EQ(t[0].T_w_c.translation(), Eigen::Vector3d(0.5, 1.5, 2.5));
  EXPECT_TRUE(
      (t[0].T_w_c.linear() * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitY(), 1e-6));
  EXPECT_TRUE(t[1].T_w_c.linear().isIdentity(1e-12));
}

TEST(TrajectoryReadErrors, WrongFieldCount) {
  TempDir dir;
  WriteTextFile(dir / "t.txt", "1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 1\n");
  EXPECT_THAT(ReadError(dir / "t.txt"),
              AllOf(HasSubstr("t.txt:2"), HasSubstr("expected 8 fields")));
}

TEST(TrajectoryReadErrors, MalformedNumber) {
  TempDir dir;
  WriteTextFile(dir / "t.txt", "1.0 0 0 0 0 0 0 1\n2.0 0 0 0,5 0 0 0 1\n");
  EXPECT_THAT(ReadError(dir / "t.txt"), AllOf(HasSubstr("t.txt:2"), HasSubstr("0,5")));
}

TEST(TrajectoryReadErrors, NaNInPose) {
  TempDir dir;
  WriteTextFile(dir / "k.txt", KittiPoseLine(0) + "\n1 0 0 nan 0 1 0 0 0 0 1 0\n");
  EXPECT_THAT(ReadError(dir / "k.txt"), AllOf(HasSubstr("k.txt:2"), HasSubstr("NaN")));
}

TEST(TrajectoryReadErrors, RotationNotOrthonormal) {
  TempDir dir;
  WriteTextFile(dir / "k.txt", "2 0 0 0 0 1 0 0 0 0 1 0\n");
  EXPECT_THAT(ReadError(dir / "k.txt"), AllOf(HasSubstr("k.txt:1"), HasSubstr("orthonormal")));
}

TEST(TrajectoryReadErrors, QuaternionNotUnit) {
  TempDir dir;
  WriteTextFile(dir / "t.txt", "1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0.5 0 0 1\n");
  EXPECT_THAT(ReadError(dir / "t.txt"), AllOf(HasSubstr("t.txt:2"), HasSubstr("unit")));
}

TEST(TrajectoryReadErrors, TimestampsNotIncreasing) {
  TempDir dir;
  WriteTextFile(dir / "t.txt", "# c\n1.0 0 0 0 0 0 0 1\n3.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n");
  EXPECT_THAT(ReadError(dir / "t.txt"), AllOf(HasSubstr("t.txt:4"), HasSubstr("not increasing")));
}

TEST(TrajectoryReadErrors, DuplicateTimestamps) {
  TempDir dir;
  WriteTextFile(dir / "e.csv", "#t\n100,0,0,0,1,0,0,0\n100,0,0,0,1,0,0,0\n");
  EXPECT_THAT(ReadError(dir / "e.csv"), AllOf(HasSubstr("e.csv:3"), HasSubstr("duplicate")));
}

TEST(TrajectoryReadErrors, MixedFieldCountsInKitti) {
  TempDir dir;
  WriteTextFile(dir / "k.txt", KittiPoseLine(0) + "\n0.1 " + KittiPoseLine(1) + "\n");
  EXPECT_THAT(ReadError(dir / "k.txt"),
              AllOf(HasSubstr("k.txt:2"), HasSubstr("expected 12 fields")));
}

// ---- writing ----

TEST(TrajectoryWrite, TumRoundTrip) {
  TempDir dir;
  const Trajectory original = RandomTrajectory(50, 1);
  WriteTrajectory(dir / "t.txt", original, TrajectoryFormat::kTum);
  TrajectoryFileInfo info;
  const Trajectory back = ReadTrajectory(dir / "t.txt", {}, &info);
  EXPECT_EQ(info.format, TrajectoryFormat::kTum);
  ExpectSamePoses(original, back, 1e-7, /*times=*/true);
}

TEST(TrajectoryWrite, KittiRoundTripWithTimesFile) {
  TempDir dir;
  const Trajectory original = RandomTrajectory(50, 2);
  WriteTrajectory(dir / "k.txt", original, TrajectoryFormat::kKitti);
  WriteTimesFile(dir / "times.txt", original);
  TrajectoryReadOptions options;
  options.times_path = dir / "times.txt";
  TrajectoryFileInfo info;
  const Trajectory back = ReadTrajectory(dir / "k.txt", options, &info);
  EXPECT_EQ(info.format, TrajectoryFormat::kKitti);
  ExpectSamePoses(original, back, 1e-7, /*times=*/true);
}

TEST(TrajectoryWrite, KittiStampedRoundTrip) {
  TempDir dir;
  const Trajectory original = RandomTrajectory(20, 3);
  WriteTrajectory(dir / "ks.txt", original, TrajectoryFormat::kKittiStamped);
  TrajectoryFileInfo info;
  const Trajectory back = ReadTrajectory(dir / "ks.txt", {}, &info);
  EXPECT_EQ(info.format, TrajectoryFormat::kKittiStamped);
  ExpectSamePoses(original, back, 1e-7, /*times=*/true);
}

TEST(TrajectoryWrite, EurocRoundTrip) {
  TempDir dir;
  const Trajectory original = RandomTrajectory(20, 4);
  WriteTrajectory(dir / "e.csv", original, TrajectoryFormat::kEuroc);
  TrajectoryFileInfo info;
  const Trajectory back = ReadTrajectory(dir / "e.csv", {}, &info);
  EXPECT_EQ(info.format, TrajectoryFormat::kEuroc);
  ExpectSamePoses(original, back, 1e-7, /*times=*/true);
}

TEST(TrajectoryWrite, TumLinesAreCompact) {
  TempDir dir;
  Trajectory t;
  t.Add(1'500'000'000, Pose::Identity());
  WriteTrajectory(dir / "t.txt", t, TrajectoryFormat::kTum);
  EXPECT_EQ(ReadAll(dir / "t.txt"),
            "# timestamp tx ty tz qx qy qz qw\n1.500000000 0 0 0 0 0 0 1\n");
}

TEST(TrajectoryWrite, UnwritableFolderNamesPath) {
  TempDir dir;
  const std::string path = dir / "missing/sub/t.txt";
  EXPECT_THAT(InputErrorMessage(
                  [&] { WriteTrajectory(path, RandomTrajectory(2, 5), TrajectoryFormat::kTum); }),
              HasSubstr(path));
}

// ---- real files ----

std::string TrajectoryFile(const std::string& dir, const char* name) { return dir + "/" + name; }

TEST(TrajectoryRealData, KittiGroundTruthWithTimes) {
  DG_REQUIRE_DATA(dir, "trajectories");
  TrajectoryReadOptions options;
  options.times_path = TrajectoryFile(dir, "KITTI_00_gt_times.txt");
  TrajectoryFileInfo info;
  const Trajectory t = ReadTrajectory(TrajectoryFile(dir, "KITTI_00_gt.txt"), options, &info);
  EXPECT_EQ(info.format, TrajectoryFormat::kKitti);
  ASSERT_EQ(t.size(), 4541u);
  EXPECT_TRUE(t[0].T_w_c.isApprox(Pose::Identity(), 1e-6));
  // Line 2: "... -4.690294e-02 ... -2.839928e-02 ... 8.586941e-01"; times line 2: 1.037359e-01.
  EXPECT_NEAR(t[1].T_w_c.translation().x(), -4.690294e-02, 1e-12);
  EXPECT_NEAR(t[1].T_w_c.translation().y(), -2.839928e-02, 1e-12);
  EXPECT_NEAR(t[1].T_w_c.translation().z(), 8.586941e-01, 1e-12);
  EXPECT_EQ(t[1].t_ns, 103'735'900);
  // Last line: tz = 9.696153e+01; last time 4.705816e+02 s.
  EXPECT_NEAR(t[4540].T_w_c.translation().z(), 96.96153, 1e-9);
  EXPECT_EQ(t[4540].t_ns, 470'581'600'000);
}

TEST(TrajectoryRealData, KittiOrbEstimate) {
  DG_REQUIRE_DATA(dir, "trajectories");
  const Trajectory t = ReadTrajectory(TrajectoryFile(dir, "KITTI_00_ORB.txt"));
  ASSERT_EQ(t.size(), 4541u);
  EXPECT_NEAR(t[1].T_w_c.translation().z(), 0.666445315, 1e-12);
}

TEST(TrajectoryRealData, TumOrbEstimate) {
  DG_REQUIRE_DATA(dir, "trajectories");
  TrajectoryFileInfo info;
  const Trajectory t = ReadTrajectory(TrajectoryFile(dir, "fr2_desk_ORB.txt"), {}, &info);
  EXPECT_EQ(info.format, TrajectoryFormat::kTum);
  ASSERT_EQ(t.size(), 2893u);
  EXPECT_EQ(t[0].t_ns, 1'311'868'164'363'181'000);
  EXPECT_TRUE(t[0].T_w_c.isApprox(Pose::Identity(), 1e-12));
  EXPECT_NEAR(t[1].T_w_c.translation().z(), -0.002009786, 1e-12);
  EXPECT_EQ(t[2892].t_ns, 1'311'868'263'185'529'000);
  EXPECT_NEAR(t[2892].T_w_c.translation().x(), 0.947602868, 1e-12);
}

TEST(TrajectoryRealData, TumGroundTruthWithHeader) {
  DG_REQUIRE_DATA(dir, "trajectories");
  TrajectoryFileInfo info;
  const Trajectory t =
      ReadTrajectory(TrajectoryFile(dir, "freiburg1_xyz-groundtruth.txt"), {}, &info);
  ASSERT_EQ(t.size(), 3000u);
  EXPECT_EQ(info.lines.front(), 4);  // three header comment lines
  EXPECT_EQ(t[0].t_ns, 1'305'031'098'665'900'000);
  EXPECT_EQ(t[0].T_w_c.translation(), Eigen::Vector3d(1.3563, 0.6305, 1.6380));
  const Eigen::Quaterniond q(t[0].T_w_c.linear());
  const Eigen::Quaterniond expected =
      Eigen::Quaterniond(-0.3986, 0.6132, 0.5962, -0.3311).normalized();
  EXPECT_NEAR(std::abs(q.dot(expected)), 1.0, 1e-9);
}

TEST(TrajectoryRealData, EurocGroundTruth) {
  DG_REQUIRE_DATA(dir, "trajectories");
  TrajectoryFileInfo info;
  const Trajectory t = ReadTrajectory(TrajectoryFile(dir, "V102_groundtruth.csv"), {}, &info);
  EXPECT_EQ(info.format, TrajectoryFormat::kEuroc);
  ASSERT_EQ(t.size(), 16702u);
  EXPECT_EQ(t[0].t_ns, 1403715524907143168);
  EXPECT_EQ(t[0].T_w_c.translation(), Eigen::Vector3d(0.515356, 1.996773, 0.971104));
  const Eigen::Quaterniond q(t[0].T_w_c.linear());
  const Eigen::Quaterniond expected =
      Eigen::Quaterniond(0.161996, 0.789985, -0.205376, 0.554528).normalized();
  EXPECT_NEAR(std::abs(q.dot(expected)), 1.0, 1e-9);
  EXPECT_EQ(t[16701].t_ns, 1403715608412143104);
}

TEST(TrajectoryRealData, StampedKittiEqualsGroundTruthPlusTimes) {
  DG_REQUIRE_DATA(poses_dir, "kitti-gt-poses");
  DG_REQUIRE_DATA(dir, "trajectories");
  TrajectoryFileInfo info;
  const Trajectory stamped = ReadTrajectory(poses_dir + "/00.txt", {}, &info);
  EXPECT_EQ(info.format, TrajectoryFormat::kKittiStamped);
  ASSERT_EQ(stamped.size(), 4541u);
  EXPECT_EQ(stamped[1].t_ns, 103'735'900);  // "0.1037359 0.9999978 ..."
  EXPECT_NEAR(stamped[4540].T_w_c.translation().z(), 96.96153, 1e-9);
  TrajectoryReadOptions options;
  options.times_path = TrajectoryFile(dir, "KITTI_00_gt_times.txt");
  const Trajectory gt = ReadTrajectory(TrajectoryFile(dir, "KITTI_00_gt.txt"), options);
  ExpectSamePoses(gt, stamped, 1e-12, /*times=*/true);
}

TEST(TrajectoryRealData, RoundTripOfKittiGroundTruth) {
  DG_REQUIRE_DATA(dir, "trajectories");
  const Trajectory gt = ReadTrajectory(TrajectoryFile(dir, "KITTI_00_gt.txt"));
  TempDir out;
  WriteTrajectory(out / "00.txt", gt, TrajectoryFormat::kKittiStamped);
  ExpectSamePoses(gt, ReadTrajectory(out / "00.txt"), 1e-7, /*times=*/true);
}

}  // namespace
}  // namespace dg::test
