#pragma once
// RFusion: regularised recursive fusion (ALGORITHMS.md §5, thesis §5.2 and Appendix A.1;
// docs/mapping.md "RFusion").
//
// For one frame let S be the voxels the frame updates (those that get a measurement (y, w) from
// the projective scheme, §2). The update solves
//   min_x  sum_{v in S} W_v (x_v - xbar_v)^2 + w_v (x_v - y_v)^2
//        + sum_{v in S} lambda_v sum_{a in {x,y,z}} (x_{v-e_a} - 2 x_v + x_{v+e_a})^2,
// prior xbar = D and W from the grid, lambda_v = s lambda0 w_ref / (w_ref + W_v), where the
// frame's scale s = min(s_max, (sigma / (knee voxel))^2) follows its depth noise sigma, estimated
// from the depth image (mapping/depth_noise.h; knee = rfusion_noise_knee_voxels, 0 = s = 1).
// Neighbours outside S are constants (their grid values). A difference term is dropped when one of
// its three voxels is unobserved or clamped (band restriction: |y| or, with W > 0, |xbar| >= 1 -
// eps inside S; |D| >= 1 - eps outside S). Then W <- min(W + w, W_max).
//
// Solver: the frame's blocks are swept rfusion_iterations times with Gauss-Seidel (over-relaxed by
// rfusion_relaxation), warm started
// from the weighted result (W xbar + w y) / (W + w). The stencil reaches two voxels into the
// face-adjacent blocks, so blocks of equal parity (bx + by + bz even / odd) never share an unknown
// or a term: each sweep updates the even blocks in parallel (TBB), then the odd ones, which is an
// exact, deterministic Gauss-Seidel sweep over all of S. With rfusion_block_sweeps = k > 1 each
// block's visit makes k passes over its band before the next block reads it (a block
// Gauss-Seidel / multiplicative Schwarz order, still deterministic): the block's values and halo
// are read once per visit and the k passes run in cache. Only voxels touched by a kept difference
// term are iterated; the others keep the weighted result. IntegrateExact solves the same system
// with a sparse LDLT factorisation (Eigen), the reference for tests and tiny grids.
// With rfusion_lambda0 = 0 the update is §3 / §4 (alpha = 1) to float rounding.

#include <cstddef>
#include <string>

#include "mapping/integrator.h"

namespace dg::mapping {

/// Figures of one frame's solve (tests, benchmarks, the report).
struct RFusionStats {
  std::size_t unknowns = 0;       ///< |S|: voxels updated by the frame
  std::size_t band_unknowns = 0;  ///< voxels of S touched by a kept difference term
  std::size_t terms = 0;          ///< kept difference terms (centre, axis)
  double noise_sigma_m = 0.0;     ///< the frame's depth noise estimate (0 when not estimated)
  double lambda_scale = 1.0;      ///< lambda / (lambda0 w_ref / (w_ref + W)) of this frame
  // Wall time of the stages, ms (docs/mapping.md "RFusion", `dualgrid bench integrate`).
  double prepare_ms = 0.0;     ///< checks, block allocation, noise estimate
  double measure_ms = 0.0;     ///< snapshot and measurement pass (the weighted result, warm start)
  double neighbours_ms = 0.0;  ///< the face neighbours of the frame's blocks
  double rows_ms = 0.0;        ///< kept terms, band rows
  double solve_ms = 0.0;       ///< the sweeps (or the exact solve) and the write-back
};

class RFusionIntegrator : public Integrator {
 public:
  /// Calls options.Check().
  explicit RFusionIntegrator(const IntegratorOptions& options);
  std::string Name() const override { return "rfusion"; }
  /// Per-block Gauss-Seidel solve (rfusion_iterations sweeps of rfusion_block_sweeps passes per
  /// block), see the file comment.
  void Integrate(const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c, TsdfGrid* grid,
                 const cv::Mat& color = {}, const PoseUncertainty& pose_uncertainty = {}) override;
  /// Integrate, reporting the solve's figures in `stats` (may be null).
  void IntegrateWithStats(const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c,
                          TsdfGrid* grid, const cv::Mat& color, RFusionStats* stats,
                          const PoseUncertainty& pose_uncertainty = {}) const;
  /// The same frame update with the exact minimiser (one sparse LDLT over all of S, double
  /// precision). Memory and time grow quickly with |S|: tests and tiny grids only.
  void IntegrateExact(const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c,
                      TsdfGrid* grid, const cv::Mat& color = {}, RFusionStats* stats = nullptr,
                      const PoseUncertainty& pose_uncertainty = {}) const;

 private:
  void Run(bool exact, const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c,
           TsdfGrid* grid, const cv::Mat& color, RFusionStats* stats,
           const PoseUncertainty& pose_uncertainty) const;
};

}  // namespace dg::mapping
