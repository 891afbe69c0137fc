#pragma once
// Projective TSDF integration of depth images (ALGORITHMS.md §1-§4; docs/mapping.md).
//
// Every integrator runs the same projective scheme (§2): allocate the 8^3 voxel blocks that the
// truncation band [z - mu, z + mu] of each valid depth ray passes through, then update every voxel
// of those blocks in parallel (TBB, one task per block range): voxel centre -> camera -> nearest
// pixel, d = Z(u, v) - p_c.z, skip d < -mu, measurement y = D^(d), weight w (§3), and fuse (y, w)
// into (D, W) by the integrator's rule. Live fusion and re-fusion run the same code on
// different grids.

#include <Eigen/Core>
#include <cstddef>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>

#include "core/camera.h"
#include "core/pose.h"
#include "mapping/tsdf_grid.h"

namespace dg::mapping {

/// Truncation of the signed distance d (ALGORITHMS.md §2).
enum class TruncationKind {
  kLinear,    ///< D^ = clamp(d / mu, -1, 1)
  kLogistic,  ///< D^ = tanh(k d / 2) = 1 - 2 / (1 + e^{k d}) (thesis Eq. 4.5)
};

/// Per-measurement weight w (ALGORITHMS.md §1, §3).
enum class WeightMode {
  kConstant,         ///< w = constant_weight
  kStructuredLight,  ///< w = (sigma_ref / sigma(z))^2, sigma = 0.0012 + 0.0019 (z - 0.4)^2
  kStereo,           ///< w = (sigma_ref / sigma(z))^2, sigma = z^2 sigma_d / (fx B)
};

struct IntegratorOptions {
  TruncationKind truncation = TruncationKind::kLinear;  ///< §2
  /// kLogistic: k of tanh(k d / 2), 1/metres; 0 = 4 / truncation_m of the grid (D^(mu) = 0.964).
  double logistic_k_per_m = 0.0;

  WeightMode weight_mode = WeightMode::kConstant;  ///< §3
  double constant_weight = 1.0;                    ///< kConstant: w per measurement (> 0)
  /// Noise models: the sigma that gets weight 1, metres (> 0). Scaling 1 / sigma^2 by sigma_ref^2
  /// leaves the weighted average unchanged and keeps W, max_weight and mesh min_weight in units
  /// of "measurements with sigma_ref noise".
  double noise_reference_sigma_m = 0.01;
  double stereo_disparity_sigma_px = 0.3;  ///< kStereo: disparity noise sigma_d, pixels (> 0)
  double stereo_baseline_m = 0.0;          ///< kStereo: baseline B, metres (> 0 when kStereo)
  /// Multiply w by cos(theta), theta between the viewing ray and the surface normal estimated
  /// from the depth image (central differences; 1 where no normal can be estimated).
  bool weight_by_view_angle = false;

  /// Pose-error-aware weights (ALGORITHMS.md §13, docs/mapping.md "Pose-error-aware fusion"):
  /// w <- w sigma_z(z)^2 / (sigma_z(z)^2 + sigma_t^2 + (z sigma_theta)^2), the pose uncertainty
  /// (sigma_t metres, sigma_theta radians) given per Integrate call (PoseUncertainty), sigma_z(z)
  /// the depth noise the plain weight stands for (DepthSigma). Off (or a zero PoseUncertainty):
  /// the plain weights, bit for bit.
  bool pose_aware_weights = false;

  double max_weight = 1e4;    ///< W_max: W <- min(W + w, W_max) (> 0)
  double min_depth_m = 0.1;   ///< depths below are invalid, metres (>= 0)
  double max_depth_m = 10.0;  ///< depths above are invalid, metres (> min_depth_m)

  // --- rls (ALGORITHMS.md §4) ---
  double rls_forgetting = 1.0;    ///< alpha in (0, 1]: P <- (1 - K) P / alpha; 1 = no forgetting
  double rls_min_gain = 0.0;      ///< K_min in [0, 1): K <- max(K, K_min)
  double rls_reset_weight = 1.0;  ///< RlsIntegrator::ResetGain caps W = 1/P at this (>= 0)

