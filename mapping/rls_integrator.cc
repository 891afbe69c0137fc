#include "mapping/rls_integrator.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cassert>
#include <vector>

#include "mapping/projective_integration.h"

namespace dg::mapping {

RlsIntegrator::RlsIntegrator(const IntegratorOptions& options) : Integrator(options) {}

void RlsIntegrator::Integrate(const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c,
                              TsdfGrid* grid, const cv::Mat& color,
                              const PoseUncertainty& pose_uncertainty) {
  assert(grid != nullptr);
  const internal::PreparedFrame frame =
      internal::PrepareFrame(options_, depth_m, camera, T_w_c, color, *grid, pose_uncertainty);
  const std::vector<internal::BlockRefs> blocks = internal::AllocateBlocks(frame, grid);
  const float max_weight = static_cast<float>(options_.max_weight);
  const float alpha = static_cast<float>(options_.rls_forgetting);
  const float min_gain = static_cast<float>(options_.rls_min_gain);
  // ALGORITHMS.md §4 in information form, W = 1/P, R = 1/w:
  //   K = P / (P + R) = w / (W + w); K <- max(K, K_min); x <- x + K (y - x);
  //   P <- (1 - K) P / alpha  <=>  W <- alpha W / (1 - K), which is alpha (W + w) for the
  //   unfloored gain (computed so, it is bit-identical to §3 for alpha = 1).
  internal::UpdateBlocks(frame, blocks,
                         [max_weight, alpha, min_gain](float y, float w, float* x, float* W) {
                           const float sum = *W + w;
                           float gain = w / sum;
                           float information = alpha * sum;
                           if (gain < min_gain) {
                             gain = min_gain;
                             information = alpha * *W / (1.0f - gain);
                           }
                           *x += gain * (y - *x);
                           *W = std::min(information, max_weight);
                           return gain;
                         });
  internal::StampMetadata(Name(), options_, grid);
}

void RlsIntegrator::ResetGain(TsdfGrid* grid) const {
  assert(grid != nullptr);
  std::vector<WeightLeaf*> leaves;
  grid->impl().weight->tree().getNodes(leaves);
  const float cap = static_cast<float>(options_.rls_reset_weight);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size(), 16), [&](const auto& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      for (auto it = leaves[i]->beginValueOn(); it; ++it) {
        if (*it > cap) it.setValue(cap);
      }
    }
  });
}

}  // namespace dg::mapping
