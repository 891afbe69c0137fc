#include "mapping/integrator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/error.h"
#include "mapping/rfusion_integrator.h"
#include "mapping/rls_integrator.h"
#include "mapping/weighted_integrator.h"

namespace dg::mapping {

namespace {

void Fail(const char* key, const std::string& expected, double got) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.9g", got);
  throw InputError(ErrorContext{"", 0, key}, "must be " + expected + ", got " + buf);
}

std::string Num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.9g", v);
  return buf;
}

}  // namespace

void IntegratorOptions::Check() const {
  auto positive = [](const char* key, double v, const char* unit) {
    if (!std::isfinite(v) || v <= 0.0) Fail(key, std::string("finite and > 0 ") + unit, v);
  };
  if (truncation != TruncationKind::kLinear && truncation != TruncationKind::kLogistic) {
    Fail("truncation", "linear or logistic", static_cast<double>(truncation));
  }
  if (!std::isfinite(logistic_k_per_m) || logistic_k_per_m < 0.0) {
    Fail("logistic_k_per_m", ">= 0 (1/m; 0 = 4 / truncation_m)", logistic_k_per_m);
  }
  positive("constant_weight", constant_weight, "");
  positive("noise_reference_sigma_m", noise_reference_sigma_m, "(metres)");
  positive("stereo_disparity_sigma_px", stereo_disparity_sigma_px, "(pixels)");
  if (weight_mode == WeightMode::kStereo) {
    positive("stereo_baseline_m", stereo_baseline_m, "(metres) for weight_mode stereo");
  } else if (weight_mode != WeightMode::kConstant && weight_mode != WeightMode::kStructuredLight) {
    Fail("weight_mode", "constant, structured_light or stereo", static_cast<double>(weight_mode));
  }
  positive("max_weight", max_weight, "");
  if (!std::isfinite(min_depth_m) || min_depth_m < 0.0) {
    Fail("min_depth_m", "finite and >= 0 (metres)", min_depth_m);
  }
  if (!std::isfinite(max_depth_m) || max_depth_m <= min_depth_m) {
    Fail("max_depth_m", "finite and > min_depth_m (" + Num(min_depth_m) + " m)", max_depth_m);
  }
  if (!std::isfinite(rls_forgetting) || rls_forgetting <= 0.0 || rls_forgetting > 1.0) {
    Fail("rls_forgetting", "in (0, 1]", rls_forgetting);
  }
  if (!std::isfinite(rls_min_gain) || rls_min_gain < 0.0 || rls_min_gain >= 1.0) {
    Fail("rls_min_gain", "in [0, 1)", rls_min_gain);
  }
  if (!std::isfinite(rls_reset_weight) || rls_reset_weight < 0.0) {
    Fail("rls_reset_weight", "finite and >= 0", rls_reset_weight);
  }
  if (!std::isfinite(rfusion_lambda0) || rfusion_lambda0 < 0.0) {
    Fail("rfusion_lambda0", "finite and >= 0", rfusion_lambda0);
  }
  if (!std::isfinite(rfusion_noise_knee_voxels) || rfusion_noise_knee_voxels < 0.0) {
    Fail("rfusion_noise_knee_voxels", "finite and >= 0", rfusion_noise_knee_voxels);
  }
  if (!std::isfinite(rfusion_max_lambda_scale) || rfusion_max_lambda_scale < 1.0) {
    Fail("rfusion_max_lambda_scale", "finite and >= 1", rfusion_max_lambda_scale);
  }
  positive("rfusion_reference_weight", rfusion_reference_weight, "(units of W)");
  if (rfusion_iterations < 1) {
    Fail("rfusion_iterations", ">= 1", static_cast<double>(rfusion_iterations));
  }
  if (rfusion_block_sweeps < 1) {
    Fail("rfusion_block_sweeps", ">= 1", static_cast<double>(rfusion_block_sweeps));
  }
  if (!std::isfinite(rfusion_relaxation) || rfusion_relaxation <= 0.0 ||
      rfusion_relaxation >= 2.0) {
    Fail("rfusion_relaxation", "in (0, 2)", rfusion_relaxation);
  }
  if (!std::isfinite(rfusion_clamp_epsilon) || rfusion_clamp_epsilon < 0.0 ||
      rfusion_clamp_epsilon >= 1.0) {
    Fail("rfusion_clamp_epsilon", "in [0, 1)", rfusion_clamp_epsilon);
  }
}