  // --- rfusion (ALGORITHMS.md §5; docs/mapping.md "RFusion") ---
  /// lambda0 (>= 0): weight of the squared second differences of a voxel without prior, in the
  /// units of the measurement weight w (a term of lambda 1 counts like one measurement of
  /// weight 1); 0 = no regularisation (then rfusion equals weighted).
  double rfusion_lambda0 = 1.0;
  /// lambda follows the frame's depth noise: lambda0 is scaled by min(max_lambda_scale,
  /// (sigma / (knee * voxel))^2), sigma the frame's noise estimated from its depth image
  /// (mapping/depth_noise.h), so clean depth is fused as by `weighted` and noise of `knee`
  /// voxels gets lambda0. Voxels (>= 0); 0 = no scaling (lambda0 on every frame).
  double rfusion_noise_knee_voxels = 0.25;
  /// Upper bound of that scale (>= 1): noise of knee * sqrt(max) voxels or more gets
  /// max * lambda0.
  double rfusion_max_lambda_scale = 1.0;
  /// w_ref (> 0), units of W: lambda_v = lambda0 w_ref / (w_ref + W_v) fades as the voxel's
  /// accumulated weight W_v grows (half of lambda0 at W_v = w_ref).
  double rfusion_reference_weight = 2.0;
  /// Gauss-Seidel sweeps over the frame's band voxels per frame (>= 1), warm started from the
  /// weighted result.
  int rfusion_iterations = 4;
  /// Gauss-Seidel passes over one block's band per visit of a sweep (>= 1): the block's values
  /// and its neighbours' halo are read once per visit and the passes run in cache (temporal
  /// blocking; docs/mapping.md "RFusion"). A voxel gets rfusion_iterations * rfusion_block_sweeps
  /// updates per frame; 1 = one pass per sweep.
  int rfusion_block_sweeps = 1;
  /// Over-relaxation omega of the sweeps, in (0, 2): 1 = Gauss-Seidel; above 1 (SOR) converges
  /// in fewer sweeps on these systems (docs/mapping.md "RFusion").
  double rfusion_relaxation = 1.3;
  /// Band restriction: a voxel is clamped when |D| >= 1 - eps (measurement or prior, or grid
  /// value outside the frame); difference terms touching a clamped voxel are dropped; in [0, 1).
  double rfusion_clamp_epsilon = 1e-3;

  /// Throws InputError naming the offending key (the field name).
  void Check() const;
};

/// The pose uncertainty of the frame being fused (ALGORITHMS.md §13), for pose_aware_weights.
/// First version: isotropic, sigma_t^2 and sigma_theta^2 are mean per-axis variances, so that
/// sigma_t^2 + (z sigma_theta)^2 is the variance of a point's displacement at depth z along a
/// direction across the ray (cross-covariances ignored; see FromCovariance).
struct PoseUncertainty {
  double translation_sigma_m = 0.0;  ///< sigma_t, metres (finite, >= 0)
  double rotation_sigma_rad = 0.0;   ///< sigma_theta, radians (finite, >= 0)

