#include "core/timing.h"

#include <sys/resource.h>
#if defined(__GLIBC__)
#include <malloc.h>
#endif
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <fstream>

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

std::vector<double> StageTimes::ChunkMeans(const std::string& stage, std::size_t chunks) const {
  const auto it = samples_.find(stage);
  if (chunks == 0 || it == samples_.end() || it->second.size() < chunks) return {};
  const std::vector<double>& v = it->second;
  std::vector<double> means(chunks);
  for (std::size_t c = 0; c < chunks; ++c) {
    const std::size_t begin = c * v.size() / chunks, end = (c + 1) * v.size() / chunks;
    double sum = 0.0;
    for (std::size_t i = begin; i < end; ++i) sum += v[i];
    means[c] = sum / static_cast<double>(end - begin);
  }
  return means;
}

double CurrentRssMb() {
  std::ifstream statm("/proc/self/statm");
  std::size_t size_pages = 0, resident_pages = 0;
  if (!(statm >> size_pages >> resident_pages)) return 0.0;
  // MiB, like PeakRssMb (ru_maxrss is in KiB).
  return BytesToMb(static_cast<double>(resident_pages) *
                   static_cast<double>(sysconf(_SC_PAGESIZE)));
}

HeapUsage CurrentHeapUsage() {
  HeapUsage h;
#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 33))
  const struct mallinfo2 m = mallinfo2();
  // uordblks: allocated from the arenas; hblkhd: allocated with mmap (large blocks).
  h.in_use_mb = BytesToMb(static_cast<double>(m.uordblks + m.hblkhd));
  h.free_mb = BytesToMb(static_cast<double>(m.fordblks));
#endif
  return h;
}

void ReleaseFreeHeap() {
#if defined(__GLIBC__)
  malloc_trim(0);
#endif
}

std::vector<double> LoadAverages() {
  std::ifstream in("/proc/loadavg");
  std::vector<double> load(3, 0.0);
  in >> load[0] >> load[1] >> load[2];
  return load;
}

double PeakRssMb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // Linux: kilobytes
}

}  // namespace dg
