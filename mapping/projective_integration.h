#pragma once
// Internal to dg::mapping: the projective integration scheme shared by all integrators
// (ALGORITHMS.md §2). Include only from mapping/*.cc (it pulls in OpenVDB through vdb_types.h).
//
// Integrate = PrepareFrame (checks, per-pixel depth and weight) -> AllocateBlocks (walk the band
// [Z - mu, Z + mu] of every valid ray through the 8^3 blocks, 3-D DDA at block resolution) ->
// UpdateBlocks (parallel over the frame's blocks; per voxel a fusion rule `Update`).

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <opencv2/core/mat.hpp>
#include <type_traits>
#include <vector>

#include "mapping/integrator.h"
#include "mapping/vdb_types.h"

namespace dg::mapping::internal {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "value-mask bytes assume little endian");

/// One depth frame made ready for the voxel loop.
struct PreparedFrame {
  int width = 0;
  int height = 0;
  float fx = 0, fy = 0, cx = 0, cy = 0;
  std::vector<float> depth_m;  ///< row-major; NaN where invalid or outside [min, max] depth
  std::vector<float> weight;   ///< row-major per-pixel w; empty = constant_weight everywhere
  float constant_weight = 1.0f;
  const cv::Mat* color = nullptr;                       ///< CV_8UC3 BGR, or null when not fused
  Eigen::Matrix3d R_c_w = Eigen::Matrix3d::Identity();  ///< world -> camera rotation
  Eigen::Vector3d t_c_w = Eigen::Vector3d::Zero();
  Pose T_w_c = Pose::Identity();
  double voxel_size_m = 0.0;
  float truncation_m = 0.0f;
  TruncationKind truncation = TruncationKind::kLinear;
  float logistic_k_per_m = 0.0f;  ///< resolved (never 0 when kLogistic)
};

/// Checks the inputs (InputError with key "depth", "color", "pose_uncertainty" or a camera
/// field) and computes the per-pixel depth and weight images; with pose_aware_weights and a
/// non-zero `pose` the weights are MeasurementWeight(..., pose) (ALGORITHMS.md §13).
PreparedFrame PrepareFrame(const IntegratorOptions& options, const cv::Mat& depth_m,
                           const Camera& camera, const Pose& T_w_c, const cv::Mat& color,
                           const TsdfGrid& grid, const PoseUncertainty& pose = {});

/// The leaves of one block in the three trees (color null without a colour grid).
struct BlockRefs {
  TsdfLeaf* tsdf = nullptr;
  WeightLeaf* weight = nullptr;
  ColorLeaf* color = nullptr;
};

/// Allocates (touches) every block crossed by the truncation band of a valid ray and returns the
/// frame's blocks, sorted by origin, without duplicates.
std::vector<BlockRefs> AllocateBlocks(const PreparedFrame& frame, TsdfGrid* grid);

/// The frame's band blocks that exist in `grid` already (no allocation), sorted by origin: the
/// blocks a de-integration of the frame touches (a frame that was integrated allocated them all).
std::vector<BlockRefs> FindBlocks(const PreparedFrame& frame, TsdfGrid* grid);

/// Sets the grid metadata "integrator" and "integrator_parameters".
void StampMetadata(const std::string& name, const IntegratorOptions& options, TsdfGrid* grid);

#if defined(__SSE2__)
/// Per lane: `mask` (all ones or all zeros) ? a : b.
inline __m128 Select(__m128 mask, __m128 a, __m128 b) {
  return _mm_or_ps(_mm_and_ps(mask, a), _mm_andnot_ps(mask, b));
}

/// True when a rule runs four voxels at a time: it declares `static constexpr bool kFourWide =
/// true` and has `Apply4` (see PlainUpdate).
template <typename T, typename = void>
struct FourWideRule : std::false_type {};
template <typename T>
struct FourWideRule<T, std::void_t<decltype(T::kFourWide)>> : std::bool_constant<T::kFourWide> {};
template <typename T>
inline constexpr bool kFourWide = FourWideRule<T>::value;
#endif

