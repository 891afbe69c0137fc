#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "core/error.h"
#include "core/pose.h"
#include "tests/support/test_support.h"

namespace dg {
namespace {

using test::InputErrorMessage;

bool Contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// Row-major [R | t] with R = Rz(30 deg), t = (1, 2, 3).
void ValidMatrix(double m[12]) {
  const double c = std::cos(M_PI / 6.0);
  const double s = std::sin(M_PI / 6.0);
  const double values[12] = {c, -s, 0.0, 1.0, s, c, 0.0, 2.0, 0.0, 0.0, 1.0, 3.0};
  for (int i = 0; i < 12; ++i) m[i] = values[i];
}

double OrthonormalityError(const Eigen::Matrix3d& R) {
  return (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
}

TEST(PoseTest, PoseFrom3x4AcceptsValidRotation) {
  double m[12];
  ValidMatrix(m);
  const Pose T = PoseFrom3x4(m, "poses.txt", 4);
  EXPECT_EQ(T.translation(), Eigen::Vector3d(1.0, 2.0, 3.0));
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(T.linear()(r, c), m[r * 4 + c], 1e-15);
  }
  // Maps the x axis to (cos 30, sin 30, 0) and adds t.
  const Eigen::Vector3d p = T * Eigen::Vector3d(1.0, 0.0, 0.0);
  EXPECT_NEAR(p.x(), 1.0 + std::sqrt(3.0) / 2.0, 1e-15);
  EXPECT_NEAR(p.y(), 2.5, 1e-15);
  EXPECT_NEAR(p.z(), 3.0, 1e-15);
}

TEST(PoseTest, PoseFrom3x4ReorthonormalisesSlightlyPerturbedRotation) {
  double m[12];
  ValidMatrix(m);
  m[0] += 1e-6;
  m[5] -= 1e-6;
  m[9] += 1e-6;
  Eigen::Matrix3d input;
  input << m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10];
  ASSERT_GT(OrthonormalityError(input), 1e-7);  // the input really is not a rotation
  const Pose T = PoseFrom3x4(m, "poses.txt", 4);
  EXPECT_LT(OrthonormalityError(T.linear()), 1e-14);
  EXPECT_NEAR(T.linear().determinant(), 1.0, 1e-14);
  EXPECT_LT((T.linear() - input).cwiseAbs().maxCoeff(), 2e-6);
  EXPECT_EQ(T.translation(), Eigen::Vector3d(1.0, 2.0, 3.0));
}

TEST(PoseTest, PoseFrom3x4RejectsNonFinite) {
  double m[12];
  ValidMatrix(m);
  m[3] = std::nan("");
  std::string msg = InputErrorMessage([&] { PoseFrom3x4(m, "poses.txt", 7); });
  EXPECT_EQ(msg, "poses.txt:7: pose contains NaN or inf");
  ValidMatrix(m);
  m[5] = std::numeric_limits<double>::infinity();
  msg = InputErrorMessage([&] { PoseFrom3x4(m, "dir/poses.txt", 8); });
  EXPECT_EQ(msg, "dir/poses.txt:8: pose contains NaN or inf");
}

TEST(PoseTest, PoseFrom3x4RejectsClearlyNonOrthonormal) {
  double m[12];
  ValidMatrix(m);
  m[0] += 1e-2;
  const std::string msg = InputErrorMessage([&] { PoseFrom3x4(m, "poses.txt", 9); });
  EXPECT_EQ(msg.rfind("poses.txt:9: rotation is not orthonormal", 0), 0u) << msg;
  // A tolerance of 0.1 accepts the same matrix.
  EXPECT_NO_THROW(PoseFrom3x4(m, "poses.txt", 9, 0.1));
}

TEST(PoseTest, PoseFrom3x4RejectsReflection) {
  const double m[12] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0};  // orthonormal, det = -1
  const std::string msg = InputErrorMessage([&] { PoseFrom3x4(m, "calib.txt", 2); });
  EXPECT_TRUE(Contains(msg, "calib.txt:2:")) << msg;
  EXPECT_TRUE(Contains(msg, "det = -1")) << msg;
}

TEST(PoseTest, IsRotation) {
  EXPECT_TRUE(IsRotation(Eigen::Matrix3d::Identity()));
  EXPECT_FALSE(IsRotation(-Eigen::Matrix3d::Identity()));
  EXPECT_FALSE(IsRotation(2.0 * Eigen::Matrix3d::Identity()));
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  R(0, 1) = 5e-5;
  EXPECT_TRUE(IsRotation(R));
  EXPECT_FALSE(IsRotation(R, 1e-5));
  R(2, 2) = std::nan("");
  EXPECT_FALSE(IsRotation(R, 1.0));
}

