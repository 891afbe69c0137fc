#pragma once
// Per-stage timings for run reports: a scoped timer adds its duration to a named stage; the
// report prints mean / p50 / p95 / p99 per stage. Single-threaded by design: each thread keeps
// its own StageTimes and the owner merges them.

#include <chrono>
#include <map>
#include <string>
#include <vector>

namespace dg {

struct TimingSummary {
  std::size_t count = 0;
  double mean_ms = 0.0;
  double p50_ms = 0.0;
  double p95_ms = 0.0;
  double p99_ms = 0.0;
  double total_ms = 0.0;
};

class StageTimes {
 public:
  void Add(const std::string& stage, double ms) { samples_[stage].push_back(ms); }
  /// Summary of one stage (zeros when it has no sample). Percentiles are nearest-rank.
  TimingSummary Summary(const std::string& stage) const;
  const std::map<std::string, std::vector<double>>& samples() const { return samples_; }
  /// The samples of `stage` in the order they were added, cut into `chunks` consecutive runs of
  /// (nearly) equal length: the mean of each. How a per-frame time drifts over a long run. Empty
  /// when the stage has fewer samples than chunks.
  std::vector<double> ChunkMeans(const std::string& stage, std::size_t chunks) const;
  /// Appends every sample of `other` (per-thread times merged after the threads joined).
  void Merge(const StageTimes& other) {
    for (const auto& [stage, v] : other.samples_) {
      samples_[stage].insert(samples_[stage].end(), v.begin(), v.end());
    }
  }

 private:
  std::map<std::string, std::vector<double>> samples_;
};

/// Adds the time from construction to destruction to `stage` of `times`.
class ScopedTimer {
 public:
  ScopedTimer(StageTimes* times, std::string stage)
      : times_(times), stage_(std::move(stage)), start_(std::chrono::steady_clock::now()) {}
  ~ScopedTimer() {
    times_->Add(stage_,
                std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_)
                    .count());
  }
  ScopedTimer(const ScopedTimer&) = delete;
  ScopedTimer& operator=(const ScopedTimer&) = delete;

 private:
  StageTimes* times_;
  std::string stage_;
  std::chrono::steady_clock::time_point start_;
};

/// Bytes in MB (MiB, 2^20 bytes), the unit of every memory figure of dualgrid.
constexpr double BytesToMb(double bytes) { return bytes / (1024.0 * 1024.0); }
constexpr double MbToBytes(double mb) { return mb * 1024.0 * 1024.0; }
/// Peak resident set size of this process so far, MB (getrusage).
double PeakRssMb();
/// Resident set size of this process now, MB (/proc/self/statm; 0 where it cannot be read).
double CurrentRssMb();
/// The C heap (glibc malloc, mallinfo2): bytes the program holds, and free bytes malloc keeps
/// mapped (fragmentation and cached free memory), MB. Where the RSS grows and `in_use_mb` does
/// not, memory is the allocator's, not the program's. Zeros without glibc.
struct HeapUsage {
  double in_use_mb = 0.0;
  double free_mb = 0.0;
};
HeapUsage CurrentHeapUsage();
/// Gives the free memory malloc keeps back to the system (glibc malloc_trim; nothing without
/// glibc): after a large transient allocation (a global BA) the RSS falls to what is in use.
void ReleaseFreeHeap();
/// The machine's load averages over 1, 5 and 15 minutes (/proc/loadavg; zeros where it cannot be
/// read): timings taken on a shared machine are read against them.
std::vector<double> LoadAverages();

}  // namespace dg
