#pragma once
// What a solve of dg::optimization reports (bundle adjustment and pose graph). Expected runtime
// failures (no convergence, aborted by a new keyframe, nothing to optimise) are status values.

#include <string>

namespace dg::optimization {

enum class SolveTermination {
  kNotRun,         ///< nothing to optimise (no free parameter, no residual)
  kConverged,      ///< a Ceres tolerance was met
  kMaxIterations,  ///< iteration or time budget used up; the solution is still usable
  kAborted,        ///< the abort flag was raised: parameters not updated (SOLVER_ABORT), or kept
                   ///< at the last iterate when the caller asked for it (usable then)
  kFailed,         ///< Ceres reported a failure (e.g. the linear solver)
};
const char* SolveTerminationName(SolveTermination termination);

struct SolverSummary {
  double initial_cost = 0.0;  ///< Ceres cost 1/2 sum rho(|r|^2) before, in sigma^2 units
  double final_cost = 0.0;
  int iterations = 0;  ///< Ceres iterations (successful + unsuccessful), iteration 0 excluded
  SolveTermination termination = SolveTermination::kNotRun;
  /// True when the result may be written back: converged or out of budget, finite, and the cost
  /// did not increase. Results are written back only when usable.
  bool usable = false;
  double time_ms = 0.0;    ///< wall time of the whole call (problem building, solve, covariance)
  double solver_ms = 0.0;  ///< Ceres' total solve time (part of time_ms)
  double linear_solver_ms = 0.0;  ///< of which the linear solver (Schur + factorisation)
  double jacobian_ms = 0.0;       ///< of which residual + Jacobian evaluation
  std::string message;            ///< Ceres' termination message
};

}  // namespace dg::optimization
