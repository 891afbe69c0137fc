#include "eval/distance_stats.h"

#include <algorithm>
#include <cmath>

namespace dg::eval {

namespace {
double NearestRank(const std::vector<double>& sorted, double percent) {
  const auto n = static_cast<double>(sorted.size());
  const auto rank = static_cast<std::size_t>(std::ceil(percent / 100.0 * n));
  return sorted[std::clamp<std::size_t>(rank, 1, sorted.size()) - 1];
}
}  // namespace

DistanceStats ComputeDistanceStats(std::vector<double> d) {
  DistanceStats s;
  s.count = d.size();
  if (d.empty()) return s;
  std::sort(d.begin(), d.end());
  double sum = 0.0, sum2 = 0.0;
  std::size_t in1 = 0, in2 = 0, in5 = 0;
  for (double x : d) {
    sum += x;
    sum2 += x * x;
    in1 += x <= 0.01;
    in2 += x <= 0.02;
    in5 += x <= 0.05;
  }
  const auto n = static_cast<double>(d.size());
  s.mean_m = sum / n;
  s.rms_m = std::sqrt(sum2 / n);
  s.std_m = std::sqrt(std::max(0.0, sum2 / n - s.mean_m * s.mean_m));
  s.min_m = d.front();
  s.max_m = d.back();
  s.median_m = d.size() % 2 == 1 ? d[d.size() / 2] : 0.5 * (d[d.size() / 2 - 1] + d[d.size() / 2]);
  s.p90_m = NearestRank(d, 90.0);
  s.p95_m = NearestRank(d, 95.0);
  s.within_1cm = in1 / n;
  s.within_2cm = in2 / n;
  s.within_5cm = in5 / n;
  return s;
}

nlohmann::json ToJson(const DistanceStats& s) {
  return {{"count", s.count},           {"mean_m", s.mean_m},         {"median_m", s.median_m},
          {"rms_m", s.rms_m},           {"std_m", s.std_m},           {"min_m", s.min_m},
          {"max_m", s.max_m},           {"p90_m", s.p90_m},           {"p95_m", s.p95_m},
          {"within_1cm", s.within_1cm}, {"within_2cm", s.within_2cm}, {"within_5cm", s.within_5cm}};
}

}  // namespace dg::eval
