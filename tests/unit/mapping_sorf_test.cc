// SORF (ALGORITHMS.md §6) against labelled synthetic outliers and hand-built clouds.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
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
  EXPECT_EQ(r.keep[0], 0) << "36 points are too few for a cube at 1 m (threshold 53)";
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
  // Measured 2026-12-21 with the defaults active_fraction 0.03, min_active_neighbours 12: recall
  // 0.9538, inlier loss 0.00108 (0.9471 and 0.00318 with the previous 0.07 and 9; docs/mapping.md).
  // The outliers that survive lie mostly within ~30 cm of a real surface, where density cannot
  // tell them apart.
  EXPECT_GT(recall, 0.950);
  EXPECT_LT(loss, 0.002);
}

// A labelled frame of the synthetic room: depth with noise and outliers, its labels and pose.
struct LabelledFrame {
  cv::Mat depth, labels;
  Pose T_w_c;
};

std::vector<LabelledFrame> LabelledRoomFrames(const Camera& cam, synth::DepthNoise noise_model) {
  const synth::Scene scene = synth::BuildRoom(1);
  const Trajectory traj =
      synth::MakeTrajectory(synth::SceneKind::kRoom, synth::TrajectoryKind::kOrbit, 5, 30);
  std::mt19937_64 rng(3);
  synth::DepthNoiseOptions noise;
  noise.model = noise_model;
  synth::OutlierOptions outliers;
  outliers.rate = 0.02;
  outliers.flying_pixel_probability = 0.0;
  std::vector<LabelledFrame> frames;
  for (std::size_t f = 0; f < traj.size(); f += 2) {
    synth::RenderedView view = synth::Render(scene, cam, traj[f].T_w_c);
    synth::ApplyDepthNoise(noise, cam, view.cos_incidence, &rng, &view.depth);
    LabelledFrame frame{view.depth, cv::Mat(), traj[f].T_w_c};
    frame.labels = synth::InjectOutliers(outliers, &rng, &frame.depth);
    frames.push_back(std::move(frame));
  }
  return frames;
}

TEST(Sorf, FilterDepthKeepsWhatFilterKeepsOnTheSamePoints) {
  // FilterDepth computes its keys four pixels at a time (SSE2); Filter takes points made with
  // Eigen. On the same points both must keep the same pixels (a check of the kept pixels, not of
  // every point's cube: a different order of the float operations moves a few points on cube
  // faces without always changing what is kept). An odd width exercises the scalar tail; zero,
  // negative, infinite and NaN depths must stay untouched.
  const Camera cam{525, 525, 318.5, 239.5, 637, 479};
  const std::vector<LabelledFrame> frames = LabelledRoomFrames(cam, synth::DepthNoise::kNone);
  const float invalid[4] = {0.0f, -1.0f, std::numeric_limits<float>::infinity(), NAN};
  Sorf by_image(SorfOptions{}), by_points(SorfOptions{});
  for (const LabelledFrame& frame : frames) {
    cv::Mat depth = frame.depth.clone();
    for (int k = 0; k < 400; ++k)
      depth.at<float>((k * 37) % cam.height, (k * 91) % cam.width) = invalid[k % 4];
    const Eigen::Matrix3f R = frame.T_w_c.linear().cast<float>();
    const Eigen::Vector3f t = frame.T_w_c.translation().cast<float>();
    std::vector<Eigen::Vector3f> points;
    std::vector<float> z;
    std::vector<int> pixel;
    for (int v = 0; v < cam.height; ++v) {
      for (int u = 0; u < cam.width; ++u) {
        const float d = depth.at<float>(v, u);
        if (!(d > 0.0f) || !std::isfinite(d)) continue;
        const Eigen::Vector3f p_c(static_cast<float>((u - cam.cx) / cam.fx) * d,
                                  static_cast<float>((v - cam.cy) / cam.fy) * d, d);
        points.push_back(R * p_c + t);
        z.push_back(d);
        pixel.push_back(v * cam.width + u);
      }
    }
    const SorfResult r = by_points.Filter(points, z, cam.fx);
    cv::Mat filtered = depth.clone();
    std::vector<Eigen::Vector3i> active;
    const std::size_t removed = by_image.FilterDepth(&filtered, cam, frame.T_w_c, &active);
    EXPECT_EQ(removed, r.removed);
    EXPECT_GT(removed, 4000u);               // 2 % outliers of 305 k pixels, most removed
    EXPECT_LT(removed, points.size() / 20);  // and few inliers
    std::size_t mismatches = 0;
    for (std::size_t p = 0; p < points.size(); ++p) {
      const int v = pixel[p] / cam.width, u = pixel[p] % cam.width;
      mismatches += std::isfinite(filtered.at<float>(v, u)) != (r.keep[p] == 1);
    }
    EXPECT_EQ(mismatches, 0u);
    for (int k = 0; k < 400; ++k) {
      const float after = filtered.at<float>((k * 37) % cam.height, (k * 91) % cam.width);
      const float before = invalid[k % 4];
      EXPECT_TRUE(std::isnan(before) ? std::isnan(after) : after == before) << k;
    }
    auto sorted = [](std::vector<Eigen::Vector3i> c) {
      std::sort(c.begin(), c.end(), [](const Eigen::Vector3i& a, const Eigen::Vector3i& b) {
        return std::lexicographical_compare(a.data(), a.data() + 3, b.data(), b.data() + 3);
      });
      return c;
    };
    EXPECT_GT(active.size(), 500u);
    EXPECT_TRUE(sorted(active) == sorted(r.active_cubes));
  }
}

