#pragma once
// Reading a fused TsdfGrid along rays: the trilinear TSDF at a point and the first zero crossing
// (front -> back, + to -) along a ray. Used by the thesis experiments (`dualgrid experiment`,
// docs/experiments.md) to compare each integrator's implicit surface with an analytic truth,
// the way the thesis measures its 1-D "SDF signals" (ALGORITHMS.md §9).
//
// Threads: a TsdfProbe caches OpenVDB accessors and is not thread safe; use one per thread. It
// reads the grid, so no writer may run while it is alive (DESIGN.md: one writer per grid).

#include <Eigen/Core>
#include <memory>
#include <optional>

#include "mapping/tsdf_grid.h"

namespace dg::mapping {

struct RayProbeOptions {
  /// Sampling step along the ray, metres; 0 = a quarter of the voxel size (> 0 otherwise).
  double step_m = 0.0;
  /// A sample is valid only when all 8 voxels of its trilinear stencil are observed with a weight
  /// of at least this (the mesh extraction's W_min rule, docs/mapping.md).
  double min_weight = 0.0;

  /// Throws InputError naming the offending key ("step_m", "min_weight").
  void Check() const;
};

class TsdfProbe {
 public:
  /// Calls options.Check(). `grid` must outlive the probe.
  explicit TsdfProbe(const TsdfGrid& grid, const RayProbeOptions& options = {});
  ~TsdfProbe();
  TsdfProbe(const TsdfProbe&) = delete;
  TsdfProbe& operator=(const TsdfProbe&) = delete;

  /// Trilinear interpolation of the normalised TSDF D at world point p_w (voxel centres at
  /// (ijk + 0.5) * voxel_size_m); nullopt unless the 8 stencil voxels are observed with
  /// W >= min_weight.
  std::optional<double> Sample(const Eigen::Vector3d& p_w);

  /// The smallest t in [t_min_m, t_max_m] where D(origin + t dir) changes from >= 0 to < 0
  /// between two consecutive valid samples (spacing step_m), refined by linear interpolation of
  /// the two samples; nullopt when there is none. `dir` must be a unit vector (t in metres).
  std::optional<double> ZeroCrossing(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                     double t_min_m, double t_max_m);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dg::mapping
