// Pose-error-aware fusion (ALGORITHMS.md §13, docs/mapping.md "Pose-error-aware fusion"): zero
// pose uncertainty reproduces the plain weights bit for bit, the weight for a given covariance
// and depth is the hand-computed 1/sigma_v^2, and on the room with half the frames' poses very
// noisy the pose-aware weights lower the surface error.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "eval/surface_eval.h"
#include "io/synth/noise.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/synth/trajectories.h"
#include "mapping/integrator.h"
#include "mapping/mesh_extraction.h"
#include "mapping/rfusion_integrator.h"
#include "mapping/tsdf_grid.h"
#include "tests/unit/mapping_test_util.h"

namespace dg::mapping {
namespace {

using test::InputErrorMessage;
using ::testing::HasSubstr;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

TsdfGridOptions GridOptions(double voxel_m, double truncation_m) {
  TsdfGridOptions o;
  o.voxel_size_m = voxel_m;
  o.truncation_m = truncation_m;
  return o;
}

// Voxels of `a` missing in `b` or with a different D or W (exact float comparison).
std::size_t CountDifferences(const TsdfGrid& a, const TsdfGrid& b) {
  std::size_t differences = 0;
  a.ForEachObservedVoxel([&](const Eigen::Vector3i& ijk, const VoxelData& va) {
    const auto vb = b.GetVoxel(ijk);
    differences += !vb || vb->tsdf != va.tsdf || vb->weight != va.weight;
  });
  return differences;
}

Matrix6d DiagonalCovariance(double rotation_sigma_rad, double translation_sigma_m) {
  Vector6d sigma;
  sigma << Eigen::Vector3d::Constant(rotation_sigma_rad),
      Eigen::Vector3d::Constant(translation_sigma_m);
  return sigma.cwiseProduct(sigma).asDiagonal();
}

TEST(PoseUncertainty, FromCovarianceUsesTheMeanPerAxisVariances) {
  Matrix6d c = Matrix6d::Zero();
  c.diagonal() << 1e-4, 2e-4, 3e-4, 4e-6, 5e-6, 6e-6;
  c(0, 1) = c(1, 0) = 0.5e-4;  // cross-covariances are ignored (first version, §13)
  c(3, 5) = c(5, 3) = 1e-6;
  c(0, 4) = c(4, 0) = 1e-5;
  const PoseUncertainty p = PoseUncertainty::FromCovariance(c);
  EXPECT_DOUBLE_EQ(p.rotation_sigma_rad, std::sqrt(2e-4));
  EXPECT_DOUBLE_EQ(p.translation_sigma_m, std::sqrt(5e-6));
  EXPECT_DOUBLE_EQ(p.VarianceAt(2.0), 5e-6 + 4.0 * 2e-4);
  EXPECT_TRUE(PoseUncertainty::FromCovariance(Matrix6d::Zero()).IsZero());

  Matrix6d bad = Matrix6d::Zero();
  bad(4, 4) = -1e-3;
  EXPECT_THAT(InputErrorMessage([&] { PoseUncertainty::FromCovariance(bad); }),
              HasSubstr("pose_covariance"));
  bad(4, 4) = std::nan("");
  EXPECT_THAT(InputErrorMessage([&] { PoseUncertainty::FromCovariance(bad); }),
              HasSubstr("pose_covariance"));

  // A negative sigma given directly is malformed input of Integrate.
  IntegratorOptions o;
  o.pose_aware_weights = true;
  auto weighted = MakeIntegrator("weighted", o);
  const Camera cam = test::SmallCamera();
  TsdfGrid grid(GridOptions(0.02, 0.06));
  PoseUncertainty negative;
  negative.translation_sigma_m = -0.01;
  EXPECT_THAT(InputErrorMessage([&] {
                weighted->Integrate(test::FrontoParallelDepth(cam, 2.0), cam, Pose::Identity(),
                                    &grid, {}, negative);
              }),
              HasSubstr("pose_uncertainty"));
}

TEST(PoseAwareWeights, OptionIsDescribed) {
  IntegratorOptions o;
  EXPECT_THAT(DescribeOptions(o), HasSubstr("pose_aware_weights=false"));
  o.pose_aware_weights = true;
  EXPECT_THAT(DescribeOptions(o), HasSubstr("pose_aware_weights=true"));
  EXPECT_NO_THROW(o.Check());
}

TEST(PoseAwareWeights, ZeroCovarianceIsThePlainResultBitForBit) {
  // 4 orbit frames of the room at 160 x 120, every integrator, constant and structured-light x
  // cos theta weights. Plain (option off, no uncertainty) against: option on with a zero
  // covariance, and option off with a large covariance (ignored).
  const test::RoomFrames room = test::RenderRoom(Camera{120, 120, 79.5, 59.5, 160, 120}, 4);
  const PoseUncertainty zero = PoseUncertainty::FromCovariance(Matrix6d::Zero());
  const PoseUncertainty large = PoseUncertainty::FromCovariance(DiagonalCovariance(0.02, 0.05));
  for (const bool noise_model : {false, true}) {
    IntegratorOptions plain;
    plain.max_weight = 4.0;  // some voxels reach the cap
    if (noise_model) {
      plain.weight_mode = WeightMode::kStructuredLight;
      plain.weight_by_view_angle = true;
      plain.max_weight = 200.0;
    }
    IntegratorOptions aware = plain;
    aware.pose_aware_weights = true;
    for (const std::string name : {"weighted", "rls", "rfusion"}) {
      const TsdfGridOptions go = GridOptions(0.02, 0.08);
      TsdfGrid plain_grid(go), zero_grid(go), ignored_grid(go);
      auto p = MakeIntegrator(name, plain);
      auto a = MakeIntegrator(name, aware);
      for (std::size_t f = 0; f < room.depth.size(); ++f) {
        p->Integrate(room.depth[f], room.camera, room.poses[f], &plain_grid);
        a->Integrate(room.depth[f], room.camera, room.poses[f], &zero_grid, {}, zero);
        p->Integrate(room.depth[f], room.camera, room.poses[f], &ignored_grid, {}, large);
      }
      ASSERT_GT(plain_grid.ActiveVoxelCount(), 50'000u);
      EXPECT_EQ(zero_grid.ActiveVoxelCount(), plain_grid.ActiveVoxelCount()) << name;
      EXPECT_EQ(CountDifferences(plain_grid, zero_grid), 0u) << name << " zero covariance";
      EXPECT_EQ(CountDifferences(plain_grid, ignored_grid), 0u) << name << " option off";
    }
  }
}

TEST(PoseAwareWeights, WeightIsHandComputed) {
  // sigma_v^2 = sigma_z(z)^2 + sigma_t^2 + (z sigma_theta)^2 (§13), w = (sigma_ref / sigma_v)^2.
  // Constant weight 1, sigma_ref = 1 cm: sigma_z = 1 cm. sigma_t = 1 cm, sigma_theta = 5 mrad at
  // z = 2 m: 1 cm. So sigma_v^2 = 3 cm^2 and w = 1/3.
  IntegratorOptions o;
  o.pose_aware_weights = true;
  o.noise_reference_sigma_m = 0.01;
  const PoseUncertainty pose = PoseUncertainty::FromCovariance(DiagonalCovariance(0.005, 0.01));
  EXPECT_DOUBLE_EQ(pose.translation_sigma_m, 0.01);
  EXPECT_DOUBLE_EQ(pose.rotation_sigma_rad, 0.005);
  EXPECT_NEAR(MeasurementWeight(o, 2.0, 60.0, 1.0, pose), 1.0 / 3.0, 1e-15);
  // Constant weight 4 stands for sigma_z = 5 mm: w = 4 * 0.25 / (0.25 + 1 + 1) = 4 / 9.
  IntegratorOptions four = o;
  four.constant_weight = 4.0;
  EXPECT_NEAR(MeasurementWeight(four, 2.0, 60.0, 1.0, pose), 4.0 / 9.0, 1e-15);
  // Structured light at z = 1.4 m: sigma_z = 0.0012 + 0.0019 = 3.1 mm; sigma_v^2 = 3.1^2 + 10^2 +
  // 7^2 mm^2 = 158.61 mm^2; w = 100 / 158.61.
  IntegratorOptions sl = o;
  sl.weight_mode = WeightMode::kStructuredLight;
  EXPECT_NEAR(MeasurementWeight(sl, 1.4, 60.0, 1.0, pose), 100.0 / 158.61, 1e-12);
  // Option off: the plain weight whatever the uncertainty.
  IntegratorOptions off = sl;
  off.pose_aware_weights = false;
  EXPECT_EQ(MeasurementWeight(off, 1.4, 60.0, 1.0, pose), MeasurementWeight(off, 1.4, 60.0));

  // The grid: one fronto-parallel plane at 2 m, every observed voxel gets W = float(1/3).
  const Camera cam = test::SmallCamera();
  for (const std::string name : {"weighted", "rls", "rfusion"}) {
    TsdfGrid grid(GridOptions(0.02, 0.06));
    MakeIntegrator(name, o)->Integrate(test::FrontoParallelDepth(cam, 2.0), cam, Pose::Identity(),
                                       &grid, {}, pose);
    std::size_t voxels = 0, wrong = 0;
    grid.ForEachObservedVoxel([&](const Eigen::Vector3i&, const VoxelData& v) {
      ++voxels;
      wrong += v.weight != static_cast<float>(1.0 / 3.0);
    });
    EXPECT_GT(voxels, 1000u) << name;
    EXPECT_EQ(wrong, 0u) << name;
  }
}

struct Accuracy {
  double mean_m = 0, p90_m = 0, completeness = 0;
};

TEST(PoseAwareWeights, LowerTheSurfaceErrorWhenHalfThePosesAreVeryNoisy) {
  // 12 consecutive frames (7.5 degrees apart, 82.5 degrees of arc) of a 48-frame orbit of the room
  // at 160 x 120 (f = 120 px), clean depth, 2 cm voxels, mu = 8 cm: every surface is seen by
  // several frames. A seeded half of the frames is fused with pose noise sigma_t = 2 cm,
  // sigma_theta = 5 mrad (1.5 cm across the ray at 3 m), the others with a tenth of that; the
  // pose-aware run is given each frame's true covariance, depth sigma of the constant weights
  // 5 mm. Weighted fusion (on clean depth rfusion's lambda scale is 0: the same result).
  constexpr int kFrames = 12;
  const synth::Scene scene = synth::BuildRoom(1);
  const Mesh gt = scene.GroundTruthMesh();
  const Camera camera{120, 120, 79.5, 59.5, 160, 120};
  const Trajectory traj =
      synth::MakeTrajectory(synth::SceneKind::kRoom, synth::TrajectoryKind::kOrbit, 48, 30);
  synth::RenderOptions ro;
  ro.render_color = false;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<std::size_t> order(kFrames);
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  std::vector<double> scale(kFrames, 0.1);
  for (int k = 0; k < kFrames / 2; ++k) scale[order[k]] = 1.0;
  std::vector<cv::Mat> depth;
  std::vector<Pose, Eigen::aligned_allocator<Pose>> poses;
  std::vector<PoseUncertainty> uncertainty;
  for (int i = 0; i < kFrames; ++i) {
    depth.push_back(synth::Render(scene, camera, traj[i].T_w_c, ro).depth);
    const double sigma_theta = 0.005 * scale[i], sigma_t = 0.02 * scale[i];
    Eigen::Vector3d omega, rho;
    for (int k = 0; k < 3; ++k) omega[k] = sigma_theta * normal(rng);
    for (int k = 0; k < 3; ++k) rho[k] = sigma_t * normal(rng);
    Pose delta = Pose::Identity();
    delta.linear() = Eigen::AngleAxisd(omega.norm(), omega.normalized()).toRotationMatrix();
    delta.translation() = rho;
    poses.push_back(traj[i].T_w_c * delta.inverse());  // T_true = T_w_c Exp(xi)
    uncertainty.push_back(
        PoseUncertainty::FromCovariance(DiagonalCovariance(sigma_theta, sigma_t)));
  }
  // Accuracy of the mesh at W_min = min_weight and its completeness (GT samples within 2 voxels).
  auto fuse = [&](bool aware, double min_weight) {
    IntegratorOptions o;
    o.pose_aware_weights = aware;
    o.noise_reference_sigma_m = 0.005;
    auto integrator = MakeIntegrator("weighted", o);
    TsdfGrid grid(GridOptions(0.02, 0.08));
    for (int i = 0; i < kFrames; ++i) {
      integrator->Integrate(depth[i], camera, poses[i], &grid, {}, uncertainty[i]);
    }
    MeshOptions mo;
    mo.compute_normals = false;
    mo.compute_colors = false;
    mo.min_weight = min_weight;
    eval::SurfaceEvalOptions eo;
    eo.gt_samples = 5'000;
    const eval::SurfaceEvalResult e = eval::EvaluateSurface(gt, ExtractMesh(grid, mo), eo);
    std::size_t within = 0;
    for (double d : e.completeness_distances_m) within += d <= 0.04;
    return Accuracy{e.accuracy.mean_m, e.accuracy.p90_m,
                    static_cast<double>(within) / e.completeness_distances_m.size()};
  };
  const Accuracy plain = fuse(false, 0.0);
  const Accuracy aware = fuse(true, 0.0);
  // W in units of measurements with sigma_ref = 5 mm noise: a quiet frame adds ~0.5, a noisy one
  // ~0.03, so W_min = 0.25 drops what only noisy frames saw (plain: every observed W >= 1).
  const Accuracy masked = fuse(true, 0.25);
  const double ratio = aware.mean_m / plain.mean_m;
  std::printf(
      "[ pose-aware weighted ] accuracy mean / p90, completeness (2 voxels): plain %.2f / %.2f "
      "mm, %.3f; pose-aware %.2f / %.2f mm, %.3f (mean ratio %.3f); pose-aware, W_min 0.25 "
      "%.2f / %.2f mm, %.3f\n",
      1e3 * plain.mean_m, 1e3 * plain.p90_m, plain.completeness, 1e3 * aware.mean_m,
      1e3 * aware.p90_m, aware.completeness, ratio, 1e3 * masked.mean_m, 1e3 * masked.p90_m,
      masked.completeness);
  RecordProperty("mean_ratio", std::to_string(ratio));
  // Measured 2026-12-13 (deterministic: fixed seeds): mean ratio 0.741, p90 1.13 (the sheets
  // behind the band that only noisy frames reach stay: docs/mapping.md); masked 0.30x mean,
  // 0.27x p90 at 0.88x the completeness. Bounds leave ~15 % for changes elsewhere.
  EXPECT_LT(ratio, 0.85);
  EXPECT_LT(masked.mean_m, 0.45 * plain.mean_m);
  EXPECT_LT(masked.p90_m, 0.4 * plain.p90_m);
  EXPECT_GT(masked.completeness, 0.8 * plain.completeness);
}

}  // namespace
}  // namespace dg::mapping
