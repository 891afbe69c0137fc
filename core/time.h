#pragma once
// Time is int64 nanoseconds everywhere (DESIGN.md house style).

#include <cmath>
#include <cstdint>

namespace dg {

using TimeNs = std::int64_t;

constexpr TimeNs kNsPerSecond = 1'000'000'000;

/// Seconds (as written in TUM / KITTI text files) to ns, rounded to the nearest ns.
inline TimeNs SecondsToNs(double seconds) {
  return static_cast<TimeNs>(std::llround(seconds * 1e9));
}
inline double NsToSeconds(TimeNs t_ns) { return static_cast<double>(t_ns) * 1e-9; }

}  // namespace dg
