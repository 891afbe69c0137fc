#pragma once
// SORF, the spatial outlier removal filter (ALGORITHMS.md §6, thesis §5.3): three linear passes
// over a frame's points in world coordinates.
//  1. hash every point into the axis-aligned cube of edge c (aligned with the map grid) it falls in
//     and count points per cube;
//  2. a cube is *active* when its count reaches its threshold, else *potential*; the threshold
//     scales with the expected sampling density n_exp = (c fx / z)^2 at the cube's depth
//     **[choice, beyond the thesis]**: thresh = max(min_points, active_fraction * n_exp), so one
//     setting serves 1 m indoor and 40 m KITTI (the thesis uses 30 points per 8 cm cube at
//     640x480);
//  3. a potential cube survives when at least min_active_neighbours of its 26 neighbours are
//     active; otherwise its points are dropped;
//  4. **[choice, beyond the thesis]** kept cubes that form a 26-connected component holding fewer
//     than min_component_points points are dropped too: a cluster of outliers a few pixels wide
//     stays a few dozen points at any depth, while at a distance the density-scaled threshold of
//     step 2 makes its cubes active (a real object that small in the image is lost with it).
// Output: which points survive, and the active cubes (the integrator may allocate blocks there).

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core/mat.hpp>
#include <vector>

#include "core/camera.h"
#include "core/pose.h"

namespace dg::mapping {

struct SorfOptions {
  double cube_size_m = 0.08;  ///< cube edge c, metres (thesis: 8 cm = one 8^3 block at 1 cm)
  /// share of the expected samples n_exp that makes a cube active (0.03 with 12 neighbours:
  /// measured over clean, Kinect and stereo depth, docs/mapping.md "SORF")
  double active_fraction = 0.03;
  int min_points = 4;              ///< a cube never needs fewer points than this to be active
  int min_active_neighbours = 12;  ///< n_conn: active neighbours that keep a potential cube
  int min_component_points =
      100;             ///< connected groups of kept cubes with fewer points are dropped; 0 = off
  void Check() const;  ///< throws InputError naming the key
};

struct SorfResult {
  std::vector<std::uint8_t> keep;             ///< one per input point: 1 = inlier, 0 = removed
  std::vector<Eigen::Vector3i> active_cubes;  ///< cube indices floor(p / c) of active cubes
  std::size_t removed = 0;
};

/// Filters one frame. `points_w` are world points, `depth_m` their depth along the camera's
/// optical axis (same count), `fx_px` the camera's focal length. Runs in O(n), one thread. Keeps
/// its buffers between calls, so one Sorf serves one thread at a time.
class Sorf {
 public:
  explicit Sorf(const SorfOptions& options);
  SorfResult Filter(const std::vector<Eigen::Vector3f>& points_w, const std::vector<float>& depth_m,
                    double fx_px);
  /// Filters a depth image (CV_32FC1 metres, NaN invalid) seen at T_w_c: removed pixels become
  /// NaN. Returns the number removed; `active_cubes`, if given, receives the active cubes.
  std::size_t FilterDepth(cv::Mat* depth_m, const Camera& camera, const Pose& T_w_c,
                          std::vector<Eigen::Vector3i>* active_cubes = nullptr);
  const SorfOptions& options() const { return options_; }

 private:
  // Cube table: cells_ holds the frame's cubes densely (insertion order); slots_ is an
  // open-addressing hash table from a cube's key to its cell, at most half full.
  struct Cell {
    std::int64_t key;
    std::int32_t count;
    float depth_sum;
    std::uint8_t state;  // 1 potential, 2 active, 3 potential kept, 4 dropped component
    std::uint32_t component;
  };
  struct Slot {
    std::int64_t key;
    std::uint32_t cell;
  };
  void ResetTable();
  std::uint32_t CellOf(std::int64_t key);      ///< finds or inserts the cube `key`
  std::uint32_t Find(std::int64_t key) const;  ///< the cube's cell, or UINT32_MAX
  /// Passes 2-4 over cells_: sets keep_cell_ (1 = the cube's points stay) and the active cubes.
  void Classify(double fx, std::vector<Eigen::Vector3i>* active_cubes);

  SorfOptions options_;
  // Reused between calls, so a frame allocates nothing once the sizes have settled.
  std::vector<Cell> cells_;
  std::vector<Slot> slots_;
  std::vector<std::uint8_t> keep_cell_;
  std::vector<std::uint64_t> active_bits_;  // active cubes by their low 7 bits per axis
  std::vector<std::uint32_t> point_cell_;   // Filter: the cell of each point
  std::vector<Slot> recent_;                // pass 1: a direct-mapped cache of recent cubes
  std::vector<std::uint32_t> pixel_cell_;   // FilterDepth: the cell of each pixel, or none
  std::vector<std::int64_t> row_keys_;      // FilterDepth: the previous and this row's keys
  std::vector<float> column_x_;
  std::vector<std::uint32_t> members_;
};

}  // namespace dg::mapping
