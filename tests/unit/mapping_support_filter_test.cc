// The depth-map support filter (ALGORITHMS.md §7, seed 001 §2.1): hand-computed support counts,
// isolated pixels and blobs, a plane's interior, and labelled synthetic outliers.

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <random>

#include "io/synth/noise.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/synth/trajectories.h"
#include "mapping/support_filter.h"
#include "tests/unit/mapping_test_util.h"

namespace dg::mapping {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

TEST(SupportFilter, HandComputedSupportOnTinyImages) {
  SupportFilter filter(SupportFilterOptions{});
  cv::Mat support;
  // 5 x 5 of one depth. Centre (2, 2): 8 neighbour paths of 2 pairs each, 8 knight paths of 1
  // pair ((2,2) -> (4,3) -> (6,4) leaves the image): 24. Corner (0, 0): paths (1,0), (0,1),
  // (1,1) of 4 pairs, knight paths (2,1) and (1,2) of 2 pairs: 16.
  filter.ComputeSupport(cv::Mat(5, 5, CV_32FC1, cv::Scalar(2.0f)), &support);
  EXPECT_EQ(support.at<int>(2, 2), 24);
  EXPECT_EQ(support.at<int>(0, 0), 16);
  EXPECT_EQ(support.at<int>(4, 4), 16);
  // Edge middle (u = 2, v = 0): (±1,0) 2 + 2, (0,1) 4, (±1,1) 2 + 2, knights (±2,1) 1 + 1,
  // (±1,2) 2 + 2: 18.
  EXPECT_EQ(support.at<int>(0, 2), 18);

  // One row 1 1 1 2 2 (metres): the jump breaks every path across it (2 % of 1.5 m is 3 cm).
  cv::Mat row = (cv::Mat_<float>(1, 5) << 1, 1, 1, 2, 2);
  filter.ComputeSupport(row, &support);
  EXPECT_EQ(support.at<int>(0, 0), 2);
  EXPECT_EQ(support.at<int>(0, 1), 2);  // one pair each way
  EXPECT_EQ(support.at<int>(0, 2), 2);
  EXPECT_EQ(support.at<int>(0, 3), 1);
  EXPECT_EQ(support.at<int>(0, 4), 1);
  // A NaN breaks the run; the tolerance is relative: 1.00 -> 1.015 passes (1.5 % < 2 %),
  // 1.015 -> 1.05 does not (3.4 %).
  cv::Mat gap = (cv::Mat_<float>(1, 7) << 1.05f, 1.015f, 1.0f, kNaN, 1, 1, 1);
  filter.ComputeSupport(gap, &support);
  EXPECT_EQ(support.at<int>(0, 0), 0);
  EXPECT_EQ(support.at<int>(0, 1), 1);
  EXPECT_EQ(support.at<int>(0, 2), 1);
  EXPECT_EQ(support.at<int>(0, 3), 0);
  EXPECT_EQ(support.at<int>(0, 4), 2);
  EXPECT_EQ(support.at<int>(0, 6), 2);
}

TEST(SupportFilter, IsolatedPixelsAndSmallBlobsGoPlaneStays) {
  // A slanted plane filling 81 x 61 pixels, with an isolated pixel, a 3 x 3 blob and a disc of
  // radius 4 (49 px, the largest cluster the synthetic outliers make) at other depths, and an
  // island of 4 x 4 valid pixels inside a hole.
  const Camera cam = test::SmallCamera();
  cv::Mat depth = test::PlaneDepth(cam, test::AxisAlignedPose({0, 0, 0}),
                                   Eigen::Vector3d(0.3, 0.2, 1.0).normalized(), 2.0);
  const cv::Mat plane = depth.clone();
  cv::Mat outlier(depth.size(), CV_8UC1, cv::Scalar(0));
  auto set = [&](int u, int v, float z) {
    depth.at<float>(v, u) = z;
    outlier.at<std::uint8_t>(v, u) = 1;
  };
  set(10, 10, 3.0f);
  for (int v = 20; v < 23; ++v)
    for (int u = 10; u < 13; ++u) set(u, v, 1.0f);
  for (int dv = -4; dv <= 4; ++dv)
    for (int du = -4; du <= 4; ++du)
      if (du * du + dv * dv <= 16) set(40 + du, 30 + dv, 4.0f);
  for (int v = 40; v < 56; ++v)
    for (int u = 55; u < 75; ++u) depth.at<float>(v, u) = kNaN;
  for (int v = 46; v < 50; ++v)
    for (int u = 63; u < 67; ++u) set(u, v, plane.at<float>(v, u));
  SupportFilter filter(SupportFilterOptions{});
  const std::size_t removed = filter.Filter(&depth);
  std::size_t outliers = 0, outliers_kept = 0, plane_lost = 0;
  for (int v = 0; v < depth.rows; ++v) {
    for (int u = 0; u < depth.cols; ++u) {
      const bool in_hole = v >= 40 && v < 56 && u >= 55 && u < 75;
      if (outlier.at<std::uint8_t>(v, u)) {
        ++outliers;
        outliers_kept += std::isfinite(depth.at<float>(v, u));
      } else if (!in_hole) {
        plane_lost += !std::isfinite(depth.at<float>(v, u));
      }
    }
  }
  EXPECT_EQ(outliers, 1u + 9u + 49u + 16u);
  EXPECT_EQ(outliers_kept, 0u);
  EXPECT_EQ(plane_lost, 0u) << "the plane, its border, and the pixels around the blobs stay";
  EXPECT_EQ(removed, outliers);
}

TEST(SupportFilter, LabelledSyntheticOutliersRecallAndInlierLoss) {
  // The SORF test's data (mapping_sorf_test.cc): 3 frames of the room at 640 x 480 with 2 %
  // sparse + cluster outliers, once clean and once with Kinect noise.
  const synth::Scene scene = synth::BuildRoom(1);
  const Camera cam{525, 525, 319.5, 239.5, 640, 480};
  const Trajectory traj =
      synth::MakeTrajectory(synth::SceneKind::kRoom, synth::TrajectoryKind::kOrbit, 5, 30);
  for (const bool noisy : {false, true}) {
    std::mt19937_64 rng(3);
    synth::OutlierOptions outliers;
    outliers.rate = 0.02;
    outliers.flying_pixel_probability = 0.0;
    synth::DepthNoiseOptions noise;
    noise.model = noisy ? synth::DepthNoise::kKinect : synth::DepthNoise::kNone;
    std::size_t inliers = 0, lost = 0, outlier_count = 0, removed = 0;
    std::size_t survivors[2][3] = {{0, 0, 0}, {0, 0, 0}};  // [sparse, cluster][<0.1, <0.3, far]
    double ms = 0.0;
    SupportFilter filter(SupportFilterOptions{});
    for (std::size_t f = 0; f < traj.size(); f += 2) {
      synth::RenderedView view = synth::Render(scene, cam, traj[f].T_w_c);
      synth::ApplyDepthNoise(noise, cam, view.cos_incidence, &rng, &view.depth);
      cv::Mat depth = view.depth.clone();
      const cv::Mat labels = synth::InjectOutliers(outliers, &rng, &depth);
      cv::Mat filtered = depth.clone();
      const auto start = std::chrono::steady_clock::now();
      filter.Filter(&filtered);
      ms = std::max(
          ms, std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                  .count());
      for (int v = 0; v < depth.rows; ++v) {
        for (int u = 0; u < depth.cols; ++u) {
          if (!std::isfinite(depth.at<float>(v, u))) continue;
          const bool gone = !std::isfinite(filtered.at<float>(v, u));
          if (labels.at<std::uint8_t>(v, u) == synth::kInlier) {
            ++inliers;
            lost += gone;
          } else {
            ++outlier_count;
            removed += gone;
            if (!gone) {
              const double e = std::abs(depth.at<float>(v, u) - view.depth.at<float>(v, u));
              ++survivors[labels.at<std::uint8_t>(v, u) == synth::kCluster][!(e >= 0.1) ? 0
                                                                            : e < 0.3   ? 1
                                                                                        : 2];
            }
          }
        }
      }
    }
    const double recall = double(removed) / outlier_count, loss = double(lost) / inliers;
    std::printf(
        "survivors sparse <0.1 m %zu <0.3 m %zu far %zu; cluster <0.1 m %zu <0.3 m %zu far %zu "
        "of %zu\n",
        survivors[0][0], survivors[0][1], survivors[0][2], survivors[1][0], survivors[1][1],
        survivors[1][2], outlier_count);
    std::printf(
        "support filter, room 640x480, 2 %% outliers, %s: recall %.4f, inlier loss %.5f, "
        "slowest frame %.1f ms\n",
        noisy ? "kinect noise" : "clean", recall, loss, ms);
    EXPECT_GT(recall, 0.97) << (noisy ? "kinect" : "clean");
    EXPECT_LT(loss, 0.01) << (noisy ? "kinect" : "clean");
  }
}

TEST(SupportFilter, OptionsNameTheBadKey) {
  SupportFilterOptions o;
  o.min_support_pairs = -1;
  EXPECT_NE(test::InputErrorMessage([&] { SupportFilter f(o); }).find("support.min_support_pairs"),
            std::string::npos);
  o = {};
  o.max_relative_step = 0.0;
  EXPECT_NE(test::InputErrorMessage([&] { SupportFilter f(o); }).find("support.max_relative_step"),
            std::string::npos);
}

}  // namespace
}  // namespace dg::mapping
