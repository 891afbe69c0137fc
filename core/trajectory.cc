#include "core/trajectory.h"

#include <algorithm>
#include <cstdlib>

#include "core/error.h"

namespace dg {

std::optional<std::size_t> Trajectory::Nearest(TimeNs t_ns, TimeNs tolerance_ns) const {
  if (poses_.empty()) return std::nullopt;
  auto it = std::lower_bound(poses_.begin(), poses_.end(), t_ns,
                             [](const StampedPose& p, TimeNs t) { return p.t_ns < t; });
  std::size_t best = poses_.size();
  TimeNs best_dt = 0;
  auto consider = [&](std::size_t i) {
    const TimeNs dt = std::llabs(poses_[i].t_ns - t_ns);
    if (best == poses_.size() || dt < best_dt) {
      best = i;
      best_dt = dt;
    }
  };
  const std::size_t i = static_cast<std::size_t>(it - poses_.begin());
  if (i < poses_.size()) consider(i);
  if (i > 0) consider(i - 1);
  if (best_dt > tolerance_ns) return std::nullopt;
  return best;
}

void Trajectory::CheckStrictlyIncreasing(const std::string& file,
                                         const std::vector<int>& line_of_entry) const {
  for (std::size_t i = 1; i < poses_.size(); ++i) {
    if (poses_[i].t_ns <= poses_[i - 1].t_ns) {
      const int line = i < line_of_entry.size() ? line_of_entry[i] : static_cast<int>(i + 1);
      throw InputError(file, line,
                       poses_[i].t_ns == poses_[i - 1].t_ns
                           ? "duplicate timestamp"
                           : "timestamps are not increasing (earlier than the previous entry)");
    }
  }
}

double Trajectory::LengthM() const {
  double length = 0.0;
  for (std::size_t i = 1; i < poses_.size(); ++i) {
    length += (poses_[i].T_w_c.translation() - poses_[i - 1].T_w_c.translation()).norm();
  }
  return length;
}

}  // namespace dg
