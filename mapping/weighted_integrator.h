#pragma once
// Traditional weighted fusion (Curless & Levoy 1996; ALGORITHMS.md §3, thesis Eq. 2.9-2.10):
//   D <- (W D + w D^) / (W + w),   W <- min(W + w, W_max).
// The baseline every other integrator is measured against. The rule has an inverse
// (Deintegrate), which an incremental refresh uses (docs/pipeline.md "Incremental refresh").

#include <string>

#include "mapping/integrator.h"

namespace dg::mapping {

class WeightedIntegrator : public Integrator {
 public:
  /// Calls options.Check().
  explicit WeightedIntegrator(const IntegratorOptions& options);
  std::string Name() const override { return "weighted"; }
  void Integrate(const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c, TsdfGrid* grid,
                 const cv::Mat& color = {}, const PoseUncertainty& pose_uncertainty = {}) override;
  bool SupportsDeintegration() const override { return true; }
  /// The inverse of §3 (docs/mapping.md "De-integration"): with w the frame's weight and D^ its
  /// measurement, D <- (W D - w D^) / (W - w), W <- W - w, colour c <- c - w (c_frame - c) /
  /// (W - w); W - w <= 1e-4 W deactivates the voxel.
  DeintegrationStats Deintegrate(const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c,
                                 TsdfGrid* grid, const cv::Mat& color = {},
                                 const PoseUncertainty& pose_uncertainty = {}) override;
};

}  // namespace dg::mapping
