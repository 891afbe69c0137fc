// Dense stereo against ground truth: the Middlebury 2003 "cones" pair (bad-2.0 rate against its
// GT disparity in the non-occluded region), and a synthetic plane of known disparity.

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <vector>

#include "tests/support/test_support.h"
#include "tracking/dense_stereo.h"

namespace dg::tracking {
namespace {

struct Bad2 {
  double bad_valid = 0.0;  ///< share of estimated pixels off by more than 2 px
  double bad_all = 0.0;    ///< the same with missing estimates counted as bad (Middlebury)
  double density = 0.0;    ///< share of pixels with an estimate
};

Bad2 Evaluate(const cv::Mat& disp, const cv::Mat& gt, const cv::Mat& mask) {
  std::size_t n = 0, est = 0, bad = 0;
  for (int v = 0; v < gt.rows; ++v)
    for (int u = 0; u < gt.cols; ++u) {
      const float g = gt.at<float>(v, u);
      if (!(g > 0.0f) || (!mask.empty() && mask.at<unsigned char>(v, u) == 0)) continue;
      ++n;
      const float d = disp.at<float>(v, u);
      if (!std::isfinite(d)) continue;
      ++est;
      bad += std::abs(d - g) > 2.0f;
    }
  return {static_cast<double>(bad) / est, static_cast<double>(bad + n - est) / n,
          static_cast<double>(est) / n};
}

TEST(DenseStereo, MiddleburyConesBad2) {
  DG_REQUIRE_DATA(path, "middlebury-cones");
  const cv::Mat left = cv::imread(path + "/left.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat right = cv::imread(path + "/right.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat gt = cv::imread(path + "/disp_left.tif", cv::IMREAD_UNCHANGED);
  cv::Mat occ = cv::imread(path + "/occlusion.png", cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(left.empty() || right.empty() || gt.empty());
  ASSERT_EQ(gt.type(), CV_32FC1);
  DenseStereoOptions o;
  o.max_disparity_px = 64;
  const cv::Mat disp = ComputeDisparity(left, right, o);
  const Bad2 nonocc = Evaluate(disp, gt, occ);
  const Bad2 all = Evaluate(disp, gt, cv::Mat());
  RecordProperty("bad2_nonocc_valid", std::to_string(nonocc.bad_valid));
  RecordProperty("bad2_nonocc_all", std::to_string(nonocc.bad_all));
  RecordProperty("density_nonocc", std::to_string(nonocc.density));
  std::printf(
      "cones nonocc: bad2 %.4f of estimates, %.4f with holes as bad, density %.3f; all: "
      "%.4f / %.4f / %.3f\n",
      nonocc.bad_valid, nonocc.bad_all, nonocc.density, all.bad_valid, all.bad_all, all.density);
  EXPECT_LT(nonocc.bad_valid, 0.06);
  EXPECT_GT(nonocc.density, 0.80);
}

// A fronto-parallel textured plane seen by a 300x200 rig (f 400 px, B 0.1 m): left(u) = base(u),
// right(u) = base(u + shift_px), so the point at left column u is at right column u - shift_px.
struct TexturedPlane {
  cv::Mat left, right;
  StereoRig rig;
};
TexturedPlane MakeTexturedPlane(int shift_px) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> grey(0, 255);
  cv::Mat base(200, 300 + shift_px, CV_8UC1);
  for (int v = 0; v < base.rows; ++v)
    for (int u = 0; u < base.cols; ++u) base.at<unsigned char>(v, u) = grey(rng);
  cv::GaussianBlur(base, base, cv::Size(3, 3), 0.7);
  TexturedPlane p;
  p.left = base(cv::Rect(0, 0, 300, 200)).clone();
  p.right = base(cv::Rect(shift_px, 0, 300, 200)).clone();
  p.rig.left = {400, 400, 150, 100, 300, 200};
  p.rig.right = p.rig.left;
  p.rig.baseline_m = 0.1;
  return p;
}

TEST(DenseStereo, PlaneOfKnownDisparityAndDepth) {
  const int d = 20;
  const TexturedPlane plane = MakeTexturedPlane(d);
  const cv::Mat& left = plane.left;
  const cv::Mat& right = plane.right;
  const StereoRig& rig = plane.rig;
  for (int downscale : {1, 2}) {
    DenseStereoOptions o;
    o.max_disparity_px = 48;
    o.downscale = downscale;
    const cv::Mat disp = ComputeDisparity(left, right, o);
    const cv::Mat depth = DisparityToDepth(disp, rig);
    int good = 0, valid = 0;
    for (int v = 10; v < 190; ++v)
      for (int u = 60; u < 290; ++u) {
        if (!std::isfinite(disp.at<float>(v, u))) continue;
        ++valid;
        good += std::abs(depth.at<float>(v, u) - 400 * 0.1 / d) < 0.05;
      }
    EXPECT_GT(valid, 0.8 * 180 * 230) << downscale;
    EXPECT_GT(good, 0.97 * valid) << downscale;
  }
}

// A right image shifted by one more pixel measures every disparity 1 px too large: the depth of
// the plane is 5 % short until disparity_offset_px takes the pixel off.
TEST(DenseStereo, DisparityOffsetCorrectsAShiftedRightImage) {
  const int d = 20;
  const TexturedPlane plane = MakeTexturedPlane(d + 1);
  const cv::Mat& left = plane.left;
  const cv::Mat& right = plane.right;
  const StereoRig& rig = plane.rig;
  auto median_depth = [&](double offset_px) {
    DenseStereoOptions o;
    o.max_disparity_px = 48;
    o.disparity_offset_px = offset_px;
    const cv::Mat depth = DisparityToDepth(ComputeDisparity(left, right, o), rig);
    std::vector<float> z;
    for (int v = 10; v < 190; ++v)
      for (int u = 60; u < 290; ++u)
        if (std::isfinite(depth.at<float>(v, u))) z.push_back(depth.at<float>(v, u));
    EXPECT_GT(z.size(), 0.8 * 180 * 230);
    std::nth_element(z.begin(), z.begin() + static_cast<std::ptrdiff_t>(z.size() / 2), z.end());
    return z.empty() ? 0.0 : static_cast<double>(z[z.size() / 2]);
  };
  const double truth = 400 * 0.1 / d;  // 2 m
  EXPECT_NEAR(median_depth(0.0), 400 * 0.1 / (d + 1), 0.01);
  EXPECT_NEAR(median_depth(1.0), truth, 0.01);
  DenseStereoOptions bad;
  bad.disparity_offset_px = NAN;
  EXPECT_NE(test::InputErrorMessage([&] { bad.Check(); }).find("dense.disparity_offset_px"),
            std::string::npos);
}

TEST(DenseStereo, KittiPairCostIsReported) {
  DG_REQUIRE_DATA(path, "kitti-06-stereo-51");
  const cv::Mat left = cv::imread(path + "/image_l/000010.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat right = cv::imread(path + "/image_r/000010.png", cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(left.empty() || right.empty());
  for (int downscale : {1, 2}) {
    DenseStereoOptions o;
    o.downscale = downscale;
    const auto t0 = std::chrono::steady_clock::now();
    const cv::Mat disp = ComputeDisparity(left, right, o);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    const double density = cv::countNonZero(disp == disp) / static_cast<double>(disp.total());
    std::printf("KITTI %dx%d, downscale %d, 128 px range: %.1f ms, density %.3f\n", left.cols,
                left.rows, downscale, ms, density);
    RecordProperty("ms_downscale_" + std::to_string(downscale), std::to_string(ms));
    EXPECT_GT(density, 0.4);
  }
}

}  // namespace
}  // namespace dg::tracking
