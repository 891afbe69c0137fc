#pragma once
// The path-wise support filter for depth maps (ALGORITHMS.md §7, seed 001 §2.1, Eq. 1-3): an
// image-space alternative to SORF (§6).
//
// For every valid pixel x, walk 16 image paths (the 8 neighbours (±1,0), (0,±1), (±1,±1) and the
// 8 knight steps (±2,±1), (±1,±2), as in SGM); along path i count the consecutive consistent
// pairs (x_n, x_n+1), x_n = x + n·d_i, from n = 0 until the first inconsistent pair or the image
// border: s_i(x) = Σ_n T(x_n, x_n+1) (Eq. 2). The support is S(x) = Σ_i s_i(x) (Eq. 1); pixels with
// S < min_support_pairs are discarded (the paper uses 41 for all its experiments).
//
// T (Eq. 3): the paper counts a pair when both depths are valid. **[choice]** a pair also needs
// consistent depths, scale-aware by being relative to depth:
//     |z_a - z_b| <= max_relative_step · (z_a + z_b) / 2        (the same for every path step).
// Relative to depth because depth noise grows at least linearly with z (§1); at fx = 525 px the
// default 2 % is ~10 pixel footprints z/fx (§8), a surface at up to ~84° of incidence noise-free,
// and above 3 σ of Kinect noise (quantisation steps of z²/351 m: 4.6 cm at 4 m). Sparse outliers
// and blobs at another depth fail it. Scaling the bound with the step length (√5 for the knight
// steps, as slanted surfaces would want) let outliers 35 cm off a wall at 4 m pass the knight
// paths: recall 0.91 instead of 0.98 on the synthetic room (docs/mapping.md).
// Cost: each path's run length obeys s_i(x) = T(x, x+d_i)·(1 + s_i(x + d_i)), so one pass per
// direction over the image in an order that visits x + d_i before x gives all of them:
// O(16·pixels) in two sweeps (bottom-up, top-down), one thread, no allocation after the first
// frame of a size.

#include <cstdint>
#include <opencv2/core/mat.hpp>
#include <vector>

namespace dg::mapping {

struct SupportFilterOptions {
  /// t_s: least support (consistent pairs summed over the 16 paths) that keeps a pixel (paper: 41).
  int min_support_pairs = 41;
  /// A pair is consistent when |z_a - z_b| <= this · mean depth of the pair (unitless share).
  double max_relative_step = 0.02;
  void Check() const;  ///< throws InputError naming the key
};

/// One writer: the filter keeps scratch buffers, so one instance per thread.
class SupportFilter {
 public:
  explicit SupportFilter(const SupportFilterOptions& options);

  /// Support S of every pixel of `depth_m` (CV_32FC1 metres; NaN, 0 or negative = invalid) into
  /// `support` (CV_32SC1; 0 at invalid pixels).
  void ComputeSupport(const cv::Mat& depth_m, cv::Mat* support);
  /// Sets pixels with S < min_support_pairs to NaN; returns the number removed.
  std::size_t Filter(cv::Mat* depth_m);

  const SupportFilterOptions& options() const { return options_; }

 private:
  SupportFilterOptions options_;
  cv::Mat clean_;                   // CV_32FC1 copy with NaN at every invalid pixel
  std::vector<std::uint16_t> run_;  // run lengths: a ring of 3 rows per direction
  cv::Mat support_;
};

}  // namespace dg::mapping