TEST(Sorf, NeighbourCountIgnoresCubesThatOnlyShareLowBits) {
  // Pass 3 bounds the active-neighbour count with a bit set indexed by the cube index modulo 128
  // per axis, then counts exactly. A 3x3-cube dense patch (400 points per cube at z = 2 m, cube
  // z index 25) has 9 active cubes; a 3-point cube just behind its centre keeps 9 active
  // neighbours; the same 3 points moved by 128 cubes along any axis share the bit set's words but
  // have no active neighbour and must go.
  std::vector<Eigen::Vector3f> points;
  std::vector<float> depth;
  for (int i = 0; i < 60; ++i) {
    for (int j = 0; j < 60; ++j) {
      points.emplace_back(0.002f + 0.004f * i, 0.002f + 0.004f * j, 2.01f);
      depth.push_back(2.01f);
    }
  }
  const std::size_t patch = points.size();
  const float c = 0.08f;
  const Eigen::Vector3f behind(0.12f, 0.12f, 2.12f);  // cube (1, 1, 26)
  const std::vector<Eigen::Vector3f> shifts = {
      {0, 0, 0}, {128 * c, 0, 0}, {0, -128 * c, 0}, {0, 0, 128 * c}, {128 * c, 128 * c, -128 * c}};
  for (const Eigen::Vector3f& shift : shifts) {
    for (int k = 0; k < 3; ++k) {
      points.push_back(behind + shift + Eigen::Vector3f(0.005f * k, 0.0f, 0.0f));
      depth.push_back(2.12f);
    }
  }
  SorfOptions o;
  o.min_active_neighbours = 9;
  o.min_component_points = 0;  // pass 3 alone
  Sorf sorf(o);
  const SorfResult r = sorf.Filter(points, depth, 525.0);
  std::size_t patch_kept = 0;
  for (std::size_t p = 0; p < patch; ++p) patch_kept += r.keep[p];
  EXPECT_EQ(patch_kept, patch);
  EXPECT_EQ(r.active_cubes.size(), 9u);
  for (std::size_t s = 0; s < shifts.size(); ++s) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(r.keep[patch + 3 * s + static_cast<std::size_t>(k)], s == 0 ? 1 : 0) << s;
    }
  }
  EXPECT_EQ(r.removed, 12u);
}

TEST(Sorf, FarAwayPointsAreRemovedNotMisplaced) {
  // Cube indices are clamped to the key's range (+-2^20 cubes, 84 km) before the float-to-int
  // conversion: points 1e30 m away (or at FLT_MAX depth) land in the border cubes and are removed
  // as isolated; they must not wrap around into the plane's cubes (x index 0, as they did when
  // the key kept only the low 21 bits of an unclamped index).
  std::vector<Eigen::Vector3f> points;
  std::vector<float> depth;
  for (int i = 0; i < 100; ++i) {
    for (int j = 0; j < 100; ++j) {
      points.emplace_back(0.004f * i, 0.004f * j, 2.0f);
      depth.push_back(2.0f);
    }
  }
  for (float x : {1e30f, -1e30f, std::numeric_limits<float>::max()}) {
    points.emplace_back(x, 0.1f, 2.0f);
    depth.push_back(2.0f);
  }
  Sorf sorf(SorfOptions{});
  const SorfResult r = sorf.Filter(points, depth, 525.0);
  EXPECT_EQ(r.removed, 3u);
  EXPECT_EQ(r.keep.back(), 0);
  const Camera cam{525, 525, 31.5, 23.5, 64, 48};
  cv::Mat image(cam.height, cam.width, CV_32FC1, cv::Scalar(2.0f));
  image.at<float>(10, 10) = std::numeric_limits<float>::max();
  const std::size_t removed = sorf.FilterDepth(&image, cam, Pose::Identity());
  EXPECT_EQ(removed, 1u);
  EXPECT_TRUE(std::isnan(image.at<float>(10, 10)));
}

TEST(Sorf, LabelledOutliersUnderDepthNoise) {
  // FilterDepth on 3 frames of the room with 2 % labelled outliers, for clean, Kinect and stereo
  // depth (bench filters runs the same models on more frames). Measured 2026-12-21, defaults
  // 0.03 / 12 (previous defaults 0.07 / 9 in brackets): clean recall 0.9539 (0.9525), loss
  // 0.00126 (0.00453); Kinect 0.9477 (0.9434), 0.01011 (0.01032); stereo 0.9230 (0.9222),
  // 0.01130 (0.01755). The bounds sit just beyond the measurements: the previous defaults fail
  // each row.
  const Camera cam{525, 525, 319.5, 239.5, 640, 480};
  struct Case {
    synth::DepthNoise model;
    const char* name;
    double min_recall, max_loss;
  };
  for (const Case& c : {Case{synth::DepthNoise::kNone, "none", 0.953, 0.0015},
                        Case{synth::DepthNoise::kKinect, "kinect", 0.946, 0.0105},
                        Case{synth::DepthNoise::kStereo, "stereo", 0.9225, 0.0120}}) {
    Sorf sorf(SorfOptions{});
    synth::OutlierRemovalScore score;
    for (const LabelledFrame& frame : LabelledRoomFrames(cam, c.model)) {
      cv::Mat filtered = frame.depth.clone();
      sorf.FilterDepth(&filtered, cam, frame.T_w_c);
      score.Add(frame.depth, filtered, frame.labels);
    }
    std::printf("SORF, %s depth: recall %.4f, inlier loss %.5f\n", c.name, score.Recall(),
                score.InlierLoss());
    RecordProperty(std::string("outlier_recall_") + c.name, std::to_string(score.Recall()));
    RecordProperty(std::string("inlier_loss_") + c.name, std::to_string(score.InlierLoss()));
    EXPECT_GT(score.Recall(), c.min_recall) << c.name;
    EXPECT_LT(score.InlierLoss(), c.max_loss) << c.name;
  }
}

}  // namespace
}  // namespace dg::mapping
