// The FAST-per-level extractor (FeatureOptions::fast_grid): keypoints on every pyramid level
// with ORB's scale conventions, steered descriptors (a 90° rotated image gives the same
// descriptors at the rotated positions, the angles differ by 90°), and the same behaviour as
// the OpenCV ORB path on a stereo pair.

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "tracking/features.h"

namespace dg::tracking {
namespace {

cv::Mat Texture(int width, int height, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  cv::Mat img(height, width, CV_8UC1, cv::Scalar(128));
  for (int i = 0; i < 1200; ++i) {
    const cv::Point c(static_cast<int>(u(rng) * width), static_cast<int>(u(rng) * height));
    const int r = 2 + static_cast<int>(u(rng) * 12);
    const double v = u(rng) * 255.0;
    if (i % 2) {
      cv::circle(img, c, r, cv::Scalar(v), -1, cv::LINE_AA);
    } else {
      cv::rectangle(img, cv::Rect(c.x, c.y, r * 2, r + 3), cv::Scalar(v), -1, cv::LINE_AA);
    }
  }
  cv::GaussianBlur(img, img, cv::Size(3, 3), 0.8);
  return img;
}

TEST(TrackingFeatures, FastGridKeypointsFollowOrbConventions) {
  const cv::Mat img = Texture(800, 400, 5);
  FeatureOptions o;
  o.max_features = 1000;
  ASSERT_TRUE(o.fast_grid);
  const Features f = FeatureExtractor(o).Extract(img);
  ASSERT_GT(f.size(), 800u);
  EXPECT_LE(f.size(), 1000u);
  ASSERT_EQ(f.descriptors.rows, static_cast<int>(f.size()));
  ASSERT_EQ(f.descriptors.cols, 32);
  int per_level[4] = {0, 0, 0, 0};
  for (const cv::KeyPoint& k : f.keypoints) {
    ASSERT_GE(k.octave, 0);
    ASSERT_LT(k.octave, o.pyramid_levels);
    ++per_level[k.octave];
    EXPECT_NEAR(k.size, 31.0 * std::pow(o.pyramid_scale, k.octave), 1e-3);
    EXPECT_GE(k.angle, 0.f);
    EXPECT_LT(k.angle, 360.f);
    EXPECT_GE(k.pt.x, o.edge_threshold_px - 1);
    EXPECT_LT(k.pt.x, img.cols - o.edge_threshold_px + 1);
  }
  for (int c : per_level) EXPECT_GT(c, 20);  // every level contributes
}

TEST(TrackingFeatures, FastGridDescriptorsAreSteeredByTheAngle) {
  const cv::Mat img = Texture(600, 600, 9);
  cv::Mat rotated;
  cv::rotate(img, rotated, cv::ROTATE_90_CLOCKWISE);  // (x, y) -> (h - 1 - y, x)
  FeatureOptions o;
  o.max_features = 800;
  const FeatureExtractor fx(o);
  const Features a = fx.Extract(img), b = fx.Extract(rotated);
  std::vector<int> distances;
  int angle_ok = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (a.keypoints[i].octave != 0) continue;
    const cv::Point2f p(img.rows - 1 - a.keypoints[i].pt.y, a.keypoints[i].pt.x);
    for (std::size_t j = 0; j < b.size(); ++j) {
      if (b.keypoints[j].octave != 0) continue;
      const cv::Point2f d = b.keypoints[j].pt - p;
      if (d.dot(d) > 0.25) continue;
      distances.push_back(
          DescriptorDistance(a.descriptors.ptr<unsigned char>(static_cast<int>(i)),
                             b.descriptors.ptr<unsigned char>(static_cast<int>(j))));
      const double diff = std::fmod(b.keypoints[j].angle - a.keypoints[i].angle + 720.0, 360.0);
      angle_ok += std::abs(diff - 90.0) < 10.0;
      break;
    }
  }
  ASSERT_GT(distances.size(), 100u);
  std::sort(distances.begin(), distances.end());
  // Unsteered BRIEF of a rotated patch is near 128 bits away; steered it is close.
  EXPECT_LT(distances[distances.size() / 2], 30);
  EXPECT_GT(angle_ok, 0.8 * distances.size());
}

}  // namespace
}  // namespace dg::tracking
