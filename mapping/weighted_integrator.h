#pragma once
// Traditional weighted fusion (Curless & Levoy 1996; ALGORITHMS.md §3, thesis Eq. 2.9-2.10):
//   D <- (W D + w D^) / (W + w),   W <- min(W + w, W_max).
// The baseline every other integrator is measured against.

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
};

}  // namespace dg::mapping
