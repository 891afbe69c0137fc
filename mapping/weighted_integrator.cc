#include "mapping/weighted_integrator.h"

#include <algorithm>
#include <cassert>

#include "mapping/projective_integration.h"

namespace dg::mapping {

WeightedIntegrator::WeightedIntegrator(const IntegratorOptions& options) : Integrator(options) {}

void WeightedIntegrator::Integrate(const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c,
                                   TsdfGrid* grid, const cv::Mat& color,
                                   const PoseUncertainty& pose_uncertainty) {
  assert(grid != nullptr);
  const internal::PreparedFrame frame =
      internal::PrepareFrame(options_, depth_m, camera, T_w_c, color, *grid, pose_uncertainty);
  const std::vector<internal::BlockRefs> blocks = internal::AllocateBlocks(frame, grid);
  const float max_weight = static_cast<float>(options_.max_weight);
  // ALGORITHMS.md §3: D <- (W D + w D^) / (W + w), W <- min(W + w, W_max).
  internal::UpdateBlocks(frame, blocks, [max_weight](float y, float w, float* D, float* W) {
    const float sum = *W + w;
    const float inv_sum = 1.0f / sum;
    *D = (*W * *D + w * y) * inv_sum;
    *W = std::min(sum, max_weight);
    return w * inv_sum;  // the gain w / (W + w), for colour
  });
  internal::StampMetadata(Name(), options_, grid);
}

}  // namespace dg::mapping
