// De-integration (docs/mapping.md "De-integration"): the inverse of the weighted rule
// (ALGORITHMS.md §3), checked by hand on one voxel and against a grid that never saw the frames.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "mapping/integrator.h"
#include "mapping/tsdf_grid.h"
#include "mapping/weighted_integrator.h"
#include "tests/unit/mapping_test_util.h"

namespace dg::mapping {
namespace {

using ::testing::HasSubstr;

constexpr double kVoxel = 0.02;
constexpr double kMu = 0.08;

TsdfGridOptions PlaneGridOptions() {
  TsdfGridOptions o;
  o.voxel_size_m = kVoxel;
  o.truncation_m = kMu;
  return o;
}

// The plane z_w = plane_z seen from the axis-aligned camera at the origin.
cv::Mat Plane(double plane_z) { return test::FrontoParallelDepth(test::SmallCamera(), plane_z); }

TEST(WeightedDeintegration, HandComputedSingleVoxel) {
  // Voxel (0, 0, 49), centre z = 0.99 m. Planes at 1.00, 1.02, 0.98 m: D^ = 0.125, 0.375,
  // -0.125 (d = 1, 3, -1 cm over mu = 8 cm), w = 1 each; fused D = 0.125, W = 3.
  const Camera cam = test::SmallCamera();
  TsdfGrid grid(PlaneGridOptions());
  WeightedIntegrator integrator(IntegratorOptions{});
  for (double z : {1.00, 1.02, 0.98}) integrator.Integrate(Plane(z), cam, Pose::Identity(), &grid);
  const Eigen::Vector3i voxel(0, 0, 49);
  ASSERT_NEAR(grid.GetVoxel(voxel)->tsdf, 0.125, 1e-6);
  const std::size_t blocks = grid.BlockCount();

  // Remove 1.02: D = (3 * 0.125 - 0.375) / 2 = 0, W = 2.
  DeintegrationStats s = integrator.Deintegrate(Plane(1.02), cam, Pose::Identity(), &grid);
  EXPECT_NEAR(grid.GetVoxel(voxel)->tsdf, 0.0, 1e-6);
  EXPECT_FLOAT_EQ(grid.GetVoxel(voxel)->weight, 2.0f);
  EXPECT_EQ(s.voxels_saturated, 0u);
  EXPECT_GT(s.voxels_updated, 0u);
  // Only 1.02 reaches z = 1.09 (k = 54: d = -7 cm >= -mu; the others give -9 and -11 cm): those
  // voxels are unobserved again; k = 53 (z = 1.07, d = -7 cm for 1.00) stays, D^ = -0.875.
  EXPECT_GT(s.voxels_removed, 0u);
  EXPECT_FALSE(grid.GetVoxel(Eigen::Vector3i(0, 0, 54)).has_value());
  ASSERT_TRUE(grid.GetVoxel(Eigen::Vector3i(0, 0, 53)).has_value());
  EXPECT_NEAR(grid.GetVoxel(Eigen::Vector3i(0, 0, 53))->tsdf, -0.875, 1e-6);
  EXPECT_LE(grid.BlockCount(), blocks);
  // Remove 1.00: D = (2 * 0 - 0.125) / 1 = -0.125, W = 1 (what 0.98 alone gives).
  integrator.Deintegrate(Plane(1.00), cam, Pose::Identity(), &grid);
  EXPECT_NEAR(grid.GetVoxel(voxel)->tsdf, -0.125, 1e-6);
  EXPECT_FLOAT_EQ(grid.GetVoxel(voxel)->weight, 1.0f);
  // Remove 0.98: nothing is observed any more and every block is freed.
  const std::size_t observed = grid.ActiveVoxelCount();
  const std::size_t blocks_left = grid.BlockCount();
  s = integrator.Deintegrate(Plane(0.98), cam, Pose::Identity(), &grid);
  EXPECT_EQ(s.voxels_removed, observed);
  EXPECT_EQ(s.blocks_removed, blocks_left);
  EXPECT_EQ(grid.ActiveVoxelCount(), 0u);
  EXPECT_EQ(grid.BlockCount(), 0u);
  EXPECT_FALSE(grid.GetVoxel(voxel).has_value());
}

TEST(WeightedDeintegration, TheWeightClampBreaksExactness) {
  // W_max = 2, planes 1.00, 1.02, 0.98 at voxel z = 0.99: D = 0.125, 0.25, then
  // (2 * 0.25 - 0.125) / 3 = 0.125 with W clamped to 2. Removing 0.98 computes
  // (2 * 0.125 + 0.125) / (2 - 1) = 0.375, W = 1, where the two planes alone give 0.25, W = 2.
  const Camera cam = test::SmallCamera();
  IntegratorOptions o;
  o.max_weight = 2.0;
  TsdfGrid grid(PlaneGridOptions());
  WeightedIntegrator integrator(o);
  for (double z : {1.00, 1.02, 0.98}) integrator.Integrate(Plane(z), cam, Pose::Identity(), &grid);
  const DeintegrationStats s = integrator.Deintegrate(Plane(0.98), cam, Pose::Identity(), &grid);
  const auto v = grid.GetVoxel(Eigen::Vector3i(0, 0, 49));
  ASSERT_TRUE(v.has_value());
  EXPECT_NEAR(v->tsdf, 0.375, 1e-6);
  EXPECT_FLOAT_EQ(v->weight, 1.0f);
  // Every updated voxel had reached W_max: the stats say the result is not exact.
  EXPECT_GT(s.voxels_updated, 0u);
  EXPECT_EQ(s.voxels_saturated, s.voxels_updated);
}

struct GridDiff {
  std::size_t only_a = 0, only_b = 0, common = 0;
  double max_dd = 0.0, max_rel_dw = 0.0;
  /// max |dD| / kappa, kappa = W_all / W_b: the cancellation of W D - w D^ amplifies the
  /// rounding of the fused values by up to kappa, the ratio of the weight before the removal to
  /// the weight after it.
  double max_dd_per_kappa = 0.0, max_kappa = 0.0;
  int max_dc = 0;  ///< colour, levels
};

// a (de-integrated) against b (never saw the frames); `all` is a before the removals.
GridDiff Compare(const TsdfGrid& a, const TsdfGrid& b, const TsdfGrid* all = nullptr) {
  GridDiff d;
  a.ForEachObservedVoxel([&](const Eigen::Vector3i& ijk, const VoxelData& va) {
    const auto vb = b.GetVoxel(ijk);
    if (!vb) {
      ++d.only_a;
      return;
    }
    ++d.common;
    const double dd = std::abs(static_cast<double>(va.tsdf) - vb->tsdf);
    d.max_dd = std::max(d.max_dd, dd);
    const double dw = std::abs(static_cast<double>(va.weight) - vb->weight);
    d.max_rel_dw = std::max(d.max_rel_dw, dw / vb->weight);
    const double kappa = all ? all->GetVoxel(ijk)->weight / static_cast<double>(vb->weight) : 1;
    d.max_kappa = std::max(d.max_kappa, kappa);
    d.max_dd_per_kappa = std::max(d.max_dd_per_kappa, dd / kappa);
    for (int c = 0; c < 3; ++c) {
      d.max_dc = std::max(d.max_dc, std::abs(static_cast<int>(va.color[c]) - vb->color[c]));
    }
  });
  d.only_b = b.ActiveVoxelCount() - d.common;
  return d;
}

constexpr std::size_t kB[] = {5, 12, 20};  // the frames removed; A = the other 22 of the room

bool InB(std::size_t f) { return f == kB[0] || f == kB[1] || f == kB[2]; }

// The room (25 frames, colour): fuses every frame into with_b, A only into without_b.
void FuseRoom(const WeightedIntegrator& integrator, TsdfGrid* with_b, TsdfGrid* without_b) {
  const auto& room = test::SmallRoom();
  ASSERT_EQ(room.depth.size(), 25u);
  auto& in = const_cast<WeightedIntegrator&>(integrator);
  for (std::size_t f = 0; f < room.depth.size(); ++f) {
    in.Integrate(room.depth[f], room.camera, room.poses[f], with_b, room.color[f]);
    if (!InB(f)) in.Integrate(room.depth[f], room.camera, room.poses[f], without_b, room.color[f]);
  }
}

DeintegrationStats RemoveB(WeightedIntegrator* integrator, TsdfGrid* grid) {
  const auto& room = test::SmallRoom();
  DeintegrationStats total;
  for (std::size_t f : kB) {
    const DeintegrationStats s =
        integrator->Deintegrate(room.depth[f], room.camera, room.poses[f], grid, room.color[f]);
    total.voxels_updated += s.voxels_updated;
    total.voxels_removed += s.voxels_removed;
    total.voxels_saturated += s.voxels_saturated;
  }
  return total;
}

TsdfGridOptions RoomGridOptions() {
  TsdfGridOptions go;
  go.voxel_size_m = 0.04;
  go.truncation_m = 0.12;
  go.use_color = true;
  return go;
}

// Constant weights (w = 1): fusing A and B in order and de-integrating B matches fusing A alone
// to float precision; de-integrating B and re-integrating it with moved poses matches fusing A
// and then the moved B (what an incremental refresh does).
TEST(WeightedDeintegration, RemovingFramesFromTheRoomMatchesAGridWithoutThem) {
  const auto& room = test::SmallRoom();
  WeightedIntegrator integrator(IntegratorOptions{});
  TsdfGrid with_b(RoomGridOptions()), without_b(RoomGridOptions());
  FuseRoom(integrator, &with_b, &without_b);
  ASSERT_GT(without_b.ActiveVoxelCount(), 50'000u);
  ASSERT_GT(with_b.ActiveVoxelCount(), without_b.ActiveVoxelCount());  // B sees more
  const DeintegrationStats total = RemoveB(&integrator, &with_b);
  const GridDiff d = Compare(with_b, without_b);
  std::printf(
      "[ deintegrate B, w = 1 ] %zu voxels, %zu removed, only-in-one %zu/%zu, max |dD| %.3g, "
      "max |dW|/W %.3g, max |dRGB| %d\n",
      d.common, total.voxels_removed, d.only_a, d.only_b, d.max_dd, d.max_rel_dw, d.max_dc);
  EXPECT_EQ(total.voxels_saturated, 0u);
  EXPECT_GT(total.voxels_removed, 1000u);  // voxels only B observed
  EXPECT_EQ(d.only_a, 0u);
  EXPECT_EQ(d.only_b, 0u);
  EXPECT_LT(d.max_dd, 2e-6);     // measured 4.2e-7
  EXPECT_EQ(d.max_rel_dw, 0.0);  // integer sums of w = 1 are exact in float
  // Colour is rounded to 8 bits after every blend, so its inverse is not exact.
  EXPECT_LE(d.max_dc, 8);  // measured 5

  // Move B by 3 cm and 1 degree and put it back in; compare with A then the moved B.
  Pose dT = Pose::Identity();
  dT.translation() = Eigen::Vector3d(0.03, -0.01, 0.02);
  dT.linear() = Eigen::AngleAxisd(M_PI / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
  for (std::size_t f : kB) {
    integrator.Integrate(room.depth[f], room.camera, dT * room.poses[f], &with_b, room.color[f]);
    integrator.Integrate(room.depth[f], room.camera, dT * room.poses[f], &without_b, room.color[f]);
  }
  const GridDiff m = Compare(with_b, without_b);
  std::printf(
      "[ re-integrate moved B ] %zu voxels, only-in-one %zu/%zu, max |dD| %.3g, max "
      "|dW|/W %.3g\n",
      m.common, m.only_a, m.only_b, m.max_dd, m.max_rel_dw);
  EXPECT_EQ(m.only_a, 0u);
  EXPECT_EQ(m.only_b, 0u);
  EXPECT_LT(m.max_dd, 2e-6);
  EXPECT_EQ(m.max_rel_dw, 0.0);
}

// Structured-light x view-angle weights span orders of magnitude (w -> 0 at grazing angles):
// where B carried most of a voxel's weight, W D - w D^ cancels and the float rounding of the
// fused D is amplified by kappa = W_all / W_A. |dD| / kappa stays at float precision.
TEST(WeightedDeintegration, ErrorGrowsWithTheShareOfTheRemovedWeight) {
  IntegratorOptions o;
  o.weight_mode = WeightMode::kStructuredLight;
  o.weight_by_view_angle = true;
  WeightedIntegrator integrator(o);
  TsdfGrid with_b(RoomGridOptions()), without_b(RoomGridOptions());
  FuseRoom(integrator, &with_b, &without_b);
  const TsdfGrid all = with_b.Clone();
  const DeintegrationStats total = RemoveB(&integrator, &with_b);
  const GridDiff d = Compare(with_b, without_b, &all);
  std::printf(
      "[ deintegrate B, structured light ] %zu voxels, %zu removed, only-in-one %zu/%zu, max "
      "|dD| %.3g, max kappa %.3g, max |dD|/kappa %.3g, max |dW|/W %.3g, max |dRGB| %d\n",
      d.common, total.voxels_removed, d.only_a, d.only_b, d.max_dd, d.max_kappa, d.max_dd_per_kappa,
      d.max_rel_dw, d.max_dc);
  EXPECT_EQ(total.voxels_saturated, 0u);
  EXPECT_EQ(d.only_a, 0u);
  EXPECT_GT(d.max_kappa, 100.0);        // the ill-conditioned case occurs in this scene
  EXPECT_LT(d.max_dd_per_kappa, 5e-6);  // measured 5.2e-7 (max |dD| 6e-4 at kappa 7e3)
}

// What holds for rfusion (docs/mapping.md "De-integration"): its per-frame solve couples each
// voxel to its neighbours, so removing B's data term with the weighted inverse (the only part
// of the update that has one) does not give rfusion over A alone. Quantified on the room with
// lambda0 = 1 on every frame (rfusion_noise_knee_voxels = 0), against the same for weighted.
TEST(Deintegration, TheWeightedInverseDoesNotUndoRFusion) {
  const auto& room = test::SmallRoom();
  IntegratorOptions o;
  o.rfusion_noise_knee_voxels = 0.0;  // lambda0 on every frame, clean depth or not
  auto rfusion = MakeIntegrator("rfusion", o);
  WeightedIntegrator inverse(o);
  TsdfGridOptions go = RoomGridOptions();
  go.use_color = false;
  TsdfGrid with_b(go), without_b(go);
  for (std::size_t f = 0; f < room.depth.size(); ++f) {
    rfusion->Integrate(room.depth[f], room.camera, room.poses[f], &with_b);
    if (!InB(f)) rfusion->Integrate(room.depth[f], room.camera, room.poses[f], &without_b);
  }
  for (std::size_t f : kB) inverse.Deintegrate(room.depth[f], room.camera, room.poses[f], &with_b);
  const GridDifference d = CompareGrids(with_b, without_b);
  std::printf(
      "[ rfusion, B's data term removed ] %zu voxels, only in one %zu / %zu, max |dD| "
      "%.3g, mean |dD| %.3g\n",
      d.common_voxels, d.only_in_a, d.only_in_b, d.max_abs_tsdf, d.mean_abs_tsdf);
  // The weights are the weighted ones (rfusion's W update is §3's), so they still match ...
  EXPECT_LT(d.max_rel_weight, 1e-5);
  // ... but the smoothing B's solves applied to its neighbours stays: far above float rounding.
  EXPECT_GT(d.mean_abs_tsdf, 1e-4);
  EXPECT_GT(d.max_abs_tsdf, 1e-2);
}

TEST(Deintegration, RlsAndRFusionSayTheyCannot) {
  const Camera cam = test::SmallCamera();
  for (const char* name : {"rls", "rfusion"}) {
    auto integrator = MakeIntegrator(name, {});
    EXPECT_FALSE(integrator->SupportsDeintegration()) << name;
    TsdfGrid grid(PlaneGridOptions());
    integrator->Integrate(Plane(1.0), cam, Pose::Identity(), &grid);
    const std::string message = test::InputErrorMessage(
        [&] { integrator->Deintegrate(Plane(1.0), cam, Pose::Identity(), &grid); });
    EXPECT_THAT(message, HasSubstr("not supported for integrator '" + std::string(name) + "'"));
    EXPECT_THAT(message, HasSubstr("integrator"));
  }
  EXPECT_TRUE(MakeIntegrator("weighted", {})->SupportsDeintegration());
}

}  // namespace
}  // namespace dg::mapping
