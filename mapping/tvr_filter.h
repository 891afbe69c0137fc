#pragma once
// TVR: the thesis's regulariser as a standalone depth-image denoiser (thesis §6.2, "Total
// Variation Regularization", used there in front of InfiniTAM and FastFusion), usable before any
// integrator.
//
// What it minimises **[choice]**: RFusion (ALGORITHMS.md §5) penalises second differences, which
// vanish on planes; ALGORITHMS.md §5 notes that a quadratic penalty rounds edges and that a
// TV-like penalty on second differences is the edge-preserving version. Its standard form is
// second-order total generalised variation (TGV², Bredies, Kunisch & Pock 2010), over the inverse
// depth ρ = 1/z of the image:
//     min_{u, w}  Σ_x ½ (u_x - f_x)² + α1 Σ_x |(∇u - w)_x| + α0 Σ_x |ε(w)_x|,   f = ρ / σ_ρ,
// with w a vector field, ε(w) its symmetrised gradient, |·| Euclidean / Frobenius norms.
//  - Inverse depth because (a) a plane is affine in ρ over the image, so TGV² leaves clean planes
//    exactly unchanged (TV would flatten slanted planes near their borders), and (b) the noise of
//    stereo (σ_z = z² σ_d / (f B)) and of structured light (σ_z ∝ z², §1) is about uniform in ρ,
//    so one data weight serves the whole image.
//  - f is ρ in units of the noise σ_ρ, so α1, α0 are unitless and one setting serves any sensor
//    and range. σ_ρ is given, or estimated per image from the mean absolute second difference of ρ
//    (σ = sqrt(π/2) · mean|Δ²ρ| / √6, Gaussian noise), so precise data is barely smoothed (the
//    λ-vanishes-for-precise-data requirement of §5).
//  - Discontinuities: the finite differences of ∇ and ε are dropped (the two pixels decoupled)
//    between neighbours whose inverse depths differ by more than
//    max(jump_noise_sigmas · σ_ρ, jump_relative · (ρ_a + ρ_b) / 2): nothing is smoothed across a
//    jump. Invalid pixels (NaN, ≤ 0) take no part and stay invalid (no inpainting).
// Solver: Chambolle–Pock primal-dual (first-order, θ = 1, τ = σ = 1/√12 ≥ 1/‖K‖), a fixed number
// of iterations from u = f, w = ∇f: deterministic, one thread, no allocation after the first frame
// of a size.

#include <cstddef>
#include <opencv2/core/mat.hpp>
#include <vector>

namespace dg::mapping {

struct TvrOptions {
  double tv_weight = 1.0;   ///< α1, first-order (edge) weight, in units of the noise σ_ρ
  double tgv_weight = 2.0;  ///< α0, second-order weight, in units of σ_ρ; large = plain TV
  int iterations = 50;      ///< primal-dual iterations (50 vs 200: docs/mapping.md)
  /// σ_ρ of the inverse depth noise, 1/m; 0 = estimate it from each image.
  double inverse_depth_sigma_per_m = 0.0;
  double jump_noise_sigmas = 8.0;  ///< a neighbour step of more than this many σ_ρ ...
  double jump_relative = 0.05;     ///< ... and more than this share of ρ is a discontinuity
  void Check() const;              ///< throws InputError naming the key
};

struct TvrResult {
  double sigma_per_m = 0.0;   ///< σ_ρ used (given or estimated), 1/m
  std::size_t pixels = 0;     ///< valid pixels denoised
  std::size_t cut_edges = 0;  ///< neighbour pairs of valid pixels not coupled (discontinuities)
};

/// One writer: keeps scratch buffers, so one instance per thread.
class TvrDenoiser {
 public:
  explicit TvrDenoiser(const TvrOptions& options);

  /// Denoises `depth_m` (CV_32FC1 metres; NaN, 0 or negative = invalid) in place.
  TvrResult Denoise(cv::Mat* depth_m);

  const TvrOptions& options() const { return options_; }

 private:
  TvrOptions options_;
  std::vector<float> f_, u_, ubar_, wx_, wy_, wxbar_, wybar_, px_, py_, qxx_, qyy_, qxy_;
  std::vector<float> mx_, my_;  // 1 where the pair (x, x+e) is coupled, else 0
};

}  // namespace dg::mapping
