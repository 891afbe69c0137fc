// The mapping half of a config, shared by fuse and run (app/mapping_setup.h).

#include "app/mapping_setup.h"

#include <algorithm>

#include "core/error.h"
#include "mapping/depth_noise.h"

namespace dg::pipeline {

using cli::Config;
using cli::ConfigKey;

std::vector<ConfigKey> MappingConfigSchema() {
  using T = cli::ConfigType;
  return {
      {"integrator", T::kString, "rfusion", "weighted | rls | rfusion (ALGORITHMS.md §3-§5)"},
      {"voxel_size_m", T::kDouble, "0.02", "voxel edge, metres"},
      {"truncation_m", T::kDouble, "0",
       "truncation distance mu, metres; 0 = max(4 voxels, 6 x the first frame's depth noise)"},
      {"truncation", T::kString, "linear", "linear | logistic (ALGORITHMS.md §2)"},
      {"logistic_k_per_m", T::kDouble, "0", "logistic k, 1/m; 0 = 4 / truncation_m"},
      {"weight_mode", T::kString, "constant", "constant | structured_light | stereo (§3)"},
      {"constant_weight", T::kDouble, "1", "weight per measurement in constant mode"},
      {"noise_reference_sigma_m", T::kDouble, "0.01", "noise sigma that gets weight 1, metres"},
      {"stereo_disparity_sigma_px", T::kDouble, "0.3", "stereo weight mode: disparity sigma, px"},
      {"stereo_baseline_m", T::kDouble, "0", "stereo weight mode: baseline, metres"},
      {"weight_by_view_angle", T::kBool, "false", "multiply weights by cos(view angle)"},
      {"pose_aware_weights", T::kBool, "false",
       "inflate each measurement's variance by its frame's pose uncertainty (ALGORITHMS.md §13; "
       "run with VO: the tracker's pose covariances)"},
      {"max_weight", T::kDouble, "10000", "W_max, the cap of the accumulated weight"},
      {"min_depth_m", T::kDouble, "0.1", "depths below are ignored, metres"},
      {"max_depth_m", T::kDouble, "10", "depths above are ignored, metres"},
      {"rls.forgetting", T::kDouble, "1", "RLS alpha in (0, 1]; 1 = no forgetting (§4)"},
      {"rls.min_gain", T::kDouble, "0", "RLS gain floor K_min in [0, 1)"},
      {"rfusion.lambda0", T::kDouble, "1", "RFusion regularisation weight lambda0 (§5)"},
      {"rfusion.reference_weight", T::kDouble, "2",
       "RFusion w_ref of lambda = lambda0 w_ref / (w_ref + W)"},
      {"rfusion.iterations", T::kInt, "4", "RFusion Gauss-Seidel sweeps per frame"},
      {"rfusion.block_sweeps", T::kInt, "1",
       "RFusion Gauss-Seidel passes over a block per visit of a sweep (in cache)"},
      {"rfusion.relaxation", T::kDouble, "1.3", "RFusion over-relaxation omega in (0, 2); 1 = GS"},
      {"rfusion.noise_knee_voxels", T::kDouble, "0.25",
       "RFusion: depth noise (voxels) that gets lambda0; lambda scales with noise^2; 0 = off"},
      {"rfusion.max_lambda_scale", T::kDouble, "1",
       "RFusion: upper bound (>= 1) of that noise scale of lambda0"},
      {"rfusion.clamp_epsilon", T::kDouble, "0.001",
       "RFusion: |D| >= 1 - eps counts as clamped (band)"},
      {"filter", T::kString, "none",
       "depth filters before fusion, applied in order: none, or a comma list of sorf (§6), "
       "support (§7), tvr (thesis §6.2), e.g. support,tvr"},
      {"sorf.cube_size_m", T::kDouble, "0.08", "SORF cube edge, metres"},
      {"sorf.active_fraction", T::kDouble, "0.03",
       "SORF: share of expected samples that makes a cube active"},
      {"sorf.min_points", T::kInt, "4", "SORF: least points of an active cube"},
      {"sorf.min_active_neighbours", T::kInt, "12",
       "SORF: active neighbours that keep a potential cube"},
      {"sorf.min_component_points", T::kInt, "100",
       "SORF: connected groups with fewer points are dropped"},
      {"support.min_support_pairs", T::kInt, "41",
       "support filter t_s: least consistent pairs over the 16 paths (§7)"},
      {"support.max_relative_step", T::kDouble, "0.02",
       "support filter: a pair is consistent when |z_a - z_b| <= this * mean depth"},
      {"tvr.tv_weight", T::kDouble, "1", "TVR alpha1 (first order), in units of the noise sigma"},
      {"tvr.tgv_weight", T::kDouble, "2", "TVR alpha0 (second order), in units of the noise sigma"},
      {"tvr.iterations", T::kInt, "50", "TVR primal-dual iterations per frame"},
      {"tvr.inverse_depth_sigma_per_m", T::kDouble, "0",
       "TVR noise sigma of 1/z, 1/m; 0 = estimate per frame"},
      {"tvr.jump_noise_sigmas", T::kDouble, "8",
       "TVR: a step above this many sigma (and above tvr.jump_relative) is not smoothed"},
      {"tvr.jump_relative", T::kDouble, "0.05",
       "TVR: a step above this share of 1/z (and above tvr.jump_noise_sigmas) is not smoothed"},
      {"use_color", T::kBool, "true", "fuse colour when the dataset has it"},
      {"mesh.min_weight", T::kDouble, "0", "voxels with less weight are not meshed"},
  };
}

mapping::IntegratorOptions IntegratorOptionsFrom(const Config& c) {
  mapping::IntegratorOptions o;
  o.truncation = mapping::ParseTruncationKind(c.GetString("truncation"));
  o.logistic_k_per_m = c.GetDouble("logistic_k_per_m");
  o.weight_mode = mapping::ParseWeightMode(c.GetString("weight_mode"));
  o.constant_weight = c.GetDouble("constant_weight");
  o.noise_reference_sigma_m = c.GetDouble("noise_reference_sigma_m");
  o.stereo_disparity_sigma_px = c.GetDouble("stereo_disparity_sigma_px");
  o.stereo_baseline_m = c.GetDouble("stereo_baseline_m");
  o.weight_by_view_angle = c.GetBool("weight_by_view_angle");
  o.pose_aware_weights = c.GetBool("pose_aware_weights");
  o.max_weight = c.GetDouble("max_weight");
  o.min_depth_m = c.GetDouble("min_depth_m");
  o.max_depth_m = c.GetDouble("max_depth_m");
  o.rls_forgetting = c.GetDouble("rls.forgetting");
  o.rls_min_gain = c.GetDouble("rls.min_gain");
  o.rfusion_lambda0 = c.GetDouble("rfusion.lambda0");
  o.rfusion_reference_weight = c.GetDouble("rfusion.reference_weight");
  o.rfusion_iterations = c.GetInt("rfusion.iterations");
  o.rfusion_block_sweeps = c.GetInt("rfusion.block_sweeps");
  o.rfusion_relaxation = c.GetDouble("rfusion.relaxation");
  o.rfusion_noise_knee_voxels = c.GetDouble("rfusion.noise_knee_voxels");
  o.rfusion_max_lambda_scale = c.GetDouble("rfusion.max_lambda_scale");
  o.rfusion_clamp_epsilon = c.GetDouble("rfusion.clamp_epsilon");
  return o;
}

cli::Config MappingConfigFromSets(const std::vector<std::string>& assignments) {
  cli::Config config(MappingConfigSchema());
  config.Load("", assignments);
  return config;
}

DepthFilterOptions DepthFilterOptionsFrom(const Config& config) {
  DepthFilterOptions o;
  o.sorf.cube_size_m = config.GetDouble("sorf.cube_size_m");
  o.sorf.active_fraction = config.GetDouble("sorf.active_fraction");
  o.sorf.min_points = config.GetInt("sorf.min_points");
  o.sorf.min_active_neighbours = config.GetInt("sorf.min_active_neighbours");
  o.sorf.min_component_points = config.GetInt("sorf.min_component_points");
  o.support.min_support_pairs = config.GetInt("support.min_support_pairs");
  o.support.max_relative_step = config.GetDouble("support.max_relative_step");
  o.tvr.tv_weight = config.GetDouble("tvr.tv_weight");
  o.tvr.tgv_weight = config.GetDouble("tvr.tgv_weight");
  o.tvr.iterations = config.GetInt("tvr.iterations");
  o.tvr.inverse_depth_sigma_per_m = config.GetDouble("tvr.inverse_depth_sigma_per_m");
  o.tvr.jump_noise_sigmas = config.GetDouble("tvr.jump_noise_sigmas");
  o.tvr.jump_relative = config.GetDouble("tvr.jump_relative");
  const std::string filter = config.GetString("filter");
  for (std::size_t b = 0; b <= filter.size();) {
    std::size_t e = filter.find(',', b);
    if (e == std::string::npos) e = filter.size();
    std::string name = filter.substr(b, e - b);
    name.erase(0, name.find_first_not_of(" \t"));
    name.erase(name.find_last_not_of(" \t") + 1);
    b = e + 1;
    if (name == "none" && filter.find(',') == std::string::npos) break;
    const bool known = name == "sorf" || name == "support" || name == "tvr";
    if (!known || std::find(o.names.begin(), o.names.end(), name) != o.names.end()) {
      throw InputError(ErrorContext{"", 0, "filter"},
                       "unknown or repeated filter '" + name +
                           "' (none, or a comma list of sorf, support, tvr)");
    }
    o.names.push_back(name);
  }
  return o;
}

DepthFilterChain::DepthFilterChain(const DepthFilterOptions& options) : names_(options.names) {
  for (const std::string& name : names_) {
    removed_by_[name] = 0;
    if (name == "sorf") sorf_.emplace(options.sorf);
    if (name == "support") support_.emplace(options.support);
    if (name == "tvr") tvr_.emplace(options.tvr);
  }
}

std::size_t DepthFilterChain::Apply(cv::Mat* depth_m, const Camera& camera, const Pose& T_w_c,
                                    StageTimes* times) {
  if (names_.empty()) return 0;
  std::optional<ScopedTimer> total;
  if (times) total.emplace(times, "filter");
  std::size_t removed_total = 0;
  for (const std::string& name : names_) {
    std::optional<ScopedTimer> t;
    if (times) t.emplace(times, "filter." + name);
    std::size_t removed = 0;
    if (name == "sorf") {
      removed = sorf_->FilterDepth(depth_m, camera, T_w_c);
    } else if (name == "support") {
      removed = support_->Filter(depth_m);
    } else {
      tvr_->Denoise(depth_m);
    }
    removed_by_[name] += removed;
    removed_total += removed;
  }
  return removed_total;
}

double TruncationFrom(const Config& config, const cv::Mat& first_depth_m, double* noise_sigma_m) {
  const double voxel_size_m = config.GetDouble("voxel_size_m");
  if (config.GetDouble("truncation_m") > 0.0) {
    if (noise_sigma_m) *noise_sigma_m = -1.0;
    return config.GetDouble("truncation_m");
  }
  mapping::DepthNoiseEstimateOptions noise_options;
  noise_options.min_depth_m = config.GetDouble("min_depth_m");
  noise_options.max_depth_m = config.GetDouble("max_depth_m");
  const double sigma = first_depth_m.empty()
                           ? 0.0
                           : mapping::EstimateDepthNoise(first_depth_m, noise_options).sigma_m;
  if (noise_sigma_m) *noise_sigma_m = sigma;
  return mapping::TruncationForNoise(sigma, voxel_size_m);
}

std::string TruncationSource(double noise_sigma_m) {
  if (noise_sigma_m < 0.0) return "config";
  return "auto: max(4 voxels, 6 x the first frame's depth noise " +
         std::to_string(1e3 * noise_sigma_m) + " mm)";
}

}  // namespace dg::pipeline
