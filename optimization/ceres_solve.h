#pragma once
// Internal to optimization/*.cc (includes ceres/ceres.h): the abort callback and the mapping of
// a Ceres summary onto SolverSummary, shared by bundle adjustment and the pose graph.

#include <ceres/ceres.h>

#include <atomic>
#include <cmath>

#include "optimization/solver_summary.h"

namespace dg::optimization::internal {

/// Returns SOLVER_ABORT once *flag is true (checked after every iteration, iteration 0 included),
/// or SOLVER_TERMINATE_SUCCESSFULLY when `keep_progress`: the solve stops at the last accepted
/// iterate, which Ceres writes back (every LM step taken lowered the cost).
class AbortCallback : public ceres::IterationCallback {
 public:
  explicit AbortCallback(const std::atomic<bool>* flag, bool keep_progress = false)
      : flag_(flag), keep_progress_(keep_progress) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override {
    if (flag_ != nullptr && flag_->load(std::memory_order_acquire)) {
      fired_ = true;
      return keep_progress_ ? ceres::SOLVER_TERMINATE_SUCCESSFULLY : ceres::SOLVER_ABORT;
    }
    return ceres::SOLVER_CONTINUE;
  }
  bool fired() const { return fired_; }
  bool keep_progress() const { return keep_progress_; }

 private:
  const std::atomic<bool>* flag_;
  bool keep_progress_;
  bool fired_ = false;
};

/// `aborted`: the abort flag fired; `keep_progress`: it stopped the solve at its last iterate
/// (termination kAborted, usable when the cost did not rise) instead of discarding it.
inline void FillSummary(const ceres::Solver::Summary& s, bool aborted, SolverSummary* out,
                        bool keep_progress = false) {
  out->initial_cost = s.initial_cost;
  out->final_cost = s.final_cost;
  out->iterations = s.num_successful_steps + s.num_unsuccessful_steps;
  out->message = s.message;
  out->solver_ms = 1e3 * s.total_time_in_seconds;
  out->linear_solver_ms = 1e3 * s.linear_solver_time_in_seconds;
  out->jacobian_ms =
      1e3 * (s.jacobian_evaluation_time_in_seconds + s.residual_evaluation_time_in_seconds);
  switch (s.termination_type) {
    case ceres::CONVERGENCE:
      out->termination = SolveTermination::kConverged;
      break;
    case ceres::NO_CONVERGENCE:
      out->termination = SolveTermination::kMaxIterations;
      break;
    case ceres::USER_SUCCESS:
      out->termination = SolveTermination::kConverged;
      break;
    default:
      out->termination = aborted ? SolveTermination::kAborted : SolveTermination::kFailed;
      break;
  }
  if (aborted) out->termination = SolveTermination::kAborted;
  out->usable = s.IsSolutionUsable() && (!aborted || keep_progress) &&
                std::isfinite(s.final_cost) &&
                s.final_cost <= s.initial_cost * (1.0 + 1e-12) + 1e-12;
}

}  // namespace dg::optimization::internal
