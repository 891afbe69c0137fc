// SORF (ALGORITHMS.md §6) against labelled synthetic outliers and hand-built clouds.

#include <gtest/gtest.h>

#include <random>

#include "io/synth/noise.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/synth/trajectories.h"
#include "mapping/sorf.h"

namespace dg::mapping {
namespace {

TEST(Sorf, IsolatedPointsGoDenseSurfaceStays) {
  // A dense 1 m x 1 m plane at z = 2 m sampled every 4 mm (like 525 px at 2 m), plus 50 isolated
  // points far from it and a 3-point speck next to the plane.
  std::vector<Eigen::Vector3f> points;
  std::vector<float> depth;
  for (int i = 0; i < 250; ++i) {
    for (int j = 0; j < 250; ++j) {
      points.emplace_back(0.004f * i, 0.004f * j, 2.0f);
      depth.push_back(2.0f);
    }
  }
  const std::size_t surface = points.size();
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(3.0f, 6.0f);
  for (int k = 0; k < 50; ++k) {
    points.emplace_back(u(rng), u(rng), u(rng));
    depth.push_back(4.0f);
  }
  SorfOptions o;
  Sorf sorf(o);
  const SorfResult r = sorf.Filter(points, depth, 525.0);
  std::size_t surface_kept = 0, outliers_kept = 0;
  for (std::size_t p = 0; p < points.size(); ++p) {
    (p < surface ? surface_kept : outliers_kept) += r.keep[p];
  }
  EXPECT_EQ(surface_kept, surface);
  EXPECT_EQ(outliers_kept, 0u);
  EXPECT_EQ(r.removed, 50u);
  // The plane covers 13 x 13 cubes of 8 cm (x, y in [0, 0.996]), all at z index 25.
  EXPECT_GE(r.active_cubes.size(), 144u);
  for (const auto& c : r.active_cubes) EXPECT_EQ(c.z(), 25);
}

TEST(Sorf, ThresholdScalesWithDepth) {
  // The same 6x6-point patch per cube is sparse at 1 m but dense at 20 m: with c = 8 cm and
  // f = 525 px, n_exp = 1764 at 1 m and 4.4 at 20 m.
  std::vector<Eigen::Vector3f> points;
  std::vector<float> depth;
  for (float z : {1.0f, 20.0f}) {
    for (int i = 0; i < 6; ++i) {
      for (int j = 0; j < 6; ++j) {
        points.emplace_back(0.01f + 0.01f * i, 0.01f + 0.01f * j, z == 1.0f ? 0.01f : 100.01f);
        depth.push_back(z);
      }
    }
  }
  SorfOptions o;
  o.min_component_points = 0;  // one small patch per depth: test the threshold alone
  Sorf sorf(o);
  const SorfResult r = sorf.Filter(points, depth, 525.0);
  EXPECT_EQ(r.keep[0], 0) << "36 points are too few for a cube at 1 m (threshold 123)";
  EXPECT_EQ(r.keep[36], 1) << "36 points are plenty at 20 m (threshold 4)";
}

TEST(Sorf, SyntheticRoomOutliersRecallAndInlierLoss) {
  const synth::Scene scene = synth::BuildRoom(1);
  const Camera cam{525, 525, 319.5, 239.5, 640, 480};
  const Trajectory traj =
      synth::MakeTrajectory(synth::SceneKind::kRoom, synth::TrajectoryKind::kOrbit, 5, 30);
  std::mt19937_64 rng(3);
  synth::OutlierOptions outliers;
  outliers.rate = 0.02;
  outliers.flying_pixel_probability = 0.0;  // flying pixels lie next to surfaces: see docs
  std::size_t inliers = 0, inliers_lost = 0, outlier_count = 0, outliers_removed = 0;
  std::size_t survivors[2][3] = {{0, 0, 0}, {0, 0, 0}};
  Sorf sorf(SorfOptions{});
  for (std::size_t f = 0; f < traj.size(); f += 2) {
    const synth::RenderedView view = synth::Render(scene, cam, traj[f].T_w_c);
    cv::Mat depth = view.depth.clone();
    const cv::Mat labels = synth::InjectOutliers(outliers, &rng, &depth);
    std::vector<Eigen::Vector3f> points;
    std::vector<float> z;
    std::vector<std::uint8_t> label;
    for (int v = 0; v < cam.height; ++v) {
      for (int u = 0; u < cam.width; ++u) {
        const float d = depth.at<float>(v, u);
        if (!std::isfinite(d)) continue;
        points.push_back((traj[f].T_w_c * cam.Unproject(u, v, d)).cast<float>());
        z.push_back(d);
        label.push_back(labels.at<std::uint8_t>(v, u));
      }
    }
    const SorfResult r = sorf.Filter(points, z, cam.fx);
    std::vector<float> truth;
    for (int v = 0; v < cam.height; ++v) {
      for (int u = 0; u < cam.width; ++u) {
        if (std::isfinite(depth.at<float>(v, u))) truth.push_back(view.depth.at<float>(v, u));
      }
    }
    for (std::size_t p = 0; p < points.size(); ++p) {
      if (label[p] != synth::kInlier && r.keep[p]) {
        const double e = std::abs(z[p] - truth[p]);
        ++survivors[label[p] == synth::kCluster][e < 0.1 ? 0 : e < 0.3 ? 1 : 2];
      }
      if (label[p] == synth::kInlier) {
        ++inliers;
        inliers_lost += !r.keep[p];
      } else {
        ++outlier_count;
        outliers_removed += !r.keep[p];
      }
    }
  }
  const double recall = double(outliers_removed) / outlier_count;
  const double loss = double(inliers_lost) / inliers;
  RecordProperty("outlier_recall", std::to_string(recall));
  RecordProperty("inlier_loss", std::to_string(loss));
  std::printf(
      "survivors sparse <0.1 %zu <0.3 %zu far %zu; cluster <0.1 %zu <0.3 %zu far %zu of %zu\n",
      survivors[0][0], survivors[0][1], survivors[0][2], survivors[1][0], survivors[1][1],
      survivors[1][2], outlier_count);
  std::printf(
      "SORF on the synthetic room (sparse + cluster outliers, 2 %%): recall %.4f, inlier loss "
      "%.5f\n",
      recall, loss);
  // Measured 2026-12-13: recall 0.947, inlier loss 0.0032 (docs/mapping.md). The outliers that
  // survive lie within ~30 cm of a real surface, where density cannot tell them apart.
  EXPECT_GT(recall, 0.94);
  EXPECT_LT(loss, 0.005);
}

}  // namespace
}  // namespace dg::mapping
