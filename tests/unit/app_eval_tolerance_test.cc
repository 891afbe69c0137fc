// `dualgrid eval traj` checks rotations with the dataset readers' tolerance
// (kDatasetRotationTolerance, io/dataset_reader.h): pose files rounded like 7-Scenes'
// (|R^T R - I| up to ~5e-4) evaluate, a rotation off by more is still one clear error line.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include "tests/support/test_support.h"

namespace dg::test {
namespace {

using ::testing::HasSubstr;

std::string Dualgrid() { return BinaryPath("dualgrid"); }

// Writes a KITTI pose file of `n` poses moving along z whose rotation is (1 + scale_error) * R,
// R a small rotation about y: |R^T R - I| = 2 scale_error + scale_error^2.
void WriteKitti(const std::string& path, int n, double scale_error) {
  std::ofstream out(path);
  for (int i = 0; i < n; ++i) {
    const double a = 0.01 * i, s = 1.0 + scale_error;
    const double c = std::cos(a) * s, sn = std::sin(a) * s;
    char line[512];
    std::snprintf(line, sizeof line, "%.9f 0 %.9f 0 0 %.9f 0 0 %.9f 0 %.9f %.9f\n", c, sn, s, -sn,
                  c, 1.0 * i);
    out << line;
  }
}

TEST(EvalTrajTolerance, RotationsRoundedLike7ScenesAreAccepted) {
  TempDir dir;
  WriteKitti(dir / "gt.txt", 10, 3e-4);  // |R^T R - I| = 6e-4: above 1e-4, below 1e-3
  std::string out;
  EXPECT_EQ(RunCommand(Dualgrid() + " eval traj --gt " + dir / "gt.txt" + " --est " +
                           dir / "gt.txt" + " --no-plots --out " + dir / "eval",
                       &out),
            0)
      << out;
  EXPECT_THAT(out, HasSubstr("ATE rmse 0.0000 m"));
}

TEST(EvalTrajTolerance, RotationsBeyondTheDatasetToleranceAreOneLineErrors) {
  TempDir dir;
  WriteKitti(dir / "gt.txt", 10, 0.0);
  WriteKitti(dir / "est.txt", 10, 2e-3);  // 4e-3 > 1e-3
  std::string out;
  EXPECT_EQ(RunCommand(Dualgrid() + " eval traj --gt " + dir / "gt.txt" + " --est " +
                           dir / "est.txt" + " --no-plots --out " + dir / "eval",
                       &out),
            2)
      << out;
  EXPECT_THAT(out, HasSubstr("est.txt"));
}

TEST(EvalTrajTolerance, SevenScenesPosesEvaluateAgainstThemselves) {
  DG_REQUIRE_DATA(path, "7scenes-redkitchen-500");
  TempDir dir;
  std::ofstream kitti(dir / "gt.txt");
  for (int i = 0; i < 50; ++i) {
    char name[64];
    std::snprintf(name, sizeof name, "/frame-%06d.pose.txt", i);
    std::ifstream in(path + name);
    ASSERT_TRUE(in.good()) << path + name;
    double m[16];
    for (double& v : m) in >> v;
    for (int k = 0; k < 12; ++k) kitti << m[k] << (k == 11 ? '\n' : ' ');
  }
  kitti.close();
  std::string out;
  EXPECT_EQ(RunCommand(Dualgrid() + " eval traj --gt " + dir / "gt.txt" + " --est " +
                           dir / "gt.txt" + " --no-plots --out " + dir / "eval",
                       &out),
            0)
      << out;
}

}  // namespace
}  // namespace dg::test
