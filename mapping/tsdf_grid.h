#pragma once
// The sparse TSDF voxel grid (DESIGN.md "mapping"; docs/mapping.md). OpenVDB trees behind a pimpl:
// this header does not include openvdb.h; mapping/*.cc files reach the trees through
// mapping/vdb_types.h.
//
// Layout (docs/mapping.md):
//  - tsdf:   normalised truncated signed distance D in [-1, 1] (metres = D * truncation_m),
//            positive in front of the surface (ALGORITHMS.md §2); background +1;
//  - weight: accumulated information W >= 0 (ALGORITHMS.md §3; RLS stores W = 1/P, §4);
//  - color:  optional RGB8 packed as 0x00RRGGBB, a weighted running average.
// All three trees share one topology: voxel blocks of 8^3 voxels (OpenVDB leaf nodes), allocated
// together. A voxel is *observed* when it is active; only observed voxels carry data.
// Voxel (i, j, k) has its centre at ((i, j, k) + 0.5) * voxel_size_m in the world frame
// (docs/frames.md).
//
// Threads: one writer per grid (DESIGN.md); const methods may run concurrently with each other
// but not with a writer. Readers of a live map hold a snapshot (Clone() or a shared_ptr<const>).

#include <Eigen/Core>
#include <cstddef>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include "core/mesh.h"

namespace dg::mapping {

struct TsdfGridOptions {
  double voxel_size_m = 0.02;  ///< voxel edge tau, metres (> 0)
  double truncation_m = 0.06;  ///< truncation distance mu, metres (>= voxel_size_m)
  bool use_color = false;      ///< keep a colour grid (RGB8 running average)

  /// Throws InputError naming the offending key ("voxel_size_m", "truncation_m").
  void Check() const;
};

/// What one observed voxel holds.
struct VoxelData {
  float tsdf = 1.0f;              ///< normalised TSDF D in [-1, 1]
  float weight = 0.0f;            ///< accumulated information W
  Color8 color = Color8::Zero();  ///< RGB; zero when the grid has no colour
  bool operator==(const VoxelData& o) const {
    return tsdf == o.tsdf && weight == o.weight && color == o.color;
  }
};

class TsdfGrid {
 public:
  /// An empty grid. Calls options.Check().
  explicit TsdfGrid(const TsdfGridOptions& options);
  ~TsdfGrid();
  TsdfGrid(TsdfGrid&&) noexcept;
  TsdfGrid& operator=(TsdfGrid&&) noexcept;
  TsdfGrid(const TsdfGrid&) = delete;
  TsdfGrid& operator=(const TsdfGrid&) = delete;

  /// A deep copy (values, topology, metadata).
  TsdfGrid Clone() const;

  const TsdfGridOptions& options() const;
  double voxel_size_m() const { return options().voxel_size_m; }
  double truncation_m() const { return options().truncation_m; }
  bool has_color() const { return options().use_color; }

  /// Number of observed (active) voxels.
  std::size_t ActiveVoxelCount() const;
  /// Number of allocated 8^3 voxel blocks (OpenVDB leaf nodes).
  std::size_t BlockCount() const;
  /// Allocated voxels: BlockCount() * 512.
  std::size_t AllocatedVoxelCount() const { return BlockCount() * 512; }
  /// Memory of all trees (leaf buffers, masks, internal and root nodes) as OpenVDB's memUsage()
  /// reports it, bytes.
  std::size_t MemoryBytes() const;
  /// MemoryBytes() / AllocatedVoxelCount(); 0 for an empty grid.
  double BytesPerVoxel() const;

  /// Centre of voxel ijk in the world frame, metres.
  Eigen::Vector3d VoxelCenter(const Eigen::Vector3i& ijk) const;
  /// The voxel whose cell contains p_w: floor(p_w / voxel_size_m).
  Eigen::Vector3i VoxelIndex(const Eigen::Vector3d& p_w) const;

  /// The data of voxel ijk, or nullopt when it is not observed. Slow path (tests, tools).
  std::optional<VoxelData> GetVoxel(const Eigen::Vector3i& ijk) const;
  /// Calls fn for every observed voxel, in OpenVDB's deterministic leaf order. Slow path.
  void ForEachObservedVoxel(
      const std::function<void(const Eigen::Vector3i&, const VoxelData&)>& fn) const;

  /// String metadata saved with the grid. Integrators set "integrator" (their name) and
  /// "integrator_parameters" (all their options, "key=value ..."). The keys "voxel_size_m",
  /// "truncation_m" and "dg_format_version" are reserved (std::invalid_argument).
  void SetMetadata(const std::string& key, const std::string& value);
  /// The value of `key`, or "" when absent.
  std::string GetMetadata(const std::string& key) const;
  const std::map<std::string, std::string>& metadata() const;

  /// Writes the grid to an OpenVDB file (grids "tsdf", "weight", optionally "color"; file
  /// metadata voxel_size_m, truncation_m as doubles and every string metadata entry). The file is
  /// written to "<path>.tmp.<pid>.<n>" and renamed over `path`. Throws InputError(path) on failure.
  void Save(const std::string& path) const;
  /// Reads a file written by Save. Throws InputError naming `path` when the file is missing, not
  /// a VDB file, corrupt, or lacks the grids / metadata above.
  static TsdfGrid Load(const std::string& path);

  /// Internal representation (mapping/vdb_types.h); only mapping/*.cc can use it.
  struct Impl;
  Impl& impl() { return *impl_; }
  const Impl& impl() const { return *impl_; }

 private:
  explicit TsdfGrid(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// How two grids differ voxel by voxel (CompareGrids).
struct GridDifference {
  std::size_t common_voxels = 0;  ///< observed in both
  std::size_t only_in_a = 0, only_in_b = 0;
  double max_abs_tsdf = 0.0;    ///< max |D_a - D_b| over the common voxels
  double mean_abs_tsdf = 0.0;   ///< mean |D_a - D_b| over the common voxels
  double max_rel_weight = 0.0;  ///< max |W_a - W_b| / W_b over the common voxels
  int max_abs_color = 0;        ///< max per-channel |c_a - c_b|, levels (0 without colour)
};

/// Compares the observed voxels of two grids of the same voxel size (an incremental refresh
/// against a full rebuild, a de-integrated grid against one that never saw the frame). Serial,
/// O(observed voxels).
GridDifference CompareGrids(const TsdfGrid& a, const TsdfGrid& b);

}  // namespace dg::mapping
