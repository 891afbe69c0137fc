#pragma once
// RLSFusion: recursive least squares per voxel (ALGORITHMS.md §4, thesis §5.1).
// State x = D, variance P, stored as information W = 1/P in the weight grid. Measurement y = D^
// with variance R = 1/w:
//   K = P / (P + R) = w / (W + w),  K <- max(K, K_min),  x <- x + K (y - x),
//   P <- (1 - K) P / alpha   <=>   W <- alpha W / (1 - K)   (= alpha (W + w) when K is not
//   floored), W <- min(W, W_max).
// With alpha = 1 and K_min = 0 this is exactly §3 (the weights are bit-identical, D equal to float
// rounding); alpha < 1 forgets exponentially (weight of a measurement n frames old: alpha^n).

#include <string>

#include "mapping/integrator.h"

namespace dg::mapping {

class RlsIntegrator : public Integrator {
 public:
  /// Calls options.Check().
  explicit RlsIntegrator(const IntegratorOptions& options);
  std::string Name() const override { return "rls"; }
  void Integrate(const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c, TsdfGrid* grid,
                 const cv::Mat& color = {}, const PoseUncertainty& pose_uncertainty = {}) override;

  /// On-demand gain reset (thesis Fig. 5.5): P <- max(P, 1 / rls_reset_weight) for every observed
  /// voxel of `grid`, i.e. W <- min(W, rls_reset_weight). The estimates D stay; the next
  /// measurement moves them with gain >= w / (w + rls_reset_weight). Parallel over blocks.
  void ResetGain(TsdfGrid* grid) const;
};

}  // namespace dg::mapping
