#pragma once
// Summary statistics of a set of distances (surface evaluation, ALGORITHMS.md §12).

#include <nlohmann/json.hpp>
#include <vector>

namespace dg::eval {

struct DistanceStats {
  std::size_t count = 0;
  double mean_m = 0.0;
  double median_m = 0.0;
  double rms_m = 0.0;
  double std_m = 0.0;
  double min_m = 0.0;
  double max_m = 0.0;
  double p90_m = 0.0;
  double p95_m = 0.0;
  double within_1cm = 0.0;  ///< fraction of distances <= 0.01 m
  double within_2cm = 0.0;
  double within_5cm = 0.0;
};

/// Statistics of `distances` (metres). Percentiles use the nearest-rank definition on the sorted
/// values (p-th percentile = value at rank ceil(p/100 * n)). Empty input gives count 0 and zeros.
DistanceStats ComputeDistanceStats(std::vector<double> distances);

nlohmann::json ToJson(const DistanceStats& stats);

}  // namespace dg::eval