PoseUncertainty PoseUncertainty::FromCovariance(const Eigen::Matrix<double, 6, 6>& covariance) {
  if (!covariance.allFinite()) {
    throw InputError(ErrorContext{"", 0, "pose_covariance"}, "has a non-finite entry");
  }
  // ALGORITHMS.md §13, first version: mean per-axis variances of xi = (rotation, translation).
  const double rotation_variance = covariance.topLeftCorner<3, 3>().trace() / 3.0;
  const double translation_variance = covariance.bottomRightCorner<3, 3>().trace() / 3.0;
  if (rotation_variance < 0.0 || translation_variance < 0.0) {
    throw InputError(ErrorContext{"", 0, "pose_covariance"},
                     "must be positive semi-definite, got a negative trace (rotation " +
                         Num(3.0 * rotation_variance) + " rad^2, translation " +
                         Num(3.0 * translation_variance) + " m^2)");
  }
  PoseUncertainty p;
  p.rotation_sigma_rad = std::sqrt(rotation_variance);
  p.translation_sigma_m = std::sqrt(translation_variance);
  return p;
}

void PoseUncertainty::Check() const {
  if (!std::isfinite(translation_sigma_m) || translation_sigma_m < 0.0 ||
      !std::isfinite(rotation_sigma_rad) || rotation_sigma_rad < 0.0) {
    throw InputError(ErrorContext{"", 0, "pose_uncertainty"},
                     "translation_sigma_m and rotation_sigma_rad must be finite and >= 0, got " +
                         Num(translation_sigma_m) + " m, " + Num(rotation_sigma_rad) + " rad");
  }
}

const char* ToString(TruncationKind kind) {
  return kind == TruncationKind::kLogistic ? "logistic" : "linear";
}

const char* ToString(WeightMode mode) {
  switch (mode) {
    case WeightMode::kStructuredLight:
      return "structured_light";
    case WeightMode::kStereo:
      return "stereo";
    case WeightMode::kConstant:
      break;
  }
  return "constant";
}

TruncationKind ParseTruncationKind(const std::string& name, const std::string& key) {
  if (name == "linear") return TruncationKind::kLinear;
  if (name == "logistic") return TruncationKind::kLogistic;
  throw InputError(ErrorContext{"", 0, key},
                   "unknown truncation '" + name + "', expected linear or logistic");
}

WeightMode ParseWeightMode(const std::string& name, const std::string& key) {
  if (name == "constant") return WeightMode::kConstant;
  if (name == "structured_light") return WeightMode::kStructuredLight;
  if (name == "stereo") return WeightMode::kStereo;
  throw InputError(
      ErrorContext{"", 0, key},
      "unknown weight mode '" + name + "', expected constant, structured_light or stereo");
}

std::string DescribeOptions(const IntegratorOptions& o) {
  std::string s;
  auto add = [&s](const char* key, const std::string& value) {
    if (!s.empty()) s += ' ';
    s += key;
    s += '=';
    s += value;
  };
  add("truncation", ToString(o.truncation));
  add("logistic_k_per_m", Num(o.logistic_k_per_m));
  add("weight_mode", ToString(o.weight_mode));
  add("constant_weight", Num(o.constant_weight));
  add("noise_reference_sigma_m", Num(o.noise_reference_sigma_m));
  add("stereo_disparity_sigma_px", Num(o.stereo_disparity_sigma_px));
  add("stereo_baseline_m", Num(o.stereo_baseline_m));
  add("weight_by_view_angle", o.weight_by_view_angle ? "true" : "false");
  add("pose_aware_weights", o.pose_aware_weights ? "true" : "false");
  add("max_weight", Num(o.max_weight));
  add("min_depth_m", Num(o.min_depth_m));
  add("max_depth_m", Num(o.max_depth_m));
  add("rls_forgetting", Num(o.rls_forgetting));
  add("rls_min_gain", Num(o.rls_min_gain));
  add("rls_reset_weight", Num(o.rls_reset_weight));
  add("rfusion_lambda0", Num(o.rfusion_lambda0));
  add("rfusion_noise_knee_voxels", Num(o.rfusion_noise_knee_voxels));
  add("rfusion_max_lambda_scale", Num(o.rfusion_max_lambda_scale));
  add("rfusion_reference_weight", Num(o.rfusion_reference_weight));
  add("rfusion_iterations", std::to_string(o.rfusion_iterations));
  add("rfusion_block_sweeps", std::to_string(o.rfusion_block_sweeps));
  add("rfusion_relaxation", Num(o.rfusion_relaxation));
  add("rfusion_clamp_epsilon", Num(o.rfusion_clamp_epsilon));
  return s;
}

