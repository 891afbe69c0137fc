#include "mapping/rls_integrator.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cassert>
#include <vector>

#include "mapping/projective_integration.h"

namespace dg::mapping {

namespace {

// ALGORITHMS.md §4 in information form, W = 1/P, R = 1/w:
//   K = P / (P + R) = w / (W + w); K <- max(K, K_min); x <- x + K (y - x);
//   P <- (1 - K) P / alpha  <=>  W <- alpha W / (1 - K), which is alpha (W + w) for the
//   unfloored gain (computed so, it is bit-identical to §3 for alpha = 1).
struct RlsRule {
  float max_weight, alpha, min_gain;
  float operator()(float y, float w, float* x, float* W) const {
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
  }
#if defined(__SSE2__)
  static constexpr bool kFourWide = true;
  // The same operations on four consecutive voxels, kept where `ok`.
  void Apply4(__m128 y, __m128 w, __m128 ok, float* x, float* W) const {
    const __m128 x_old = _mm_loadu_ps(x), w_old = _mm_loadu_ps(W);
    const __m128 v_alpha = _mm_set1_ps(alpha), v_min_gain = _mm_set1_ps(min_gain);
    const __m128 sum = _mm_add_ps(w_old, w);
    const __m128 plain_gain = _mm_div_ps(w, sum);
    const __m128 floored = _mm_cmplt_ps(plain_gain, v_min_gain);
    const __m128 gain = internal::Select(floored, v_min_gain, plain_gain);
    const __m128 floored_information =
        _mm_div_ps(_mm_mul_ps(v_alpha, w_old), _mm_sub_ps(_mm_set1_ps(1.0f), v_min_gain));
    const __m128 information =
        internal::Select(floored, floored_information, _mm_mul_ps(v_alpha, sum));
    const __m128 x_new = _mm_add_ps(x_old, _mm_mul_ps(gain, _mm_sub_ps(y, x_old)));
    const __m128 w_new = _mm_min_ps(information, _mm_set1_ps(max_weight));
    _mm_storeu_ps(x, internal::Select(ok, x_new, x_old));
    _mm_storeu_ps(W, internal::Select(ok, w_new, w_old));
  }
#endif
};

}  // namespace

RlsIntegrator::RlsIntegrator(const IntegratorOptions& options) : Integrator(options) {}

void RlsIntegrator::Integrate(const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c,
                              TsdfGrid* grid, const cv::Mat& color,
                              const PoseUncertainty& pose_uncertainty) {
  assert(grid != nullptr);
  const internal::PreparedFrame frame =
      internal::PrepareFrame(options_, depth_m, camera, T_w_c, color, *grid, pose_uncertainty);
  const std::vector<internal::BlockRefs> blocks = internal::AllocateBlocks(frame, grid);
  internal::UpdateBlocks(
      frame, blocks,
      RlsRule{static_cast<float>(options_.max_weight), static_cast<float>(options_.rls_forgetting),
              static_cast<float>(options_.rls_min_gain)});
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
