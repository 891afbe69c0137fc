#include "core/timing.h"

#include <sys/resource.h>

#include <algorithm>
#include <cmath>

namespace dg {

TimingSummary StageTimes::Summary(const std::string& stage) const {
  TimingSummary s;
  const auto it = samples_.find(stage);
  if (it == samples_.end() || it->second.empty()) return s;
  std::vector<double> v = it->second;
  std::sort(v.begin(), v.end());
  s.count = v.size();
  for (double x : v) s.total_ms += x;
  s.mean_ms = s.total_ms / static_cast<double>(v.size());
  auto rank = [&](double p) {
    const auto r = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size())));
    return v[std::clamp<std::size_t>(r, 1, v.size()) - 1];
  };
  s.p50_ms = rank(50);
  s.p95_ms = rank(95);
  s.p99_ms = rank(99);
  return s;
}

double PeakRssMb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // Linux: kilobytes
}

}  // namespace dg
