// RFusion (ALGORITHMS.md §5, docs/mapping.md "RFusion") against the weighted / RLS integrators,
// its own exact LDLT reference, a perfect plane and noisy synthetic depth.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "eval/surface_eval.h"
#include "io/synth/noise.h"
#include "mapping/integrator.h"
#include "mapping/mesh_extraction.h"
#include "mapping/rfusion_integrator.h"
#include "mapping/tsdf_grid.h"
#include "tests/unit/mapping_test_util.h"

namespace dg::mapping {
namespace {

using test::InputErrorMessage;
using ::testing::HasSubstr;

TsdfGridOptions GridOptions(double voxel_m, double truncation_m) {
  TsdfGridOptions o;
  o.voxel_size_m = voxel_m;
  o.truncation_m = truncation_m;
  return o;
}

// Largest |D_a - D_b| over the voxels observed in `a`; counts voxels missing in b or with
// different weights.
struct GridDiff {
  double max_dd = 0.0;
  std::size_t missing = 0;
  std::size_t unequal_weights = 0;
  double max_dw = 0.0;
};
GridDiff Compare(const TsdfGrid& a, const TsdfGrid& b) {
  GridDiff d;
  a.ForEachObservedVoxel([&](const Eigen::Vector3i& ijk, const VoxelData& va) {
    const auto vb = b.GetVoxel(ijk);
    if (!vb) {
      ++d.missing;
      return;
    }
    d.max_dd = std::max(d.max_dd, static_cast<double>(std::abs(va.tsdf - vb->tsdf)));
    d.max_dw = std::max(d.max_dw, static_cast<double>(std::abs(va.weight - vb->weight)));
    d.unequal_weights += va.weight != vb->weight;
  });
  return d;
}

// Frames of the room with additive Gaussian depth noise (fixed seed).
test::RoomFrames NoisyRoom(const Camera& camera, int frames, double sigma_m, std::uint64_t seed) {
  test::RoomFrames room = test::RenderRoom(camera, frames);
  synth::DepthNoiseOptions noise;
  noise.model = synth::DepthNoise::kGaussian;
  noise.gaussian_sigma_m = sigma_m;
  std::mt19937_64 rng(seed);
  for (cv::Mat& depth : room.depth) synth::ApplyDepthNoise(noise, room.camera, {}, &rng, &depth);
  return room;
}

TEST(RFusionOptions, CheckNamesTheKeysAndDescribeListsThem) {
  IntegratorOptions o;
  o.rfusion_lambda0 = -1;
  EXPECT_THAT(InputErrorMessage([&] { MakeIntegrator("rfusion", o); }),
              HasSubstr("key 'rfusion_lambda0'"));
  o = {};
  o.rfusion_reference_weight = 0;
  EXPECT_THAT(InputErrorMessage([&] { o.Check(); }), HasSubstr("key 'rfusion_reference_weight'"));
  o = {};
  o.rfusion_iterations = 0;
  EXPECT_THAT(InputErrorMessage([&] { o.Check(); }), HasSubstr("key 'rfusion_iterations'"));
  o = {};
  o.rfusion_block_sweeps = 0;
  EXPECT_THAT(InputErrorMessage([&] { o.Check(); }), HasSubstr("key 'rfusion_block_sweeps'"));
  o = {};
  o.rfusion_clamp_epsilon = 1.0;
  EXPECT_THAT(InputErrorMessage([&] { o.Check(); }), HasSubstr("key 'rfusion_clamp_epsilon'"));
  o = {};
  o.rfusion_lambda0 = 0.5;
  o.rfusion_iterations = 7;
  o.rfusion_block_sweeps = 3;
  const std::string description = DescribeOptions(o);
  EXPECT_THAT(description, HasSubstr("rfusion_lambda0=0.5"));
  EXPECT_THAT(description, HasSubstr("rfusion_reference_weight=2"));
  EXPECT_THAT(description, HasSubstr("rfusion_iterations=7"));
  EXPECT_THAT(description, HasSubstr("rfusion_block_sweeps=3"));
  EXPECT_THAT(description, HasSubstr("rfusion_clamp_epsilon=0.001"));
}

TEST(RFusionIntegrator, LambdaZeroEqualsWeightedAndRls) {
  const auto& room = test::SmallRoom();
  IntegratorOptions o;
  o.rfusion_lambda0 = 0.0;
  o.max_weight = 5.0;  // some voxels reach the cap
  const TsdfGridOptions go = GridOptions(0.02, 0.06);
  TsdfGrid weighted_grid(go), rls_grid(go), rfusion_grid(go);
  auto weighted = MakeIntegrator("weighted", o);
  auto rls = MakeIntegrator("rls", o);
  auto rfusion = MakeIntegrator("rfusion", o);
  for (std::size_t f = 0; f < 8; ++f) {
    weighted->Integrate(room.depth[f], room.camera, room.poses[f], &weighted_grid);
    rls->Integrate(room.depth[f], room.camera, room.poses[f], &rls_grid);
    rfusion->Integrate(room.depth[f], room.camera, room.poses[f], &rfusion_grid);
  }
  ASSERT_EQ(rfusion_grid.ActiveVoxelCount(), weighted_grid.ActiveVoxelCount());
  ASSERT_GT(rfusion_grid.ActiveVoxelCount(), 100'000u);
  const GridDiff vs_weighted = Compare(weighted_grid, rfusion_grid);
  const GridDiff vs_rls = Compare(rls_grid, rfusion_grid);
  std::printf("[ rfusion(lambda0=0) ] %zu voxels: max |dD| vs weighted %.3g, vs rls %.3g\n",
              rfusion_grid.ActiveVoxelCount(), vs_weighted.max_dd, vs_rls.max_dd);
  EXPECT_EQ(vs_weighted.missing, 0u);
  EXPECT_EQ(vs_weighted.max_dd, 0.0) << "same float operations as the weighted update";
  EXPECT_EQ(vs_weighted.unequal_weights, 0u);
  EXPECT_LT(vs_rls.max_dd, 1e-5);
  EXPECT_EQ(vs_rls.unequal_weights, 0u);
  EXPECT_EQ(rfusion_grid.GetMetadata("integrator"), "rfusion");
}

TEST(RFusionIntegrator, BlockSolverMatchesTheExactReference) {
  // A tiny noisy scene: the room at 81 x 61 px, 4 cm voxels, sigma = 1.5 voxels, 3 frames. Each
  // frame is fused by both solvers from the same prior (the exact result), so the difference is
  // the Gauss-Seidel solver's error of that frame alone.
  const test::RoomFrames room = NoisyRoom(test::SmallCamera(), 3, 0.06, 7);
  IntegratorOptions o;
  o.rfusion_lambda0 = 1.0;
  o.rfusion_noise_knee_voxels = 0.0;  // the solver at a fixed lambda, not the noise schedule
  constexpr int kSweeps = 60;
  o.rfusion_iterations = kSweeps;
  RFusionIntegrator rfusion(o);
  TsdfGrid exact(GridOptions(0.04, 0.12));
  double worst = 0.0, worst_weighted = 0.0;
  for (std::size_t f = 0; f < room.depth.size(); ++f) {
    TsdfGrid gs = exact.Clone();
    TsdfGrid plain = exact.Clone();
    RFusionStats gs_stats, exact_stats;
    rfusion.IntegrateWithStats(room.depth[f], room.camera, room.poses[f], &gs, {}, &gs_stats);
    rfusion.IntegrateExact(room.depth[f], room.camera, room.poses[f], &exact, {}, &exact_stats);
    MakeIntegrator("weighted", o)->Integrate(room.depth[f], room.camera, room.poses[f], &plain);
    ASSERT_GT(gs_stats.terms, 1000u);
    EXPECT_EQ(gs_stats.unknowns, exact_stats.unknowns);
    EXPECT_EQ(gs_stats.terms, exact_stats.terms);
    const GridDiff d = Compare(exact, gs);
    EXPECT_EQ(d.missing, 0u);
    EXPECT_EQ(d.max_dw, 0.0);
    worst = std::max(worst, d.max_dd);
    worst_weighted = std::max(worst_weighted, Compare(exact, plain).max_dd);
    std::printf(
        "[ rfusion gs vs exact ] frame %zu: |S| = %zu, band %zu, terms %zu, max |dD| = %.3g "
        "after %d sweeps\n",
        f, gs_stats.unknowns, gs_stats.band_unknowns, gs_stats.terms, d.max_dd, kSweeps);
  }
  std::printf("[ rfusion gs vs exact ] worst %.3g; weighted vs exact %.3g\n", worst,
              worst_weighted);
  EXPECT_LT(worst, 1e-3);
  EXPECT_GT(worst_weighted, 0.05) << "the regularisation must matter in this test";
}

TEST(RFusionIntegrator, BlockSweepsApproachTheExactReferenceFaster) {
  // rfusion_block_sweeps = k makes k passes per block visit. Against the exact solve of the same
  // frame from the same prior: 2 sweeps of 3 passes must be closer than 2 sweeps of 1 pass (the
  // extra passes do work) and 20 x 3 passes must converge like 60 sweeps of one pass.
  const test::RoomFrames room = NoisyRoom(test::SmallCamera(), 2, 0.06, 11);
  IntegratorOptions o;
  o.rfusion_lambda0 = 1.0;
  o.rfusion_noise_knee_voxels = 0.0;
  TsdfGrid prior(GridOptions(0.04, 0.12));
  MakeIntegrator("weighted", o)->Integrate(room.depth[0], room.camera, room.poses[0], &prior);
  TsdfGrid exact = prior.Clone();
  RFusionIntegrator(o).IntegrateExact(room.depth[1], room.camera, room.poses[1], &exact, {},
                                      nullptr);
  auto error = [&](int iterations, int block_sweeps) {
    IntegratorOptions oi = o;
    oi.rfusion_iterations = iterations;
    oi.rfusion_block_sweeps = block_sweeps;
    TsdfGrid gs = prior.Clone();
    RFusionIntegrator(oi).Integrate(room.depth[1], room.camera, room.poses[1], &gs);
    const GridDiff d = Compare(exact, gs);
    EXPECT_EQ(d.missing, 0u);
    std::printf("[ rfusion block sweeps ] %d sweeps x %d passes: max |dD| = %.3g\n", iterations,
                block_sweeps, d.max_dd);
    return d.max_dd;
  };
  const double one_pass = error(2, 1), three_passes = error(2, 3), converged = error(20, 3);
  EXPECT_LT(three_passes, 0.8 * one_pass);
  EXPECT_LT(converged, 1e-3);
}

TEST(RFusionIntegrator, LeavesAPerfectPlaneUntouched) {
  // Fronto-parallel plane z = 1 m, linear truncation, seen from several axis-aligned poses:
  // D = clamp(d / mu) is linear along z and constant across, so every kept second difference is
  // zero and rfusion equals weighted.
  const Camera cam = test::SmallCamera();
  IntegratorOptions o;
  o.rfusion_lambda0 = 2.0;
  o.rfusion_noise_knee_voxels = 0.0;  // full lambda although the depth is clean
  const TsdfGridOptions go = GridOptions(0.02, 0.08);
  TsdfGrid weighted_grid(go), rfusion_grid(go);
  auto weighted = MakeIntegrator("weighted", o);
  RFusionIntegrator rfusion(o);
  const double cz[] = {0.0, 0.1, 0.25, 0.3};
  const Eigen::Vector2d cxy[] = {{0, 0}, {0.1, 0}, {0, -0.08}, {-0.05, 0.05}};
  std::size_t terms = 0;
  for (int f = 0; f < 4; ++f) {
    const Pose T = test::AxisAlignedPose({cxy[f].x(), cxy[f].y(), cz[f]});
    const cv::Mat depth = test::FrontoParallelDepth(cam, 1.0, cz[f]);
    weighted->Integrate(depth, cam, T, &weighted_grid);
    RFusionStats stats;
    rfusion.IntegrateWithStats(depth, cam, T, &rfusion_grid, {}, &stats);
    terms += stats.terms;
  }
  const GridDiff d = Compare(weighted_grid, rfusion_grid);
  std::printf("[ rfusion plane ] %zu difference terms kept, max |dD| vs weighted %.3g\n", terms,
              d.max_dd);
  EXPECT_GT(terms, 10'000u) << "the band must be regularised";
  EXPECT_EQ(d.missing, 0u);
  EXPECT_LT(d.max_dd, 1e-5);
  EXPECT_EQ(d.unequal_weights, 0u);
}

struct NoisyResult {
  double mean_m = 0.0;
  double p90_m = 0.0;
};

NoisyResult FuseAndEvaluate(const std::string& name, const IntegratorOptions& o,
                            const test::RoomFrames& room, const Mesh& gt) {
  auto integrator = MakeIntegrator(name, o);
  NoisyResult r;
  TsdfGrid grid(GridOptions(0.02, 0.08));
  for (std::size_t f = 0; f < room.depth.size(); ++f) {
    integrator->Integrate(room.depth[f], room.camera, room.poses[f], &grid);
  }
  MeshOptions mo;
  mo.compute_normals = false;
  mo.compute_colors = false;
  const Mesh mesh = ExtractMesh(grid, mo);
  eval::SurfaceEvalOptions eo;
  eo.gt_samples = 20'000;  // completeness is not used here
  const eval::SurfaceEvalResult e = eval::EvaluateSurface(gt, mesh, eo);
  r.mean_m = e.accuracy.mean_m;
  r.p90_m = e.accuracy.p90_m;
  return r;
}

TEST(RFusionIntegrator, LowersTheSurfaceErrorOnNoisyDepth) {
  // Stereo-like noise: sigma = 3 cm = 1.5 voxels (2 cm voxels, mu = 4 voxels), 6 frames of the
  // room at 160 x 120. Accuracy: distance of every mesh vertex to the ground-truth mesh.
  const test::RoomFrames room = NoisyRoom(Camera{120, 120, 79.5, 59.5, 160, 120}, 6, 0.03, 11);
  const Mesh gt = synth::BuildRoom(1).GroundTruthMesh();
  IntegratorOptions o;
  o.rfusion_lambda0 = 1.0;
  const NoisyResult weighted = FuseAndEvaluate("weighted", o, room, gt);
  const NoisyResult rfusion = FuseAndEvaluate("rfusion", o, room, gt);
  std::printf(
      "[ rfusion noisy room ] mean accuracy weighted %.2f mm, rfusion %.2f mm (ratio %.3f); "
      "p90 %.2f / %.2f mm (ratio %.3f)\n",
      1e3 * weighted.mean_m, 1e3 * rfusion.mean_m, rfusion.mean_m / weighted.mean_m,
      1e3 * weighted.p90_m, 1e3 * rfusion.p90_m, rfusion.p90_m / weighted.p90_m);
  RecordProperty("mean_ratio", std::to_string(rfusion.mean_m / weighted.mean_m));
  EXPECT_LT(rfusion.mean_m, 0.95 * weighted.mean_m);
}

TEST(RFusionIntegrator, LambdaFollowsTheDepthNoise) {
  // 2 cm voxels, knee 0.25 voxels = 5 mm: clean depth switches the regulariser off, 2.5 mm
  // noise gets a quarter of lambda0, 3 cm noise (36x by the square law) the cap, lambda0; with
  // the cap raised to 10, 10 lambda0.
  const Camera camera{120, 120, 79.5, 59.5, 160, 120};
  const IntegratorOptions o;
  RFusionIntegrator rfusion(o);
  const double sigmas_m[] = {0.0, 0.0025, 0.03};
  const double want_scale[] = {0.0, 0.25, 1.0};
  for (int k = 0; k < 3; ++k) {
    const test::RoomFrames room = NoisyRoom(camera, 1, sigmas_m[k], 21);
    TsdfGrid grid(GridOptions(0.02, 0.08));
    RFusionStats stats;
    rfusion.IntegrateWithStats(room.depth[0], room.camera, room.poses[0], &grid, {}, &stats);
    std::printf("[ rfusion lambda ] noise %.4f m: estimate %.4f m, lambda scale %.3f\n",
                sigmas_m[k], stats.noise_sigma_m, stats.lambda_scale);
    EXPECT_NEAR(stats.lambda_scale, want_scale[k], 0.3 * want_scale[k] + 1e-4);
    IntegratorOptions raised = o;
    raised.rfusion_max_lambda_scale = 10.0;
    TsdfGrid grid10(GridOptions(0.02, 0.08));
    RFusionStats stats10;
    RFusionIntegrator(raised).IntegrateWithStats(room.depth[0], room.camera, room.poses[0], &grid10,
                                                 {}, &stats10);
    EXPECT_NEAR(stats10.lambda_scale, k == 2 ? 10.0 : want_scale[k], 0.3 * want_scale[k] + 1e-4);
    if (sigmas_m[k] > 0) {
      EXPECT_NEAR(stats.noise_sigma_m, sigmas_m[k], 0.15 * sigmas_m[k]);
    }
  }
}

TEST(RFusionIntegrator, CleanDepthIsWeightedBitForBit) {
  // Clean renders estimate ~1e-7 m of noise: lambda scale ~1e-9, below what moves a float, so
  // the frame is not solved at all and the grid is the weighted grid exactly.
  const test::RoomFrames room = test::RenderRoom(Camera{120, 120, 79.5, 59.5, 160, 120}, 3);
  const IntegratorOptions o;
  const TsdfGridOptions go = GridOptions(0.02, 0.08);
  TsdfGrid weighted_grid(go), rfusion_grid(go);
  auto weighted = MakeIntegrator("weighted", o);
  RFusionIntegrator rfusion(o);
  std::size_t terms = 0;
  for (std::size_t f = 0; f < room.depth.size(); ++f) {
    weighted->Integrate(room.depth[f], room.camera, room.poses[f], &weighted_grid);
    RFusionStats stats;
    rfusion.IntegrateWithStats(room.depth[f], room.camera, room.poses[f], &rfusion_grid, {},
                               &stats);
    EXPECT_LT(stats.lambda_scale, 1e-6);
    terms += stats.terms;
  }
  const GridDiff d = Compare(weighted_grid, rfusion_grid);
  EXPECT_EQ(terms, 0u);
  EXPECT_EQ(d.missing, 0u);
  EXPECT_EQ(d.max_dd, 0.0);
  EXPECT_EQ(d.unequal_weights, 0u);
}

TEST(RFusionIntegrator, CleanDepthCostsNothing) {
  // ALGORITHMS.md §5: on many clean frames regularisation can only cost; with lambda following
  // the noise, rfusion's mean / p90 error stays within 2 % of weighted (issue target <= 1.02x).
  const test::RoomFrames room = test::RenderRoom(Camera{120, 120, 79.5, 59.5, 160, 120}, 20);
  const Mesh gt = synth::BuildRoom(1).GroundTruthMesh();
  const IntegratorOptions o;
  const NoisyResult weighted = FuseAndEvaluate("weighted", o, room, gt);
  const NoisyResult rfusion = FuseAndEvaluate("rfusion", o, room, gt);
  std::printf(
      "[ rfusion clean room ] mean weighted %.3f mm, rfusion %.3f mm (ratio %.4f); p90 "
      "ratio %.4f\n",
      1e3 * weighted.mean_m, 1e3 * rfusion.mean_m, rfusion.mean_m / weighted.mean_m,
      rfusion.p90_m / weighted.p90_m);
  EXPECT_LE(rfusion.mean_m, 1.02 * weighted.mean_m);
  EXPECT_LE(rfusion.p90_m, 1.02 * weighted.p90_m);
}

}  // namespace
}  // namespace dg::mapping
