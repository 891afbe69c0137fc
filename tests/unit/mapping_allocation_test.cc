// Block allocation of the projective scheme (docs/mapping.md "Projective integration", step 1):
// a frame allocates exactly the 8^3 blocks that the truncation bands of its valid rays cross,
// checked against a reference that clips every pixel's band segment against every candidate
// block (slab test in double precision).

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <set>
#include <tuple>

#include "mapping/integrator.h"
#include "mapping/tsdf_grid.h"
#include "mapping/vdb_types.h"
#include "tests/unit/mapping_test_util.h"

namespace dg::mapping {
namespace {

using Block = std::tuple<int, int, int>;

// True when the segment a -> b meets the box [lo, lo + 1]^3 grown by `grow` (block units).
bool SegmentMeetsBox(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& lo,
                     double grow) {
  double t_in = 0.0, t_out = 1.0;
  for (int k = 0; k < 3; ++k) {
    const double box_lo = lo[k] - grow, box_hi = lo[k] + 1.0 + grow;
    const double d = b[k] - a[k];
    if (std::abs(d) < 1e-15) {
      if (a[k] < box_lo || a[k] > box_hi) return false;
      continue;
    }
    double t0 = (box_lo - a[k]) / d, t1 = (box_hi - a[k]) / d;
    if (t0 > t1) std::swap(t0, t1);
    t_in = std::max(t_in, t0);
    t_out = std::min(t_out, t1);
  }
  return t_in <= t_out;
}

struct Reference {
  std::set<Block> must;  // the band clearly crosses them
  std::set<Block> may;   // the band crosses them or passes within `margin` of them
};

// Every valid pixel's band [z - mu, z + mu] (near end at least 1 mm) against the blocks around it.
Reference ReferenceBlocks(const cv::Mat& depth, const Camera& cam, const Pose& T_w_c,
                          double voxel_m, double mu_m, const IntegratorOptions& options,
                          double margin) {
  Reference ref;
  const double block_m = 8.0 * voxel_m;
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const double z = depth.at<float>(v, u);
      if (!(z > 0.0 && z >= options.min_depth_m && z <= options.max_depth_m)) continue;
      const Eigen::Vector3d ray = cam.Unproject(u, v, 1.0);
      const Eigen::Vector3d a = (T_w_c * (ray * std::max(z - mu_m, 1e-3))) / block_m;
      const Eigen::Vector3d b = (T_w_c * (ray * (z + mu_m))) / block_m;
      const Eigen::Vector3d lo = a.cwiseMin(b), hi = a.cwiseMax(b);
      for (int x = static_cast<int>(std::floor(lo.x() - margin));
           x <= static_cast<int>(std::floor(hi.x() + margin)); ++x) {
        for (int y = static_cast<int>(std::floor(lo.y() - margin));
             y <= static_cast<int>(std::floor(hi.y() + margin)); ++y) {
          for (int w = static_cast<int>(std::floor(lo.z() - margin));
               w <= static_cast<int>(std::floor(hi.z() + margin)); ++w) {
            const Eigen::Vector3d corner(x, y, w);
            if (SegmentMeetsBox(a, b, corner, margin)) ref.may.insert({x, y, w});
            if (SegmentMeetsBox(a, b, corner, -margin)) ref.must.insert({x, y, w});
          }
        }
      }
    }
  }
  return ref;
}

std::set<Block> AllocatedBlocks(const TsdfGrid& grid) {
  std::set<Block> blocks;
  for (auto leaf = grid.impl().tsdf->tree().cbeginLeaf(); leaf; ++leaf) {
    const openvdb::Coord o = leaf->origin();
    blocks.insert({o.x() / kBlockDim, o.y() / kBlockDim, o.z() / kBlockDim});
  }
  // Origins are multiples of 8, so the division is exact for negative coordinates too.
  return blocks;
}

TEST(ProjectiveIntegration, AllocatesExactlyTheBlocksTheBandsCross) {
  const test::RoomFrames& room = test::SmallRoom();
  // 1 block of band (mu = 4 voxels), 3 blocks (12 voxels), and 10 blocks (40 voxels: walks
  // longer than the 16 blocks a walk remembers).
  struct Case {
    double voxel_m;
    double mu_voxels;
    int frame;
  };
  const Case cases[] = {{0.02, 4, 0}, {0.02, 4, 9}, {0.01, 12, 17}, {0.01, 40, 5}};
  constexpr double kMargin = 1e-4;  // blocks: float rounding of the segment ends
  for (const Case& c : cases) {
    SCOPED_TRACE("voxel " + std::to_string(c.voxel_m) + " m, mu " + std::to_string(c.mu_voxels) +
                 " voxels, frame " + std::to_string(c.frame));
    cv::Mat depth = room.depth[c.frame].clone();
    // Invalid pixels of every kind, so walks restart after them: NaN, 0, beyond max depth.
    for (int v = 0; v < depth.rows; v += 7) {
      depth.at<float>(v, (3 * v) % depth.cols) = std::numeric_limits<float>::quiet_NaN();
      depth.at<float>(v, (5 * v + 1) % depth.cols) = 0.0f;
      depth.at<float>(v, (11 * v + 2) % depth.cols) = 50.0f;
    }
    TsdfGridOptions grid_options;
    grid_options.voxel_size_m = c.voxel_m;
    grid_options.truncation_m = c.mu_voxels * c.voxel_m;
    TsdfGrid grid(grid_options);
    IntegratorOptions options;
    MakeIntegrator("weighted", options)->Integrate(depth, room.camera, room.poses[c.frame], &grid);
    const std::set<Block> allocated = AllocatedBlocks(grid);
    const Reference ref = ReferenceBlocks(depth, room.camera, room.poses[c.frame], c.voxel_m,
                                          grid_options.truncation_m, options, kMargin);
    ASSERT_GT(ref.must.size(), 50u);
    std::size_t missing = 0, extra = 0;
    for (const Block& b : ref.must) missing += allocated.count(b) == 0;
    for (const Block& b : allocated) extra += ref.may.count(b) == 0;
    EXPECT_EQ(missing, 0u) << "blocks the bands cross that were not allocated";
    EXPECT_EQ(extra, 0u) << "blocks allocated that no band crosses";
    // The margin only decides blocks the bands graze.
    EXPECT_LT(ref.may.size() - ref.must.size(), ref.must.size() / 100 + 2);
    printf("[ allocation ] voxel %.2f m, mu %.0f voxels: %zu blocks (reference %zu..%zu)\n",
           c.voxel_m, c.mu_voxels, allocated.size(), ref.must.size(), ref.may.size());
  }
}

}  // namespace
}  // namespace dg::mapping
