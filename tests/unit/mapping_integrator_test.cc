// Integrators against hand-computed values (ALGORITHMS.md §1-§4, docs/mapping.md).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "mapping/integrator.h"
#include "mapping/rls_integrator.h"
#include "mapping/tsdf_grid.h"
#include "mapping/weighted_integrator.h"
#include "tests/unit/mapping_test_util.h"

namespace dg::mapping {
namespace {

using test::InputErrorMessage;
using ::testing::HasSubstr;

constexpr double kVoxel = 0.02;
constexpr double kMu = 0.08;

TsdfGridOptions PlaneGridOptions() {
  TsdfGridOptions o;
  o.voxel_size_m = kVoxel;
  o.truncation_m = kMu;
  return o;
}

// Voxel index at world (x, y) near the axis and height index k.
Eigen::Vector3i Voxel(int k) { return Eigen::Vector3i(0, 0, k); }

// Fuses the plane z_w = plane_z seen from an axis-aligned camera at (0, 0, camera_z).
void FusePlane(Integrator* integrator, TsdfGrid* grid, double plane_z, double camera_z = 0.0,
               const Eigen::Vector2d& camera_xy = Eigen::Vector2d::Zero()) {
  const Camera cam = test::SmallCamera();
  integrator->Integrate(test::FrontoParallelDepth(cam, plane_z, camera_z), cam,
                        test::AxisAlignedPose({camera_xy.x(), camera_xy.y(), camera_z}), grid);
}

float Tsdf(const TsdfGrid& grid, int k) {
  const auto v = grid.GetVoxel(Voxel(k));
  EXPECT_TRUE(v.has_value()) << "voxel k=" << k << " unobserved";
  return v ? v->tsdf : NAN;
}
float Weight(const TsdfGrid& grid, int k) {
  const auto v = grid.GetVoxel(Voxel(k));
  EXPECT_TRUE(v.has_value()) << "voxel k=" << k << " unobserved";
  return v ? v->weight : NAN;
}

TEST(Integrator, FactoryKnowsWeightedRlsAndRFusionOnly) {
  EXPECT_EQ(MakeIntegrator("weighted", {})->Name(), "weighted");
  EXPECT_EQ(MakeIntegrator("rls", {})->Name(), "rls");
  EXPECT_EQ(MakeIntegrator("rfusion", {})->Name(), "rfusion");
  const std::string message = InputErrorMessage([] { MakeIntegrator("kinfu", {}); });
  EXPECT_THAT(message, HasSubstr("key 'integrator'"));
  EXPECT_THAT(message, HasSubstr("'kinfu'"));
}

TEST(IntegratorOptions, CheckNamesTheKey) {
  IntegratorOptions o;
  o.max_weight = 0;
  EXPECT_THAT(InputErrorMessage([&] { MakeIntegrator("weighted", o); }),
              HasSubstr("key 'max_weight'"));
  o = {};
  o.weight_mode = WeightMode::kStereo;  // needs a baseline
  EXPECT_THAT(InputErrorMessage([&] { o.Check(); }), HasSubstr("key 'stereo_baseline_m'"));
  o = {};
  o.rls_forgetting = 1.5;
  EXPECT_THAT(InputErrorMessage([&] { o.Check(); }), HasSubstr("key 'rls_forgetting'"));
  o = {};
  o.rls_min_gain = 1.0;
  EXPECT_THAT(InputErrorMessage([&] { o.Check(); }), HasSubstr("key 'rls_min_gain'"));
  o = {};
  o.max_depth_m = o.min_depth_m;
  EXPECT_THAT(InputErrorMessage([&] { o.Check(); }), HasSubstr("key 'max_depth_m'"));
  EXPECT_EQ(ParseTruncationKind("logistic"), TruncationKind::kLogistic);
  EXPECT_EQ(ParseWeightMode("structured_light"), WeightMode::kStructuredLight);
  EXPECT_THAT(InputErrorMessage([] { ParseWeightMode("kinect"); }), HasSubstr("key 'weight_mode'"));
}

TEST(Integrator, RejectsMalformedImages) {
  TsdfGrid grid(PlaneGridOptions());
  const Camera cam = test::SmallCamera();
  auto integrator = MakeIntegrator("weighted", {});
  const cv::Mat wrong_size(10, 10, CV_32FC1, cv::Scalar(1.0));
  EXPECT_THAT(
      InputErrorMessage([&] { integrator->Integrate(wrong_size, cam, Pose::Identity(), &grid); }),
      HasSubstr("key 'depth'"));
  const cv::Mat millimetres(cam.height, cam.width, CV_16UC1, cv::Scalar(1000));
  EXPECT_THAT(
      InputErrorMessage([&] { integrator->Integrate(millimetres, cam, Pose::Identity(), &grid); }),
      HasSubstr("key 'depth'"));
  const cv::Mat gray(cam.height, cam.width, CV_8UC1, cv::Scalar(0));
  EXPECT_THAT(InputErrorMessage([&] {
                integrator->Integrate(test::FrontoParallelDepth(cam, 1.0), cam, Pose::Identity(),
                                      &grid, gray);
              }),
              HasSubstr("key 'color'"));
  EXPECT_EQ(grid.ActiveVoxelCount(), 0u);
}

TEST(WeightedIntegrator, FrontoParallelPlaneGivesHandComputedTsdf) {
  // Plane z = 1.000 m seen from four axis-aligned poses: every frame measures d = 1 - z_voxel,
  // so D = clamp(d / mu, -1, 1) exactly; voxels with d < -mu are never touched.
  TsdfGrid grid(PlaneGridOptions());
  auto integrator = MakeIntegrator("weighted", {});
  const double cz[] = {0.0, 0.1, 0.25, 0.3};
  const Eigen::Vector2d cxy[] = {{0, 0}, {0.1, 0}, {0, -0.08}, {-0.05, 0.05}};
  for (int f = 0; f < 4; ++f) FusePlane(integrator.get(), &grid, 1.0, cz[f], cxy[f]);
  // The band z in [0.92, 1.08] m crosses the blocks k = 40..47 and 48..55 only; every voxel of
  // an allocated block with d >= -mu is updated (d > mu gives +1).
  for (int k = 30; k <= 60; ++k) {
    const double z = (k + 0.5) * kVoxel;
    const double d = 1.0 - z;
    if (k < 40 || d < -kMu) {
      EXPECT_FALSE(grid.GetVoxel(Voxel(k)).has_value())
          << "k=" << k << (k < 40 ? " lies in a block the band does not cross" : " lies behind");
      continue;
    }
    EXPECT_NEAR(Tsdf(grid, k), std::clamp(d / kMu, -1.0, 1.0), 1e-5) << "k=" << k;
    EXPECT_FLOAT_EQ(Weight(grid, k), 4.0f) << "k=" << k;
  }
  EXPECT_NEAR(Tsdf(grid, 49), 0.125, 1e-5);   // z = 0.99: d = +1 cm
  EXPECT_NEAR(Tsdf(grid, 50), -0.125, 1e-5);  // z = 1.01: d = -1 cm
  EXPECT_EQ(grid.GetMetadata("integrator"), "weighted");
}

TEST(WeightedIntegrator, AveragesMeasurementsAndCapsTheWeight) {
  // Voxel z = 0.99 m. Planes at 1.00, 1.02, 0.98 m: d = 1, 3, -1 cm, D^ = 0.125, 0.375, -0.125.
  IntegratorOptions o;
  TsdfGrid grid(PlaneGridOptions());
  WeightedIntegrator integrator(o);
  FusePlane(&integrator, &grid, 1.00);
  FusePlane(&integrator, &grid, 1.02);
  EXPECT_NEAR(Tsdf(grid, 49), 0.25, 1e-6);
  FusePlane(&integrator, &grid, 0.98);
  EXPECT_NEAR(Tsdf(grid, 49), 0.125, 1e-6);
  EXPECT_FLOAT_EQ(Weight(grid, 49), 3.0f);

  // W_max = 2: once W is capped every measurement enters with gain w / (W_max + w) = 1/3, a
  // moving average: D3 = 0.25 + (-0.125 - 0.25) / 3, D4 = D3 + (0.625 - D3) / 3.
  o.max_weight = 2.0;
  TsdfGrid capped(PlaneGridOptions());
  WeightedIntegrator capped_integrator(o);
  for (double z : {1.00, 1.02, 0.98, 1.04}) FusePlane(&capped_integrator, &capped, z);
  const double d3 = 0.25 + (-0.125 - 0.25) / 3.0;
  const double d4 = d3 + (0.625 - d3) / 3.0;  // plane 1.04: d = 5 cm, D^ = 0.625
  EXPECT_NEAR(Tsdf(capped, 49), d4, 1e-6);
  EXPECT_FLOAT_EQ(Weight(capped, 49), 2.0f);
}

TEST(Truncation, LogisticHandCase) {
  IntegratorOptions o;
  o.truncation = TruncationKind::kLogistic;
  // Default k = 4 / mu = 50 / m: tanh(50 * 0.01 / 2) = tanh(0.25).
  EXPECT_NEAR(TruncatedDistance(o, 0.01, kMu), 0.24491866240370913, 1e-12);
  EXPECT_NEAR(TruncatedDistance(o, -0.03, kMu), -std::tanh(0.75), 1e-12);
  // Thesis form 1 - 2 / (1 + e^{k d}) with k = 30 / m.
  o.logistic_k_per_m = 30.0;
  EXPECT_NEAR(TruncatedDistance(o, 0.05, kMu), 1.0 - 2.0 / (1.0 + std::exp(30.0 * 0.05)), 1e-12);

  TsdfGrid grid(PlaneGridOptions());
  auto integrator = MakeIntegrator("weighted", o);
  FusePlane(integrator.get(), &grid, 1.0);
  for (int k = 44; k <= 53; ++k) {
    const double d = 1.0 - (k + 0.5) * kVoxel;
    EXPECT_NEAR(Tsdf(grid, k), 1.0 - 2.0 / (1.0 + std::exp(30.0 * d)), 1e-5) << "k=" << k;
  }
  // Linear for comparison.
  IntegratorOptions lin;
  EXPECT_DOUBLE_EQ(TruncatedDistance(lin, 0.01, kMu), 0.125);
  EXPECT_DOUBLE_EQ(TruncatedDistance(lin, 0.2, kMu), 1.0);
  EXPECT_DOUBLE_EQ(TruncatedDistance(lin, -0.2, kMu), -1.0);
}

TEST(Weights, DepthNoiseModelsHandCases) {
  IntegratorOptions o;
  EXPECT_DOUBLE_EQ(MeasurementWeight(o, 3.0, 500), 1.0);
  o.constant_weight = 2.5;
  EXPECT_DOUBLE_EQ(MeasurementWeight(o, 3.0, 500), 2.5);

  // Structured light: sigma(2 m) = 0.0012 + 0.0019 * 1.6^2 = 0.006064 m; w = (0.01 / sigma)^2.
  o.weight_mode = WeightMode::kStructuredLight;
  EXPECT_NEAR(MeasurementWeight(o, 2.0, 500), std::pow(0.01 / 0.006064, 2), 1e-9);
  EXPECT_NEAR(MeasurementWeight(o, 0.4, 500), std::pow(0.01 / 0.0012, 2), 1e-9);

  // Stereo: sigma = z^2 sigma_d / (fx B) = 4 * 0.5 / (500 * 0.2) = 0.02 m at z = 2 m.
  o.weight_mode = WeightMode::kStereo;
  o.stereo_baseline_m = 0.2;
  o.stereo_disparity_sigma_px = 0.5;
  EXPECT_NEAR(MeasurementWeight(o, 2.0, 500), 0.25, 1e-12);
  o.weight_by_view_angle = true;
  EXPECT_NEAR(MeasurementWeight(o, 2.0, 500, 0.5), 0.125, 1e-12);
}

TEST(Weights, StructuredLightWeightsEnterTheAverage) {
  // Voxel z = 0.99. Frame A: camera at 0, plane 1.00 (Z = 1.00 m, D^ = 0.125); frame B: camera
  // at z = -1, plane 1.02 (Z = 2.02 m, D^ = 0.375). D = (wA 0.125 + wB 0.375) / (wA + wB).
  IntegratorOptions o;
  o.weight_mode = WeightMode::kStructuredLight;
  auto sigma = [](double z) { return 0.0012 + 0.0019 * (z - 0.4) * (z - 0.4); };
  const double wa = std::pow(0.01 / sigma(1.00), 2), wb = std::pow(0.01 / sigma(2.02), 2);
  TsdfGrid grid(PlaneGridOptions());
  auto integrator = MakeIntegrator("weighted", o);
  FusePlane(integrator.get(), &grid, 1.00, 0.0);
  FusePlane(integrator.get(), &grid, 1.02, -1.0);
  EXPECT_NEAR(Tsdf(grid, 49), (wa * 0.125 + wb * 0.375) / (wa + wb), 1e-5);
  EXPECT_NEAR(Weight(grid, 49), wa + wb, 1e-4 * (wa + wb));
}

TEST(Weights, ViewAngleUsesTheDepthImageNormal) {
  // A plane tilted by 40 degrees about the y axis through (0, 0, 1): at every pixel the normal
  // estimated from the depth image is exact, so w = |n . ray| / |ray| of the voxel's pixel.
  const Camera cam = test::SmallCamera();
  const double theta = 40.0 * M_PI / 180.0;
  const Eigen::Vector3d n(std::sin(theta), 0.0, -std::cos(theta));
  const double offset = n.dot(Eigen::Vector3d(0, 0, 1));
  const cv::Mat depth = test::PlaneDepth(cam, Pose::Identity(), n, offset);
  IntegratorOptions o;
  o.weight_by_view_angle = true;
  TsdfGrid grid(PlaneGridOptions());
  MakeIntegrator("weighted", o)->Integrate(depth, cam, Pose::Identity(), &grid);
  int checked = 0;
  for (const Eigen::Vector3i& ijk :
       {Eigen::Vector3i(0, 0, 49), Eigen::Vector3i(3, -2, 52), Eigen::Vector3i(-4, 5, 47)}) {
    const Eigen::Vector3d p = grid.VoxelCenter(ijk);
    const Eigen::Vector2d uv = cam.Project(p);
    const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
    const double d = depth.at<float>(v, u) - p.z();
    const Eigen::Vector3d ray = cam.Unproject(u, v, 1.0);
    const auto voxel = grid.GetVoxel(ijk);
    ASSERT_TRUE(voxel.has_value());
    EXPECT_NEAR(voxel->weight, std::abs(n.dot(ray)) / ray.norm(), 1e-5);
    EXPECT_NEAR(voxel->tsdf, std::clamp(d / kMu, -1.0, 1.0), 1e-5);
    ++checked;
  }
  EXPECT_EQ(checked, 3);
}

TEST(RlsIntegrator, ForgettingWeighsRecentMeasurementsMore) {
  // One voxel (z = 0.99), measurements y = 0.125, 0.375, -0.125 with w = 1 and alpha = 0.5:
  // K = 1, 2/3, 4/7 and W = 1/P = 0.5, 0.75, 0.875, i.e. the exponentially weighted mean
  // (0.25 y1 + 0.5 y2 + y3) / 1.75; the weighted mean is (y1 + y2 + y3) / 3 = 0.125.
  IntegratorOptions o;
  o.rls_forgetting = 0.5;
  TsdfGrid grid(PlaneGridOptions());
  RlsIntegrator rls(o);
  FusePlane(&rls, &grid, 1.00);
  EXPECT_NEAR(Tsdf(grid, 49), 0.125, 1e-6);
  EXPECT_NEAR(Weight(grid, 49), 0.5, 1e-6);
  FusePlane(&rls, &grid, 1.02);
  EXPECT_NEAR(Tsdf(grid, 49), 0.125 + 2.0 / 3.0 * 0.25, 1e-6);
  EXPECT_NEAR(Weight(grid, 49), 0.75, 1e-6);
  FusePlane(&rls, &grid, 0.98);
  const double expected = (0.25 * 0.125 + 0.5 * 0.375 + 1.0 * -0.125) / 1.75;
  EXPECT_NEAR(Tsdf(grid, 49), expected, 1e-6);
  EXPECT_NEAR(Weight(grid, 49), 0.875, 1e-6);
  EXPECT_LT(Tsdf(grid, 49), 0.125) << "closer to the latest measurement than the plain mean";
  EXPECT_EQ(grid.GetMetadata("integrator"), "rls");
  EXPECT_THAT(grid.GetMetadata("integrator_parameters"), HasSubstr("rls_forgetting=0.5"));
}

TEST(RlsIntegrator, GainFloor) {
  // alpha = 1, K_min = 0.4, w = 1, y = 0.125, 0.375, -0.125, 0.625:
  // K = 1 (W 0 -> 1), 1/2 (W -> 2), 1/3 -> 0.4 (W -> 2 / 0.6), 1/(10/3 + 1) -> 0.4 (W / 0.6).
  IntegratorOptions o;
  o.rls_min_gain = 0.4;
  TsdfGrid grid(PlaneGridOptions());
  RlsIntegrator rls(o);
  double x = 0.0, W = 0.0;
  const double planes[] = {1.00, 1.02, 0.98, 1.04};
  const double ys[] = {0.125, 0.375, -0.125, 0.625};
  for (int f = 0; f < 4; ++f) {
    FusePlane(&rls, &grid, planes[f]);
    double K = 1.0 / (W + 1.0);
    double W_new = W + 1.0;
    if (K < 0.4) {
      K = 0.4;
      W_new = W / (1.0 - K);
    }
    x += K * (ys[f] - x);
    W = W_new;
    EXPECT_NEAR(Tsdf(grid, 49), x, 1e-6) << "frame " << f;
    EXPECT_NEAR(Weight(grid, 49), W, 1e-5) << "frame " << f;
  }
  EXPECT_NEAR(W, 2.0 / 0.6 / 0.6, 1e-12);
  EXPECT_NEAR(x, (0.25 + 0.4 * (-0.125 - 0.25)) + 0.4 * (0.625 - (0.25 + 0.4 * (-0.375))), 1e-12);
}

TEST(RlsIntegrator, ResetGainLetsALateMeasurementMoveTheEstimate) {
  // Ten measurements y = 0.125 (W = 10), then ResetGain (W <- 1) and one y = 0.625 with w = 1:
  // K = 1/2, D = 0.375. Without the reset K = 1/11.
  IntegratorOptions o;
  o.rls_reset_weight = 1.0;
  RlsIntegrator rls(o);
  TsdfGrid reset(PlaneGridOptions());
  for (int f = 0; f < 10; ++f) FusePlane(&rls, &reset, 1.00);
  TsdfGrid plain = reset.Clone();
  EXPECT_FLOAT_EQ(Weight(reset, 49), 10.0f);
  rls.ResetGain(&reset);
  EXPECT_FLOAT_EQ(Weight(reset, 49), 1.0f);
  EXPECT_NEAR(Tsdf(reset, 49), 0.125, 1e-6) << "the reset keeps the estimate";
  FusePlane(&rls, &reset, 1.04);
  FusePlane(&rls, &plain, 1.04);
  EXPECT_NEAR(Tsdf(reset, 49), 0.375, 1e-6);
  EXPECT_NEAR(Tsdf(plain, 49), 0.125 + 0.5 / 11.0, 1e-6);
  EXPECT_FLOAT_EQ(Weight(reset, 49), 2.0f);
}

void ExpectRlsEqualsWeighted(const IntegratorOptions& options, const char* label) {
  const auto& room = test::SmallRoom();
  TsdfGridOptions go;
  go.voxel_size_m = 0.02;
  go.truncation_m = 0.06;
  TsdfGrid weighted_grid(go), rls_grid(go);
  auto weighted = MakeIntegrator("weighted", options);
  auto rls = MakeIntegrator("rls", options);  // alpha = 1, K_min = 0 (defaults)
  for (std::size_t f = 0; f < room.depth.size(); ++f) {
    weighted->Integrate(room.depth[f], room.camera, room.poses[f], &weighted_grid);
    rls->Integrate(room.depth[f], room.camera, room.poses[f], &rls_grid);
  }
  ASSERT_GE(room.depth.size(), 10u);
  ASSERT_EQ(rls_grid.ActiveVoxelCount(), weighted_grid.ActiveVoxelCount());
  ASSERT_GT(weighted_grid.ActiveVoxelCount(), 1'000'000u);
  double max_dd = 0.0;
  std::size_t unequal_weights = 0, capped = 0;
  weighted_grid.ForEachObservedVoxel([&](const Eigen::Vector3i& ijk, const VoxelData& w) {
    const auto r = rls_grid.GetVoxel(ijk);
    ASSERT_TRUE(r.has_value());
    max_dd = std::max(max_dd, static_cast<double>(std::abs(r->tsdf - w.tsdf)));
    unequal_weights += r->weight != w.weight;
    capped += w.weight == static_cast<float>(options.max_weight);
  });
  std::printf("[ rls==weighted %s ] %zu voxels, %zu at W_max, max |dD| = %.3g\n", label,
              weighted_grid.ActiveVoxelCount(), capped, max_dd);
  EXPECT_LT(max_dd, 1e-5);
  EXPECT_EQ(unequal_weights, 0u);
}

TEST(RlsIntegrator, AlphaOneEqualsWeightedOnTheRoom) {
  IntegratorOptions constant;
  constant.max_weight = 8.0;  // some voxels reach the cap in 25 frames
  ExpectRlsEqualsWeighted(constant, "constant w, W_max 8");
  IntegratorOptions noise;
  noise.weight_mode = WeightMode::kStructuredLight;
  noise.weight_by_view_angle = true;
  ExpectRlsEqualsWeighted(noise, "structured light x cos");
}

TEST(Integrator, ColourIsAWeightedRunningAverage) {
  TsdfGridOptions go = PlaneGridOptions();
  go.use_color = true;
  TsdfGrid grid(go);
  IntegratorOptions o;
  o.weight_mode = WeightMode::kStructuredLight;
  auto integrator = MakeIntegrator("weighted", o);
  const Camera cam = test::SmallCamera();
  auto sigma = [](double z) { return 0.0012 + 0.0019 * (z - 0.4) * (z - 0.4); };
  const double wa = std::pow(0.01 / sigma(1.0), 2), wb = std::pow(0.01 / sigma(2.0), 2);
  integrator->Integrate(test::FrontoParallelDepth(cam, 1.0), cam, Pose::Identity(), &grid,
                        cv::Mat(cam.height, cam.width, CV_8UC3, cv::Scalar(0, 0, 200)));
  integrator->Integrate(test::FrontoParallelDepth(cam, 1.0, -1.0), cam,
                        test::AxisAlignedPose({0, 0, -1}), &grid,
                        cv::Mat(cam.height, cam.width, CV_8UC3, cv::Scalar(100, 0, 0)));
  const auto v = grid.GetVoxel(Voxel(49));
  ASSERT_TRUE(v.has_value());
  const double red = (wa * 200 + wb * 0) / (wa + wb), blue = (wa * 0 + wb * 100) / (wa + wb);
  EXPECT_NEAR(v->color.x(), red, 0.5 + 1e-9);
  EXPECT_EQ(v->color.y(), 0);
  EXPECT_NEAR(v->color.z(), blue, 0.5 + 1e-9);
}

TEST(Integrator, IgnoresDepthOutsideTheRange) {
  IntegratorOptions o;
  o.max_depth_m = 0.9;
  TsdfGrid grid(PlaneGridOptions());
  FusePlane(MakeIntegrator("weighted", o).get(), &grid, 1.0);
  EXPECT_EQ(grid.ActiveVoxelCount(), 0u);
  EXPECT_EQ(grid.BlockCount(), 0u);
  cv::Mat depth = test::FrontoParallelDepth(test::SmallCamera(), 1.0);
  depth.setTo(0.0f);  // zero = invalid too
  MakeIntegrator("weighted", {})->Integrate(depth, test::SmallCamera(), Pose::Identity(), &grid);
  EXPECT_EQ(grid.ActiveVoxelCount(), 0u);
}

}  // namespace
}  // namespace dg::mapping