/// Runs `update(y, w, &D, &W) -> gain K` on every voxel of `blocks` that the frame observes
/// (ALGORITHMS.md §2: centre -> camera -> nearest pixel, d = Z - p_c.z, skip d < -mu). Colour,
/// when fused, follows the same gain on every updated voxel: c <- c + K (c_new - c), so it is
/// defined wherever W > 0 (give colour with every frame or with none).
///
/// UpdateBlocksIndexed is the same loop for a rule that needs to know where it is: `update` has
/// `BeginBlock(b)`, called once per block before its voxels, and
/// `operator()(b, n, y, w, &D, &W) -> gain` with b the index in `blocks` and n the voxel's index
/// in the leaf. Blocks are split between threads; one block is never shared.
template <typename Update>
void UpdateBlocksIndexed(const PreparedFrame& f, const std::vector<BlockRefs>& blocks,
                         const Update& update) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks.size(), 4), [&](const auto& range) {
    // Local copies: the stores into the voxel buffers could alias anything reached through a
    // reference, which would make the compiler reload every constant per voxel.
    const float mu = f.truncation_m;
    const float inv_mu = 1.0f / mu;
    const float half_k = 0.5f * f.logistic_k_per_m;
    const bool logistic = f.truncation == TruncationKind::kLogistic;
    const float fx = f.fx, fy = f.fy, cx = f.cx, cy = f.cy;
    const int width = f.width;
    const float u_max = static_cast<float>(f.width) - 0.5f;
    const float v_max = static_cast<float>(f.height) - 0.5f;
    const float* const depth = f.depth_m.data();
    const float* const weights = f.weight.empty() ? nullptr : f.weight.data();
    const float constant_weight = f.constant_weight;
    const cv::Mat* const color = f.color;
    const double tau = f.voxel_size_m;
    const Eigen::Matrix3d R_c_w = f.R_c_w;
    const Eigen::Vector3d t_c_w = f.t_c_w;
    const Eigen::Vector3f step_x = (R_c_w.col(0) * tau).cast<float>();
    const Eigen::Vector3f step_y = (R_c_w.col(1) * tau).cast<float>();
    const Eigen::Vector3f step_z = (R_c_w.col(2) * tau).cast<float>();
    const Update fuse = update;  // a copy of the (small) rule and its parameters
#if defined(__SSE2__)
    const __m128 v_lane = _mm_set_ps(3, 2, 1, 0), v_half = _mm_set1_ps(0.5f);
    const __m128 v_step_zx = _mm_set1_ps(step_z.x()), v_step_zy = _mm_set1_ps(step_z.y());
    const __m128 v_step_zz = _mm_set1_ps(step_z.z()), v_near = _mm_set1_ps(1e-6f);
    const __m128 v_fx = _mm_set1_ps(fx), v_fy = _mm_set1_ps(fy);
    const __m128 v_cx = _mm_set1_ps(cx), v_cy = _mm_set1_ps(cy);
    const __m128 v_low = _mm_set1_ps(-0.5f), v_u_max = _mm_set1_ps(u_max);
    const __m128 v_v_max = _mm_set1_ps(v_max);
    const __m128 v_minus_mu = _mm_set1_ps(-mu), v_inv_mu = _mm_set1_ps(inv_mu);
    const __m128 v_minus_one = _mm_set1_ps(-1.0f), v_plus_one = _mm_set1_ps(1.0f);
    const bool four_wide = !logistic && color == nullptr;
#endif
    for (std::size_t b = range.begin(); b != range.end(); ++b) {
      const BlockRefs& block = blocks[b];
      fuse.BeginBlock(b);
      const openvdb::Coord o = block.tsdf->origin();
      float* const D = block.tsdf->buffer().data();
      float* const W = block.weight->buffer().data();
      std::int32_t* const C = (block.color && color) ? block.color->buffer().data() : nullptr;
      // Centre of the block's first voxel in the camera frame; float offsets inside the block.
      const Eigen::Vector3d p0_w =
          (Eigen::Vector3d(o.x(), o.y(), o.z()) + Eigen::Vector3d::Constant(0.5)) * tau;
      const Eigen::Vector3f p0_c = (R_c_w * p0_w + t_c_w).cast<float>();
      for (int x = 0; x < kBlockDim; ++x) {
        for (int y = 0; y < kBlockDim; ++y) {
          const Eigen::Vector3f row =
              p0_c + static_cast<float>(x) * step_x + static_cast<float>(y) * step_y;
          const int row_offset = (x << (2 * kBlockLog2Dim)) | (y << kBlockLog2Dim);
          std::uint8_t updated = 0;  // bit z: voxel row_offset + z was updated
          // Voxel z of the row, in front of the camera at depth p_z, seen at pixel (ui, vi).
          auto visit = [&](int z, float p_z, int ui, int vi) {
            const int pixel = vi * width + ui;
            const float d = depth[pixel] - p_z;  // NaN depth fails the next test
            if (!(d >= -mu)) return;
            const float w = weights ? weights[pixel] : constant_weight;
            if (!(w > 0.0f)) return;
            const float measurement =
                logistic ? std::tanh(half_k * d) : std::clamp(d * inv_mu, -1.0f, 1.0f);
            const int n = row_offset | z;
            const float gain = fuse(b, n, measurement, w, &D[n], &W[n]);
            updated |= static_cast<std::uint8_t>(1u << z);
            if (C) {
              const std::uint8_t* bgr = color->ptr<std::uint8_t>(vi) + 3 * ui;
              const std::int32_t old = C[n];
              auto blend = [gain](int c_old, int c_new) {
                return std::clamp(
                    static_cast<int>(std::lround(c_old + gain * static_cast<float>(c_new - c_old))),
                    0, 255);
              };
              C[n] = PackColor(blend((old >> 16) & 0xFF, bgr[2]), blend((old >> 8) & 0xFF, bgr[1]),
                               blend(old & 0xFF, bgr[0]));
            }
          };
#if defined(__SSE2__)
          // The projection of four voxels at a time: the float operations of the scalar loop
          // below (no FMA in the x86-64 baseline, so the same results bit for bit).
          for (int half = 0; half < kBlockDim; half += 4) {
            const __m128 zf = _mm_add_ps(_mm_set1_ps(static_cast<float>(half)), v_lane);
            const __m128 px = _mm_add_ps(_mm_set1_ps(row.x()), _mm_mul_ps(zf, v_step_zx));
            const __m128 py = _mm_add_ps(_mm_set1_ps(row.y()), _mm_mul_ps(zf, v_step_zy));
            const __m128 pz = _mm_add_ps(_mm_set1_ps(row.z()), _mm_mul_ps(zf, v_step_zz));
            const __m128 inv_z = _mm_div_ps(_mm_set1_ps(1.0f), pz);
            const __m128 u = _mm_add_ps(_mm_mul_ps(_mm_mul_ps(v_fx, px), inv_z), v_cx);
            const __m128 v = _mm_add_ps(_mm_mul_ps(_mm_mul_ps(v_fy, py), inv_z), v_cy);
            const __m128 inside =
                _mm_and_ps(_mm_and_ps(_mm_cmpgt_ps(pz, v_near),
                                      _mm_and_ps(_mm_cmpge_ps(u, v_low), _mm_cmplt_ps(u, v_u_max))),
                           _mm_and_ps(_mm_cmpge_ps(v, v_low), _mm_cmplt_ps(v, v_v_max)));
            int mask = _mm_movemask_ps(inside);
            if (mask == 0) continue;
            alignas(16) float pz_lane[4];
            alignas(16) std::int32_t ui_lane[4], vi_lane[4];
            _mm_store_ps(pz_lane, pz);
            _mm_store_si128(reinterpret_cast<__m128i*>(ui_lane),
                            _mm_cvttps_epi32(_mm_add_ps(u, v_half)));
            _mm_store_si128(reinterpret_cast<__m128i*>(vi_lane),
                            _mm_cvttps_epi32(_mm_add_ps(v, v_half)));
            if constexpr (kFourWide<Update>) {
              if (four_wide) {  // the rule on four voxels at once (linear truncation, no colour)
                alignas(16) float depth_lane[4], w_lane[4];
                for (int lane = 0; lane < 4; ++lane) {
                  const bool in = (mask >> lane) & 1;
                  const int pixel = in ? vi_lane[lane] * width + ui_lane[lane] : 0;
                  depth_lane[lane] = in ? depth[pixel] : std::numeric_limits<float>::quiet_NaN();
                  w_lane[lane] = weights ? (in ? weights[pixel] : 0.0f) : constant_weight;
                }
                const __m128 w = _mm_load_ps(w_lane);
                const __m128 d = _mm_sub_ps(_mm_load_ps(depth_lane), pz);
                const __m128 ok =
                    _mm_and_ps(_mm_cmpge_ps(d, v_minus_mu), _mm_cmpgt_ps(w, _mm_setzero_ps()));
                const __m128 y =
                    _mm_min_ps(_mm_max_ps(_mm_mul_ps(d, v_inv_mu), v_minus_one), v_plus_one);
                const int n = row_offset | half;
                fuse.Apply4(y, w, ok, &D[n], &W[n]);
                updated |= static_cast<std::uint8_t>(_mm_movemask_ps(ok) << half);
                continue;
              }
            }
            for (; mask != 0; mask &= mask - 1) {
              const int lane = __builtin_ctz(static_cast<unsigned>(mask));
              visit(half + lane, pz_lane[lane], ui_lane[lane], vi_lane[lane]);
            }
          }
#else
          for (int z = 0; z < kBlockDim; ++z) {
            const Eigen::Vector3f p = row + static_cast<float>(z) * step_z;
            if (!(p.z() > 1e-6f)) continue;
            const float inv_z = 1.0f / p.z();
            const float u = fx * p.x() * inv_z + cx;
            const float v = fy * p.y() * inv_z + cy;
            if (!(u >= -0.5f && u < u_max && v >= -0.5f && v < v_max)) continue;
            visit(z, p.z(), static_cast<int>(u + 0.5f), static_cast<int>(v + 0.5f));
          }
#endif
          if (updated) {
            // One z-row of 8 voxels is one byte of the 512-bit value masks (little endian).
            const auto byte = static_cast<openvdb::Index>(row_offset >> kBlockLog2Dim);
            block.tsdf->getValueMask().template getWord<std::uint8_t>(byte) |= updated;
            block.weight->getValueMask().template getWord<std::uint8_t>(byte) |= updated;
            if (block.color)
              block.color->getValueMask().template getWord<std::uint8_t>(byte) |= updated;
          }
        }
      }
    }
  });
}

/// A plain rule `update(y, w, &D, &W) -> gain` for UpdateBlocksIndexed. A rule with kFourWide
/// and `Apply4(y, w, ok, D, W)` (SSE2: four consecutive voxels of a z-row, updated where `ok`,
/// with the float operations of its scalar form) runs four voxels at a time when the frame has
/// linear truncation and no colour.
template <typename Update>
struct PlainUpdate {
  Update update;
#if defined(__SSE2__)
  static constexpr bool kFourWide = FourWideRule<Update>::value;
  void Apply4(__m128 y, __m128 w, __m128 ok, float* D, float* W) const {
    if constexpr (kFourWide) update.Apply4(y, w, ok, D, W);
  }
#endif
  void BeginBlock(std::size_t /*b*/) const {}
  float operator()(std::size_t /*b*/, int /*n*/, float y, float w, float* D, float* W) const {
    return update(y, w, D, W);
  }
};

template <typename Update>
void UpdateBlocks(const PreparedFrame& f, const std::vector<BlockRefs>& blocks,
                  const Update& update) {
  UpdateBlocksIndexed(f, blocks, PlainUpdate<Update>{update});
}

}  // namespace dg::mapping::internal
