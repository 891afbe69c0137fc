#pragma once
// Internal to optimization/*.cc (includes ceres/ceres.h): the abort callback and the mapping of
// a Ceres summary onto SolverSummary, shared by bundle adjustment and the pose graph.

#include <ceres/ceres.h>

#include <atomic>
#include <cmath>

#include "optimization/solver_summary.h"

namespace dg::optimization::internal {

/// Returns SOLVER_ABORT once *flag is true (checked after every iteration, iteration 0 included).
class AbortCallback : public ceres::IterationCallback {
 public:
  explicit AbortCallback(const std::atomic<bool>* flag) : flag_(flag) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override {
    if (flag_ != nullptr && flag_->load(std::memory_order_acquire)) {
      fired_ = true;
      return ceres::SOLVER_ABORT;
    }
    return ceres::SOLVER_CONTINUE;
  }
  bool fired() const { return fired_; }

 private:
  const std::atomic<bool>* flag_;
  bool fired_ = false;
};

inline void FillSummary(const ceres::Solver::Summary& s, bool aborted, SolverSummary* out) {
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
  out->usable = s.IsSolutionUsable() && !aborted && std::isfinite(s.final_cost) &&
                s.final_cost <= s.initial_cost * (1.0 + 1e-12) + 1e-12;
}

}  // namespace dg::optimization::internal
