#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "core/camera.h"
#include "core/error.h"
#include "tests/support/test_support.h"

namespace dg {
namespace {

using test::InputErrorMessage;

Camera TestCamera() {
  Camera c;
  c.fx = 500.0;
  c.fy = 400.0;
  c.cx = 320.0;
  c.cy = 240.0;
  c.width = 640;
  c.height = 480;
  return c;
}

// The message of the InputError `f` throws; fails the test if it throws nothing.
TEST(CameraTest, ProjectHandComputed) {
  const Camera c = TestCamera();
  // u = 500 * 1 / 4 + 320 = 445, v = 400 * -2 / 4 + 240 = 40.
  const Eigen::Vector2d uv = c.Project(Eigen::Vector3d(1.0, -2.0, 4.0));
  EXPECT_DOUBLE_EQ(uv.x(), 445.0);
  EXPECT_DOUBLE_EQ(uv.y(), 40.0);
  const Eigen::Vector3d p = c.Unproject(445.0, 40.0, 4.0);
  EXPECT_DOUBLE_EQ(p.x(), 1.0);
  EXPECT_DOUBLE_EQ(p.y(), -2.0);
  EXPECT_DOUBLE_EQ(p.z(), 4.0);
  // The principal point is the image of the optical axis.
  const Eigen::Vector2d axis = c.Project(Eigen::Vector3d(0.0, 0.0, 7.0));
  EXPECT_DOUBLE_EQ(axis.x(), 320.0);
  EXPECT_DOUBLE_EQ(axis.y(), 240.0);
}

TEST(CameraTest, UnprojectProjectRoundTrip) {
  const Camera c = TestCamera();
  for (double u : {0.0, 12.25, 319.5, 639.0}) {
    for (double v : {0.0, 100.75, 479.0}) {
      for (double z : {0.3, 2.0, 55.5}) {
        const Eigen::Vector3d p = c.Unproject(u, v, z);
        EXPECT_DOUBLE_EQ(p.z(), z);
        const Eigen::Vector2d uv = c.Project(p);
        EXPECT_NEAR(uv.x(), u, 1e-12);
        EXPECT_NEAR(uv.y(), v, 1e-12);
      }
    }
  }
}

TEST(CameraTest, KMatrix) {
  const Eigen::Matrix3d K = TestCamera().K();
  Eigen::Matrix3d expected;
  expected << 500, 0, 320, 0, 400, 240, 0, 0, 1;
  EXPECT_EQ(K, expected);
}

TEST(CameraTest, InImageBoundaries) {
  const Camera c = TestCamera();  // 640 x 480: pixel areas span [-0.5, 639.5) x [-0.5, 479.5)
  EXPECT_TRUE(c.InImage({0.0, 0.0}));
  EXPECT_TRUE(c.InImage({-0.5, -0.5}));
  EXPECT_TRUE(c.InImage({639.0, 479.0}));
  EXPECT_TRUE(c.InImage({639.49, 479.49}));
  EXPECT_FALSE(c.InImage({-0.5001, 10.0}));
  EXPECT_FALSE(c.InImage({10.0, -0.5001}));
  EXPECT_FALSE(c.InImage({639.5, 10.0}));
  EXPECT_FALSE(c.InImage({10.0, 479.5}));
  EXPECT_FALSE(c.InImage({640.0, 480.0}));
  EXPECT_FALSE(c.InImage({std::nan(""), 10.0}));
  EXPECT_FALSE(c.InImage({10.0, std::nan("")}));
}

TEST(CameraTest, CheckAcceptsValidCamera) { EXPECT_NO_THROW(TestCamera().Check()); }

TEST(CameraTest, CheckNamesTheBadKey) {
  {
    Camera c = TestCamera();
    c.fx = 0.0;
    const std::string m = InputErrorMessage([&] { c.Check("calib.txt"); });
    EXPECT_EQ(m.rfind("calib.txt: key 'fx': must be a finite positive number", 0), 0u) << m;
  }
  {
    Camera c = TestCamera();
    c.fy = -3.0;
    EXPECT_NE(InputErrorMessage([&] { c.Check(); }).find("camera: key 'fy'"), std::string::npos);
  }
  {
    Camera c = TestCamera();
    c.fx = std::numeric_limits<double>::infinity();
    EXPECT_NE(InputErrorMessage([&] { c.Check(); }).find("key 'fx'"), std::string::npos);
  }
  {
    Camera c = TestCamera();
    c.cx = std::nan("");
    EXPECT_EQ(InputErrorMessage([&] { c.Check("cam"); }), "cam: key 'cx': must be finite");
  }
  {
    Camera c = TestCamera();
    c.cy = std::numeric_limits<double>::infinity();
    EXPECT_EQ(InputErrorMessage([&] { c.Check("cam"); }), "cam: key 'cy': must be finite");
  }
  {
    Camera c = TestCamera();
    c.width = 0;
    EXPECT_EQ(InputErrorMessage([&] { c.Check("cam"); }), "cam: key 'width': must be positive");
  }
  {
    Camera c = TestCamera();
    c.height = -1;
    EXPECT_EQ(InputErrorMessage([&] { c.Check("cam"); }), "cam: key 'height': must be positive");
  }
}

TEST(CameraTest, Equality) {
  Camera a = TestCamera();
  Camera b = TestCamera();
  EXPECT_TRUE(a == b);
  b.cy += 1e-9;
  EXPECT_FALSE(a == b);
  b = TestCamera();
  b.width = 641;
  EXPECT_FALSE(a == b);
}

StereoRig TestRig() {
  StereoRig rig;
  rig.left = TestCamera();
  rig.left.fx = 700.0;
  rig.right = rig.left;
  rig.baseline_m = 0.5;
  return rig;
}

TEST(StereoRigTest, DisparityToDepthHandCase) {
  const StereoRig rig = TestRig();
  // z = fx B / d = 700 * 0.5 / 35 = 10 m.
  EXPECT_DOUBLE_EQ(rig.DisparityToDepth(35.0), 10.0);
  EXPECT_DOUBLE_EQ(rig.DisparityToDepth(350.0), 1.0);
  EXPECT_DOUBLE_EQ(rig.DepthToDisparity(10.0), 35.0);
  EXPECT_NEAR(rig.DepthToDisparity(rig.DisparityToDepth(12.345)), 12.345, 1e-12);
}

TEST(StereoRigTest, NonPositiveDisparityGivesNaN) {
  const StereoRig rig = TestRig();
  EXPECT_TRUE(std::isnan(rig.DisparityToDepth(0.0)));
  EXPECT_TRUE(std::isnan(rig.DisparityToDepth(-0.0)));
  EXPECT_TRUE(std::isnan(rig.DisparityToDepth(-1.0)));
  EXPECT_TRUE(std::isnan(rig.DisparityToDepth(std::nan(""))));
  EXPECT_FALSE(std::isnan(rig.DisparityToDepth(1e-6)));
}

TEST(StereoRigTest, CheckNamesTheBadKey) {
  EXPECT_NO_THROW(TestRig().Check());
  StereoRig rig = TestRig();
  rig.baseline_m = 0.0;
  EXPECT_NE(InputErrorMessage([&] { rig.Check("calib.txt"); }).find("calib.txt: key 'baseline_m'"),
            std::string::npos);
  rig = TestRig();
  rig.right.fy = 0.0;
  EXPECT_NE(InputErrorMessage([&] { rig.Check("calib.txt"); }).find("key 'fy'"), std::string::npos);
}

}  // namespace
}  // namespace dg