TEST(PoseTest, PoseFromTranslationQuaternionTumOrder) {
  const double h = std::sqrt(0.5);
  // qx qy qz qw = (0, 0, sin 45, cos 45): 90 degrees about z.
  const Pose T = PoseFromTranslationQuaternion({1.0, 2.0, 3.0}, 0.0, 0.0, h, h, "gt.txt", 3);
  const Eigen::Vector3d p = T * Eigen::Vector3d(1.0, 0.0, 0.0);
  EXPECT_NEAR(p.x(), 1.0, 1e-15);
  EXPECT_NEAR(p.y(), 3.0, 1e-15);
  EXPECT_NEAR(p.z(), 3.0, 1e-15);
  // qx = 1: 180 degrees about x maps y to -y; a wrong (w first) order would give the identity.
  const Pose flip_x =
      PoseFromTranslationQuaternion({0.0, 0.0, 0.0}, 1.0, 0.0, 0.0, 0.0, "gt.txt", 4);
  EXPECT_NEAR((flip_x.linear() * Eigen::Vector3d::UnitY() + Eigen::Vector3d::UnitY()).norm(), 0.0,
              1e-15);
}

TEST(PoseTest, PoseFromTranslationQuaternionNormalisesWithinTolerance) {
  // |q| = 1.0005: accepted with the default tolerance 1e-3 and normalised.
  const Pose T = PoseFromTranslationQuaternion({0.0, 0.0, 0.0}, 0.0, 0.0, 0.0, 1.0005, "gt.txt", 3);
  EXPECT_LT((T.linear() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(PoseTest, PoseFromTranslationQuaternionRejectsBadInput) {
  std::string msg = InputErrorMessage([] {
    PoseFromTranslationQuaternion({0.0, 0.0, 0.0}, 0.0, 0.0, 0.0, 1.01, "gt.txt", 12);
  });
  EXPECT_EQ(msg.rfind("gt.txt:12: quaternion is not unit length", 0), 0u) << msg;
  msg = InputErrorMessage([] {
    PoseFromTranslationQuaternion({0.0, std::nan(""), 0.0}, 0.0, 0.0, 0.0, 1.0, "gt.txt", 13);
  });
  EXPECT_EQ(msg, "gt.txt:13: pose contains NaN or inf");
  msg = InputErrorMessage([] {
    PoseFromTranslationQuaternion({0.0, 0.0, 0.0}, std::numeric_limits<double>::infinity(), 0.0,
                                  0.0, 1.0, "gt.txt", 14);
  });
  EXPECT_EQ(msg, "gt.txt:14: pose contains NaN or inf");
}

TEST(PoseTest, RotationAngleRadHandCases) {
  EXPECT_DOUBLE_EQ(RotationAngleRad(Pose::Identity()), 0.0);
  Pose T = Pose::Identity();
  T.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1.0, 2.0, -2.0).normalized()).matrix();
  T.translation() = Eigen::Vector3d(5.0, 6.0, 7.0);  // translation does not matter
  EXPECT_NEAR(RotationAngleRad(T), 0.3, 1e-15);
  T.linear() = Eigen::AngleAxisd(-0.3, Eigen::Vector3d::UnitZ()).matrix();
  EXPECT_NEAR(RotationAngleRad(T), 0.3, 1e-15);  // angles are unsigned
  T.linear() = Eigen::AngleAxisd(M_PI / 2.0, Eigen::Vector3d::UnitX()).matrix();
  EXPECT_NEAR(RotationAngleRad(T), M_PI / 2.0, 1e-15);
  T.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()).matrix();
  EXPECT_NEAR(RotationAngleRad(T), M_PI, 1e-15);
}

TEST(PoseTest, RotationAngleRadIsAccurateForSmallAngles) {
  // Pose errors after bundle adjustment are small; the angle must not drown in rounding.
  for (double angle : {1e-4, 1e-6, 1e-8, 1e-10}) {
    Pose T = Pose::Identity();
    T.linear() = Eigen::AngleAxisd(angle, Eigen::Vector3d(0.0, 0.6, 0.8)).matrix();
    EXPECT_NEAR(RotationAngleRad(T), angle, 1e-6 * angle) << "angle " << angle;
  }
}

}  // namespace
}  // namespace dg