double TruncatedDistance(const IntegratorOptions& options, double d_m, double truncation_m) {
  if (options.truncation == TruncationKind::kLogistic) {
    const double k = options.logistic_k_per_m > 0.0 ? options.logistic_k_per_m : 4.0 / truncation_m;
    return std::tanh(0.5 * k * d_m);  // = 1 - 2 / (1 + e^{k d}), thesis Eq. 4.5
  }
  return std::clamp(d_m / truncation_m, -1.0, 1.0);
}

double DepthSigma(const IntegratorOptions& options, double z_m, double fx_px) {
  switch (options.weight_mode) {
    case WeightMode::kStructuredLight:
      return 0.0012 + 0.0019 * (z_m - 0.4) * (z_m - 0.4);  // Nguyen et al. 2012, §1
    case WeightMode::kStereo:
      return z_m * z_m * options.stereo_disparity_sigma_px / (fx_px * options.stereo_baseline_m);
    case WeightMode::kConstant:
      break;
  }
  // w = constant_weight = (sigma_ref / sigma_z)^2.
  return options.noise_reference_sigma_m / std::sqrt(options.constant_weight);
}

double MeasurementWeight(const IntegratorOptions& options, double z_m, double fx_px,
                         double cos_theta, const PoseUncertainty& pose) {
  double w = options.constant_weight;
  if (options.weight_mode != WeightMode::kConstant) {
    const double ratio = options.noise_reference_sigma_m / DepthSigma(options, z_m, fx_px);
    w = ratio * ratio;
  }
  if (options.weight_by_view_angle) w *= std::max(cos_theta, 0.0);
  if (options.pose_aware_weights && !pose.IsZero()) {
    // ALGORITHMS.md §13: sigma_v^2 = sigma_z(z)^2 + sigma_t^2 + (z sigma_theta)^2, and
    // w = (sigma_ref / sigma_v)^2 = plain w * sigma_z^2 / sigma_v^2.
    const double sigma_z = DepthSigma(options, z_m, fx_px);
    const double variance_z = sigma_z * sigma_z;
    w *= variance_z / (variance_z + pose.VarianceAt(z_m));
  }
  return w;
}

Integrator::Integrator(const IntegratorOptions& options) : options_(options) { options_.Check(); }

DeintegrationStats Integrator::Deintegrate(const cv::Mat& /*depth_m*/, const Camera& /*camera*/,
                                           const Pose& /*T_w_c*/, TsdfGrid* /*grid*/,
                                           const cv::Mat& /*color*/,
                                           const PoseUncertainty& /*pose_uncertainty*/) {
  throw InputError(ErrorContext{"", 0, "integrator"},
                   "de-integration is not supported for integrator '" + Name() +
                       "' (only 'weighted' has an exact inverse; docs/mapping.md "
                       "\"De-integration\")");
}

std::unique_ptr<Integrator> MakeIntegrator(const std::string& name,
                                           const IntegratorOptions& options) {
  if (name == "weighted") return std::make_unique<WeightedIntegrator>(options);
  if (name == "rls") return std::make_unique<RlsIntegrator>(options);
  if (name == "rfusion") return std::make_unique<RFusionIntegrator>(options);
  throw InputError(ErrorContext{"", 0, "integrator"},
                   "unknown integrator '" + name + "', expected one of: weighted, rls, rfusion");
}

}  // namespace dg::mapping
