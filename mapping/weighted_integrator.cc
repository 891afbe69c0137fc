#include "mapping/weighted_integrator.h"

#include <algorithm>
#include <cassert>
#include <cstdint>
#include <vector>

#include "mapping/projective_integration.h"

namespace dg::mapping {

namespace {

// ALGORITHMS.md §3: D <- (W D + w D^) / (W + w), W <- min(W + w, W_max).
struct WeightedRule {
  float max_weight;
  float operator()(float y, float w, float* D, float* W) const {
    const float sum = *W + w;
    const float inv_sum = 1.0f / sum;
    *D = (*W * *D + w * y) * inv_sum;
    *W = std::min(sum, max_weight);
    return w * inv_sum;  // the gain w / (W + w), for colour
  }
#if defined(__SSE2__)
  static constexpr bool kFourWide = true;
  // The same operations on four consecutive voxels, kept where `ok`.
  void Apply4(__m128 y, __m128 w, __m128 ok, float* D, float* W) const {
    const __m128 d_old = _mm_loadu_ps(D), w_old = _mm_loadu_ps(W);
    const __m128 sum = _mm_add_ps(w_old, w);
    const __m128 inv_sum = _mm_div_ps(_mm_set1_ps(1.0f), sum);
    const __m128 d_new =
        _mm_mul_ps(_mm_add_ps(_mm_mul_ps(w_old, d_old), _mm_mul_ps(w, y)), inv_sum);
    const __m128 w_new = _mm_min_ps(sum, _mm_set1_ps(max_weight));
    _mm_storeu_ps(D, internal::Select(ok, d_new, d_old));
    _mm_storeu_ps(W, internal::Select(ok, w_new, w_old));
  }
#endif
};

}  // namespace

WeightedIntegrator::WeightedIntegrator(const IntegratorOptions& options) : Integrator(options) {}

void WeightedIntegrator::Integrate(const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c,
                                   TsdfGrid* grid, const cv::Mat& color,
                                   const PoseUncertainty& pose_uncertainty) {
  assert(grid != nullptr);
  const internal::PreparedFrame frame =
      internal::PrepareFrame(options_, depth_m, camera, T_w_c, color, *grid, pose_uncertainty);
  const std::vector<internal::BlockRefs> blocks = internal::AllocateBlocks(frame, grid);
  internal::UpdateBlocks(frame, blocks, WeightedRule{static_cast<float>(options_.max_weight)});
  internal::StampMetadata(Name(), options_, grid);
}

namespace {

// Per-block counts of one de-integration (each block is updated by one thread).
struct BlockCounts {
  std::size_t updated = 0, saturated = 0;
};

// The inverse of §3 on one voxel, with per-block counts (UpdateBlocksIndexed rule).
struct InverseUpdate {
  float max_weight;
  BlockCounts* counts;  // one per block
  void BeginBlock(std::size_t /*b*/) const {}
  float operator()(std::size_t b, int /*n*/, float y, float w, float* D, float* W) const {
    const float W_before = *W;
    if (!(W_before > 0.0f)) return 0.0f;  // not observed: nothing to remove (cleaned below)
    ++counts[b].updated;
    if (W_before >= max_weight) ++counts[b].saturated;  // the clamp lost part of w
    const float remaining = W_before - w;
    // Float rounding of the sums leaves a residue of order n eps W after n frames, never 1e-4 W.
    if (!(remaining > 1e-4f * W_before)) {
      *W = 0.0f;  // deactivated by the clean-up pass
      return 0.0f;
    }
    *D = (W_before * *D - w * y) / remaining;
    *W = remaining;
    // Colour: c_old = (W c - w c_f) / (W - w) = c + K (c_f - c) with the gain K = -w / (W - w).
    return -w / remaining;
  }
};

}  // namespace

DeintegrationStats WeightedIntegrator::Deintegrate(const cv::Mat& depth_m, const Camera& camera,
                                                   const Pose& T_w_c, TsdfGrid* grid,
                                                   const cv::Mat& color,
                                                   const PoseUncertainty& pose_uncertainty) {
  assert(grid != nullptr);
  const internal::PreparedFrame frame =
      internal::PrepareFrame(options_, depth_m, camera, T_w_c, color, *grid, pose_uncertainty);
  // The blocks the frame allocated when it was integrated; none is allocated here.
  const std::vector<internal::BlockRefs> blocks = internal::FindBlocks(frame, grid);
  std::vector<BlockCounts> counts(blocks.size());
  // docs/mapping.md "De-integration": D <- (W D - w D^) / (W - w), W <- W - w.
  internal::UpdateBlocksIndexed(
      frame, blocks, InverseUpdate{static_cast<float>(options_.max_weight), counts.data()});

  // Clean-up: voxels with W = 0 (removed, or never observed but marked by the loop) become
  // unobserved with background values; blocks left without an observed voxel are freed.
  std::vector<std::size_t> removed(blocks.size(), 0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks.size(), 16), [&](const auto& r) {
    for (std::size_t b = r.begin(); b != r.end(); ++b) {
      const internal::BlockRefs& block = blocks[b];
      float* const D = block.tsdf->buffer().data();
      float* const W = block.weight->buffer().data();
      std::int32_t* const C = block.color ? block.color->buffer().data() : nullptr;
      for (openvdb::Index n = 0; n < TsdfLeaf::SIZE; ++n) {
        if (!block.tsdf->isValueOn(n) || W[n] > 0.0f) continue;
        D[n] = kTsdfBackground;
        W[n] = kWeightBackground;
        block.tsdf->setValueOff(n);
        block.weight->setValueOff(n);
        if (C) {
          C[n] = kColorBackground;
          block.color->setValueOff(n);
        }
        ++removed[b];
      }
    }
  });
  DeintegrationStats stats;
  TsdfGrid::Impl& g = grid->impl();
  for (std::size_t b = 0; b < blocks.size(); ++b) {
    stats.voxels_updated += counts[b].updated;
    stats.voxels_saturated += counts[b].saturated;
    stats.voxels_removed += removed[b];
    if (!blocks[b].tsdf->isEmpty()) continue;
    // No observed voxel left: free the block in all three trees (an inactive background tile).
    const openvdb::Coord origin = blocks[b].tsdf->origin();
    delete g.tsdf->tree().stealNode<TsdfLeaf>(origin, kTsdfBackground, false);
    delete g.weight->tree().stealNode<WeightLeaf>(origin, kWeightBackground, false);
    if (g.color) delete g.color->tree().stealNode<ColorLeaf>(origin, kColorBackground, false);
    ++stats.blocks_removed;
  }
  internal::StampMetadata(Name(), options_, grid);
  return stats;
}

}  // namespace dg::mapping
