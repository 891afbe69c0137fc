#pragma once
// The mapping half of a config, shared by `dualgrid fuse` and `dualgrid run` (one schema, one
// parser, one filter chain): integrator options, grid voxel size and truncation, and the depth
// filters applied before integration (docs/configuration.md, docs/mapping.md).

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "app/config.h"
#include "core/camera.h"
#include "core/pose.h"
#include "core/timing.h"
#include "mapping/integrator.h"
#include "mapping/sorf.h"
#include "mapping/support_filter.h"
#include "mapping/tvr_filter.h"

namespace dg::pipeline {

/// Keys: integrator, voxel_size_m, truncation_m, truncation, weights, depth range, rls.*,
/// rfusion.*, filter, sorf.*, support.*, tvr.*, use_color, mesh.min_weight.
std::vector<cli::ConfigKey> MappingConfigSchema();

mapping::IntegratorOptions IntegratorOptionsFrom(const cli::Config& config);
/// The mapping schema's defaults (those of IntegratorOptions{}, SorfOptions{}, ...) with each
/// "key=value" of `assignments` applied: the --set of the bench and experiment commands. Throws
/// InputError naming the key.
cli::Config MappingConfigFromSets(const std::vector<std::string>& assignments);

/// The depth filters in the order given by the `filter` key (none, or a comma list of sorf,
/// support, tvr) with their options.
struct DepthFilterOptions {
  std::vector<std::string> names;  ///< empty = no filter
  mapping::SorfOptions sorf;
  mapping::SupportFilterOptions support;
  mapping::TvrOptions tvr;
};
/// Throws InputError (key 'filter') for an unknown or repeated filter name.
DepthFilterOptions DepthFilterOptionsFrom(const cli::Config& config);

/// Applies the configured filters to one depth image; counts removed pixels per filter. One
/// instance per thread (the filters keep scratch buffers).
class DepthFilterChain {
 public:
  explicit DepthFilterChain(const DepthFilterOptions& options);
  bool empty() const { return names_.empty(); }
  const std::vector<std::string>& names() const { return names_; }
  /// Filters `depth_m` in place; times go to `times` as "filter" and "filter.<name>" when not
  /// null. Returns the pixels removed.
  std::size_t Apply(cv::Mat* depth_m, const Camera& camera, const Pose& T_w_c, StageTimes* times);
  const std::map<std::string, std::size_t>& removed_by() const { return removed_by_; }

 private:
  std::vector<std::string> names_;
  std::optional<mapping::Sorf> sorf_;
  std::optional<mapping::SupportFilter> support_;
  std::optional<mapping::TvrDenoiser> tvr_;
  std::map<std::string, std::size_t> removed_by_;
};

/// The truncation distance: `truncation_m` when > 0, else max(4 voxels, 6 sigma of the depth
/// noise of `first_depth_m`) (docs/mapping.md "Truncation from the noise"). `noise_sigma_m` gets
/// the estimated sigma, or -1 when the config set the value.
double TruncationFrom(const cli::Config& config, const cv::Mat& first_depth_m,
                      double* noise_sigma_m);

/// "config", or the automatic rule with the noise it used, for report.json.
std::string TruncationSource(double noise_sigma_m);

}  // namespace dg::pipeline
