#pragma once
// Internal to dg::mapping: the OpenVDB representation behind TsdfGrid. Include it only from
// mapping/*.cc files (openvdb.h is heavy; DESIGN.md "Heavy headers").

#include <openvdb/openvdb.h>

#include <cstdint>
#include <map>
#include <string>

#include "mapping/tsdf_grid.h"

namespace dg::mapping {

using TsdfTree = openvdb::FloatTree;
using WeightTree = openvdb::FloatTree;
using ColorTree = openvdb::Int32Tree;  ///< RGB8 packed as 0x00RRGGBB
using TsdfLeaf = TsdfTree::LeafNodeType;
using WeightLeaf = WeightTree::LeafNodeType;
using ColorLeaf = ColorTree::LeafNodeType;

constexpr int kBlockDim = static_cast<int>(TsdfLeaf::DIM);  // 8 voxels per block edge
constexpr int kBlockLog2Dim = static_cast<int>(TsdfLeaf::LOG2DIM);
static_assert(kBlockDim == 8, "voxel blocks are 8^3 OpenVDB leaves");

constexpr float kTsdfBackground = 1.0f;
constexpr float kWeightBackground = 0.0f;
constexpr std::int32_t kColorBackground = 0;

inline std::int32_t PackColor(int r, int g, int b) { return (r << 16) | (g << 8) | b; }
inline Color8 UnpackColor(std::int32_t c) {
  return Color8(static_cast<std::uint8_t>((c >> 16) & 0xFF),
                static_cast<std::uint8_t>((c >> 8) & 0xFF), static_cast<std::uint8_t>(c & 0xFF));
}

/// Index (i, j, k) -> world ((i, j, k) + 0.5) * voxel_size_m: voxel centres sit at half-integer
/// multiples of the voxel size (docs/frames.md).
openvdb::math::Transform::Ptr MakeVoxelTransform(double voxel_size_m);

struct TsdfGrid::Impl {
  TsdfGridOptions options;
  openvdb::FloatGrid::Ptr tsdf;    ///< normalised D, background +1, active = observed
  openvdb::FloatGrid::Ptr weight;  ///< W, background 0, same topology as tsdf
  openvdb::Int32Grid::Ptr color;   ///< packed RGB, background 0; null when !use_color
  std::map<std::string, std::string> metadata;
};

}  // namespace dg::mapping
