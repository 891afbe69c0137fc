// TsdfGrid: conventions, options, memory, Save / Load (docs/mapping.md).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <type_traits>

#include "mapping/integrator.h"
#include "mapping/tsdf_grid.h"
#include "mapping/vdb_types.h"
#include "tests/support/test_support.h"
#include "tests/unit/mapping_test_util.h"

namespace dg::mapping {
namespace {

using test::InputErrorMessage;
using ::testing::HasSubstr;

static_assert(!std::is_copy_constructible_v<TsdfGrid>, "TsdfGrid is move-only");
static_assert(std::is_nothrow_move_constructible_v<TsdfGrid>, "TsdfGrid moves cheaply");

TEST(TsdfGridOptions, CheckNamesTheKey) {
  TsdfGridOptions o;
  o.voxel_size_m = -0.01;
  EXPECT_THAT(InputErrorMessage([&] { o.Check(); }), HasSubstr("key 'voxel_size_m'"));
  o.voxel_size_m = 0.02;
  o.truncation_m = 0.01;  // thinner than a voxel
  EXPECT_THAT(InputErrorMessage([&] { TsdfGrid grid(o); }), HasSubstr("key 'truncation_m'"));
  o.truncation_m = 0.02;
  EXPECT_NO_THROW(o.Check());
}

TEST(TsdfGrid, VoxelCentresSitAtHalfIntegerMultiples) {
  TsdfGridOptions o;
  o.voxel_size_m = 0.05;
  o.truncation_m = 0.15;
  const TsdfGrid grid(o);
  EXPECT_TRUE(grid.VoxelCenter({0, 0, 0}).isApprox(Eigen::Vector3d(0.025, 0.025, 0.025)));
  EXPECT_TRUE(grid.VoxelCenter({-1, 2, 3}).isApprox(Eigen::Vector3d(-0.025, 0.125, 0.175)));
  EXPECT_EQ(grid.VoxelIndex({0.049, -0.001, 0.05}), Eigen::Vector3i(0, -1, 1));
  for (const Eigen::Vector3i& ijk : {Eigen::Vector3i(4, -7, 9), Eigen::Vector3i(-100, 0, 33)}) {
    EXPECT_EQ(grid.VoxelIndex(grid.VoxelCenter(ijk)), ijk);
  }
  EXPECT_EQ(grid.ActiveVoxelCount(), 0u);
  EXPECT_EQ(grid.BytesPerVoxel(), 0.0);
  EXPECT_FALSE(grid.GetVoxel({0, 0, 0}).has_value());
}

TsdfGrid FusedPlane(bool color) {
  TsdfGridOptions o;
  o.voxel_size_m = 0.02;
  o.truncation_m = 0.08;
  o.use_color = color;
  TsdfGrid grid(o);
  const Camera cam = test::SmallCamera();
  auto integrator = MakeIntegrator("weighted", IntegratorOptions{});
  for (int f = 0; f < 3; ++f) {
    const double cz = 0.1 * f;
    cv::Mat bgr(cam.height, cam.width, CV_8UC3, cv::Scalar(10 + 40 * f, 100, 200));
    integrator->Integrate(test::FrontoParallelDepth(cam, 1.0 + 0.01 * f, cz), cam,
                          test::AxisAlignedPose({0.05 * f, -0.03 * f, cz}), &grid,
                          color ? bgr : cv::Mat());
  }
  return grid;
}

void ExpectSameVoxels(const TsdfGrid& a, const TsdfGrid& b) {
  ASSERT_EQ(a.ActiveVoxelCount(), b.ActiveVoxelCount());
  ASSERT_EQ(a.BlockCount(), b.BlockCount());
  std::size_t visited = 0;
  a.ForEachObservedVoxel([&](const Eigen::Vector3i& ijk, const VoxelData& v) {
    const auto other = b.GetVoxel(ijk);
    ASSERT_TRUE(other.has_value()) << ijk.transpose();
    ASSERT_EQ(v, *other) << ijk.transpose();
    ++visited;
  });
  EXPECT_EQ(visited, a.ActiveVoxelCount());
}

TEST(TsdfGrid, SaveLoadRoundTripKeepsValuesAndMetadata) {
  dg::test::TempDir dir;
  for (const bool color : {false, true}) {
    TsdfGrid grid = FusedPlane(color);
    ASSERT_GT(grid.ActiveVoxelCount(), 10000u);
    grid.SetMetadata("sequence", "room orbit");
    const std::string path = dir / (color ? "color.vdb" : "plain.vdb");
    grid.Save(path);
    const TsdfGrid loaded = TsdfGrid::Load(path);
    EXPECT_EQ(loaded.voxel_size_m(), 0.02);
    EXPECT_EQ(loaded.truncation_m(), 0.08);
    EXPECT_EQ(loaded.has_color(), color);
    EXPECT_EQ(loaded.GetMetadata("integrator"), "weighted");
    EXPECT_EQ(loaded.GetMetadata("integrator_parameters"), DescribeOptions(IntegratorOptions{}));
    EXPECT_THAT(loaded.GetMetadata("integrator_parameters"),
                HasSubstr("truncation=linear logistic_k_per_m=0 weight_mode=constant"));
    EXPECT_EQ(loaded.GetMetadata("sequence"), "room orbit");
    EXPECT_EQ(loaded.metadata(), grid.metadata());
    ExpectSameVoxels(grid, loaded);
    if (color) {
      // Frames 1..3 paint B = 10, 50, 90 with constant weights: the running average is 50.
      const auto v = loaded.GetVoxel(loaded.VoxelIndex({0.0, 0.0, 0.99}));
      ASSERT_TRUE(v.has_value());
      EXPECT_EQ(v->color, Color8(200, 100, 50));
    }
  }
}

TEST(TsdfGrid, LoadOfAMissingOrCorruptFileNamesIt) {
  dg::test::TempDir dir;
  const std::string missing = dir / "nope.vdb";
  EXPECT_THAT(InputErrorMessage([&] { TsdfGrid::Load(missing); }),
              HasSubstr(missing + ": VDB file not found"));

  const std::string text = dir / "text.vdb";
  dg::test::WriteTextFile(text, "this is not a VDB file\n");
  EXPECT_THAT(InputErrorMessage([&] { TsdfGrid::Load(text); }), HasSubstr(text + ": "));

  // A real file cut in half.
  const std::string full = dir / "full.vdb", cut = dir / "cut.vdb";
  FusedPlane(false).Save(full);
  const auto size = std::filesystem::file_size(full);
  std::filesystem::copy_file(full, cut);
  std::filesystem::resize_file(cut, size / 2);
  EXPECT_THAT(InputErrorMessage([&] { TsdfGrid::Load(cut); }), HasSubstr(cut + ": "));
}

TEST(TsdfGrid, CloneIsDeepAndMoveKeepsTheData) {
  TsdfGrid grid = FusedPlane(true);
  TsdfGrid copy = grid.Clone();
  ExpectSameVoxels(grid, copy);
  EXPECT_EQ(copy.metadata(), grid.metadata());
  // The same voxel transform to the last bit (Grid::deepCopy alone re-derives it: the voxel size
  // and inverse scales changed in the last bit, and a resumed run differed).
  const openvdb::math::Transform &a = grid.impl().tsdf->transform(),
                                 &b = copy.impl().tsdf->transform();
  EXPECT_EQ(a.voxelSize(), b.voxelSize());
  EXPECT_EQ(*a.baseMap()->getAffineMap(), *b.baseMap()->getAffineMap());
  for (const openvdb::Vec3d p :
       {openvdb::Vec3d(0.3, -1.7, 2.9), openvdb::Vec3d(12.01, 0.0, -5.5)}) {
    EXPECT_EQ(a.worldToIndex(p), b.worldToIndex(p));
  }
  // Fusing more into the original leaves the clone untouched.
  const std::size_t before = copy.ActiveVoxelCount();
  const Camera cam = test::SmallCamera();
  MakeIntegrator("weighted", {})
      ->Integrate(test::FrontoParallelDepth(cam, 1.5), cam, test::AxisAlignedPose({0.4, 0, 0}),
                  &grid);
  EXPECT_GT(grid.ActiveVoxelCount(), before);
  EXPECT_EQ(copy.ActiveVoxelCount(), before);
  TsdfGrid moved = std::move(copy);
  EXPECT_EQ(moved.ActiveVoxelCount(), before);
}

TEST(TsdfGrid, MemoryPerAllocatedVoxelIsMeasured) {
  // The synthetic room, 25 frames (the realistic case: internal nodes shared by many blocks).
  // Per tree and block, OpenVDB 10 spends sizeof(LeafNode<float, 3>) = 96 B (value mask 64 B,
  // origin, buffer handle) plus the 512 * 4 B buffer: 2144 B, 4.1875 B per voxel. So the leaf
  // floor is 8.375 B/voxel for tsdf + weight and 12.5625 B with the int32 colour tree. Internal
  // nodes add 33.8 KB per touched 128^3 region and 270 KB per touched 4096^3 region (the room
  // straddles the origin in x and y: four of them per tree), a share that falls as the map grows.
  const auto& room = test::SmallRoom();
  struct Case {
    double voxel_m;
    bool color;
    double max_overhead;  // internal nodes, B per allocated voxel, measured + margin
  };
  for (const Case& c : {Case{0.02, false, 2.5}, Case{0.02, true, 3.5}, Case{0.01, false, 1.5}}) {
    TsdfGridOptions o;
    o.voxel_size_m = c.voxel_m;
    o.truncation_m = 3 * c.voxel_m;
    o.use_color = c.color;
    TsdfGrid grid(o);
    auto integrator = MakeIntegrator("weighted", {});
    for (std::size_t f = 0; f < room.depth.size(); ++f) {
      integrator->Integrate(room.depth[f], room.camera, room.poses[f], &grid,
                            c.color ? room.color[f] : cv::Mat());
    }
    const double per_allocated = grid.BytesPerVoxel();
    const double per_active =
        static_cast<double>(grid.MemoryBytes()) / static_cast<double>(grid.ActiveVoxelCount());
    const double leaf_floor = (c.color ? 3 : 2) * 2144.0 / 512.0;
    std::printf(
        "[ memory ] %.0f cm color=%d: %zu blocks, %zu active voxels (%.0f %% of "
        "allocated), %.1f MB: %.3f B/allocated voxel (leaf floor %.3f), %.2f B/active "
        "voxel\n",
        c.voxel_m * 100, c.color, grid.BlockCount(), grid.ActiveVoxelCount(),
        100.0 * grid.ActiveVoxelCount() / grid.AllocatedVoxelCount(), grid.MemoryBytes() / 1e6,
        per_allocated, leaf_floor, per_active);
    RecordProperty(c.color ? "bytes_per_voxel_color_2cm"
                           : (c.voxel_m < 0.015 ? "bytes_per_voxel_1cm" : "bytes_per_voxel_2cm"),
                   std::to_string(per_allocated));
    EXPECT_GT(per_allocated, leaf_floor);
    EXPECT_LT(per_allocated, leaf_floor + c.max_overhead);
  }
}

}  // namespace
}  // namespace dg::mapping