  /// From the 6x6 covariance of xi = (rotation rad, translation m) in the camera frame,
  /// T_w_c_true = T_w_c Exp(xi) (tracking::TrackingResult::covariance, Ceres BA covariance):
  /// sigma_theta^2 = trace(C_rr) / 3, sigma_t^2 = trace(C_tt) / 3 (traces, not the projection on
  /// the ray: a rotation moves a point at depth z by z |omega| across the ray, never along it,
  /// yet that moves every slanted surface). Throws InputError (key "pose_covariance") when an
  /// entry is not finite or a trace is negative.
  static PoseUncertainty FromCovariance(const Eigen::Matrix<double, 6, 6>& covariance);
  bool IsZero() const { return translation_sigma_m == 0.0 && rotation_sigma_rad == 0.0; }
  /// sigma_t^2 + (z sigma_theta)^2, square metres.
  double VarianceAt(double z_m) const {
    return translation_sigma_m * translation_sigma_m +
           z_m * z_m * rotation_sigma_rad * rotation_sigma_rad;
  }
  /// Throws InputError (key "pose_uncertainty") unless both sigmas are finite and >= 0.
  void Check() const;
};

const char* ToString(TruncationKind kind);  ///< "linear", "logistic"
const char* ToString(WeightMode mode);      ///< "constant", "structured_light", "stereo"
/// Inverse of ToString; throws InputError(key) listing the accepted names.
TruncationKind ParseTruncationKind(const std::string& name, const std::string& key = "truncation");
WeightMode ParseWeightMode(const std::string& name, const std::string& key = "weight_mode");

/// Every field as "key=value" separated by spaces (stored as grid metadata).
std::string DescribeOptions(const IntegratorOptions& options);

/// The truncated measurement D^ for signed distance d_m (ALGORITHMS.md §2).
double TruncatedDistance(const IntegratorOptions& options, double d_m, double truncation_m);
/// The depth noise sigma_z(z) a plain weight stands for, metres: the sensor model of the noise
/// modes (§1), and for kConstant sigma_ref / sqrt(constant_weight), so that every plain weight
/// is w = (sigma_ref / sigma_z)^2 (times cos theta with weight_by_view_angle).
double DepthSigma(const IntegratorOptions& options, double z_m, double fx_px);
/// The measurement weight w for depth z_m (ALGORITHMS.md §1, §3); fx_px is the camera's focal
/// length (kStereo), cos_theta the view-angle cosine (used when weight_by_view_angle). With
/// pose_aware_weights and a non-zero `pose` it is multiplied by sigma_z^2 / (sigma_z^2 +
/// pose.VarianceAt(z)) (§13), i.e. w = (sigma_ref / sigma_v)^2 with sigma_v^2 = sigma_z^2 +
/// sigma_t^2 + (z sigma_theta)^2; otherwise it is the plain weight exactly.
double MeasurementWeight(const IntegratorOptions& options, double z_m, double fx_px,
                         double cos_theta = 1.0, const PoseUncertainty& pose = {});

/// What one Integrator::Deintegrate call did (docs/mapping.md "De-integration").
struct DeintegrationStats {
  std::size_t voxels_updated = 0;  ///< voxels the frame's data was removed from
  std::size_t voxels_removed = 0;  ///< of those, W back to ~0: deactivated (no longer observed)
  /// Of the updated voxels, those whose W was at max_weight: the weight the frame added was
  /// (partly) clamped away, so the removal is not the exact inverse there.
  std::size_t voxels_saturated = 0;
  std::size_t blocks_removed = 0;  ///< blocks left without an observed voxel, freed
};

class Integrator {
 public:
  explicit Integrator(const IntegratorOptions& options);
  virtual ~Integrator() = default;
  Integrator(const Integrator&) = delete;
  Integrator& operator=(const Integrator&) = delete;

  /// The factory name ("weighted", "rls", "rfusion").
  virtual std::string Name() const = 0;
  const IntegratorOptions& options() const { return options_; }

  /// Fuses one depth image into `grid` (ALGORITHMS.md §2 and the integrator's rule).
  /// depth_m: CV_32FC1, camera.width x camera.height, metres along the optical axis, NaN / 0 /
  /// outside [min_depth_m, max_depth_m] = invalid. color: empty or CV_8UC3 BGR of the same size
  /// (used when the grid has colour). T_w_c maps camera to world. Sets the grid metadata
  /// "integrator" and "integrator_parameters". pose_uncertainty: of T_w_c, used with
  /// pose_aware_weights (§13); the default (zero) fuses with the plain weights. Throws InputError
  /// (key "depth", "color", "pose_uncertainty" or a camera field) for malformed input. The
  /// integrator keeps no per-call state: one instance may serve several grids, one call at a
  /// time per grid (the grid's single writer).
  virtual void Integrate(const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c,
                         TsdfGrid* grid, const cv::Mat& color = {},
                         const PoseUncertainty& pose_uncertainty = {}) = 0;

  /// True when Deintegrate is implemented (only "weighted").
  virtual bool SupportsDeintegration() const { return false; }
  /// Removes a frame that Integrate fused into `grid` with the same arguments (depth, colour,
  /// camera, T_w_c, pose_uncertainty): the inverse of the fusion rule on every voxel the frame
  /// observed (docs/mapping.md "De-integration"); voxels whose weight returns to ~0 are
  /// deactivated and blocks left without an observed voxel are freed. Exact up to float rounding
  /// when no voxel reached max_weight and the depth is bit-identical to the integrated one.
  /// Throws InputError (key "integrator") for an integrator without an inverse (the default),
  /// and like Integrate for malformed input.
  virtual DeintegrationStats Deintegrate(const cv::Mat& depth_m, const Camera& camera,
                                         const Pose& T_w_c, TsdfGrid* grid,
                                         const cv::Mat& color = {},
                                         const PoseUncertainty& pose_uncertainty = {});

 protected:
  IntegratorOptions options_;
};

/// "weighted" (Curless-Levoy, §3), "rls" (§4) or "rfusion" (§5). Calls options.Check(). Throws
/// InputError with key 'integrator' for any other name.
std::unique_ptr<Integrator> MakeIntegrator(const std::string& name,
                                           const IntegratorOptions& options);

}  // namespace dg::mapping
