// Features and sparse stereo against known disparities: a textured left image, a right image
// warped by a known (fractional) disparity, and the triangulated depth z = fx B / d.

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "tracking/features.h"
#include "tracking/stereo_matcher.h"

namespace dg::tracking {
namespace {

// Blobs and edges at several scales, so that ORB finds corners everywhere.
cv::Mat TexturedImage(int width, int height, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  cv::Mat img(height, width, CV_32FC1, cv::Scalar(128));
  for (int i = 0; i < 1500; ++i) {
    const cv::Point c(static_cast<int>(u(rng) * width), static_cast<int>(u(rng) * height));
    const int r = 2 + static_cast<int>(u(rng) * 10);
    const double v = u(rng) * 255.0;
    if (i % 2) {
      cv::circle(img, c, r, cv::Scalar(v), -1, cv::LINE_AA);
    } else {
      cv::rectangle(img, cv::Rect(c.x, c.y, r * 2, r + 3), cv::Scalar(v), -1, cv::LINE_AA);
    }
  }
  cv::GaussianBlur(img, img, cv::Size(3, 3), 0.8);
  cv::Mat out;
  img.convertTo(out, CV_8UC1);
  return out;
}

// right(u, v) = left(u + d, v): a fronto-parallel plane at disparity d.
cv::Mat ShiftLeft(const cv::Mat& left, double d) {
  cv::Mat map_x(left.size(), CV_32FC1), map_y(left.size(), CV_32FC1);
  for (int v = 0; v < left.rows; ++v)
    for (int u = 0; u < left.cols; ++u) {
      map_x.at<float>(v, u) = static_cast<float>(u + d);
      map_y.at<float>(v, u) = static_cast<float>(v);
    }
  cv::Mat right;
  cv::remap(left, right, map_x, map_y, cv::INTER_CUBIC, cv::BORDER_REFLECT);
  return right;
}

StereoRig Rig(int w, int h) {
  StereoRig rig;
  rig.left = {718.856, 718.856, w / 2.0, h / 2.0, w, h};
  rig.right = rig.left;
  rig.baseline_m = 0.537;
  return rig;
}

TEST(TrackingFeatures, BucketingSpreadsKeypointsOverTheGrid) {
  // 1000 strong keypoints in one corner and 100 weak ones spread out: the bucket keeps the spread.
  std::vector<cv::KeyPoint> kps;
  for (int i = 0; i < 1000; ++i)
    kps.emplace_back(cv::Point2f(5.f + i % 30, 5.f + i / 30.f), 7.f, -1, 100.f + i);
  for (int i = 0; i < 100; ++i)
    kps.emplace_back(cv::Point2f(50.f + 50 * (i % 10), 50.f + 50 * (i / 10)), 7.f, -1, 1.f);
  const std::vector<int> keep = BucketKeypoints(kps, 600, 600, 50, 200);
  ASSERT_EQ(keep.size(), 200u);
  int spread = 0;
  for (int i : keep) spread += i >= 1000;
  EXPECT_EQ(spread, 100);  // every cell with a keypoint keeps it
}

TEST(TrackingFeatures, ExtractCoversTheImage) {
  const cv::Mat img = TexturedImage(640, 360, 3);
  FeatureOptions o;
  o.max_features = 800;
  const Features f = FeatureExtractor(o).Extract(img);
  ASSERT_GT(f.size(), 600u);
  EXPECT_LE(f.size(), 800u);
  EXPECT_EQ(f.descriptors.rows, static_cast<int>(f.size()));
  // Every quadrant holds at least 15 % of the keypoints.
  int q[4] = {0, 0, 0, 0};
  for (const auto& k : f.keypoints) q[(k.pt.x > 320) + 2 * (k.pt.y > 180)]++;
  for (int c : q) EXPECT_GT(c, 0.15 * f.size());
}

class StereoDisparity : public ::testing::TestWithParam<double> {};

TEST_P(StereoDisparity, MatchesRecoverTheDisparityAndDepth) {
  const double d = GetParam();
  const cv::Mat left = TexturedImage(800, 300, 7);
  const cv::Mat right = ShiftLeft(left, d);
  const StereoRig rig = Rig(800, 300);
  FeatureOptions fo;
  fo.max_features = 1000;
  const FeatureExtractor fx(fo);
  const Features lf = fx.Extract(left), rf = fx.Extract(right);
  StereoMatchOptions so;
  const StereoPoints sp = MatchStereo(lf, rf, left, right, rig, so);
  ASSERT_GT(sp.matched, 0.5 * lf.size());
  const double z_true = rig.left.fx * rig.baseline_m / d;
  std::vector<double> err;
  int far_off = 0;
  for (std::size_t i = 0; i < lf.size(); ++i) {
    if (!std::isfinite(sp.u_right[i])) continue;
    const double e = (lf.keypoints[i].pt.x - sp.u_right[i]) - d;
    err.push_back(std::abs(e));
    if (std::abs(e) > 1.0) ++far_off;
    if (std::abs(e) < 0.2) {
      EXPECT_NEAR(sp.p_c[i].z(), z_true, z_true * 0.2 / d * 1.01);
    }
  }
  std::sort(err.begin(), err.end());
  EXPECT_LT(err[err.size() / 2], 0.1) << "median disparity error, px";
  EXPECT_LT(err[err.size() * 9 / 10], 0.25) << "p90 disparity error, px";
  EXPECT_LT(far_off, 0.01 * err.size() + 1) << "gross stereo mismatches";
}

INSTANTIATE_TEST_SUITE_P(Disparities, StereoDisparity, ::testing::Values(12.0, 23.4, 57.75));

TEST(TrackingStereo, RefineRightColumnFindsAFractionalShift) {
  const cv::Mat left = TexturedImage(400, 200, 11);
  const cv::Mat right = ShiftLeft(left, 10.3);
  int good = 0, total = 0;
  for (int v = 30; v < 170; v += 20)
    for (int u = 40; u < 360; u += 20) {
      const double ur = RefineRightColumn(left, right, u, v, u - 10.0, 5, 3);
      if (!std::isfinite(ur)) continue;
      ++total;
      good += std::abs((u - ur) - 10.3) < 0.15;
    }
  ASSERT_GT(total, 100);
  EXPECT_GT(good, 0.9 * total);
}

TEST(TrackingStereo, PointsFromDepthUseTheDepthImage) {
  Camera cam{500, 500, 320, 240, 640, 480};
  cv::Mat depth(480, 640, CV_32FC1, cv::Scalar(2.0f));
  depth(cv::Rect(0, 0, 320, 480)).setTo(NAN);
  Features f;
  f.keypoints = {cv::KeyPoint(100.f, 100.f, 31.f), cv::KeyPoint(400.f, 300.f, 31.f)};
  f.descriptors = cv::Mat::zeros(2, 32, CV_8UC1);
  const StereoPoints sp = PointsFromDepth(f, depth, cam, 0.08, 0.1, 8.0);
  EXPECT_EQ(sp.matched, 1u);
  EXPECT_FALSE(std::isfinite(sp.u_right[0]));
  EXPECT_NEAR(sp.p_c[1].z(), 2.0, 1e-9);
  EXPECT_NEAR(sp.p_c[1].x(), (400 - 320) / 500.0 * 2.0, 1e-9);
  EXPECT_NEAR(sp.u_right[1], 400 - 500 * 0.08 / 2.0, 1e-9);
}

}  // namespace
}  // namespace dg::tracking
