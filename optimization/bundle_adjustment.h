#pragma once
// Bundle adjustment over keyframes (issue 6, docs/optimization.md; DESIGN.md "One frame's path"
// step 5). A BaProblem is a plain snapshot: keyframe poses T_w_c, landmark positions p_w and the
// observations (u_l, v, u_r or mono) that link them. BundleAdjuster::Solve is synchronous and
// owns no threads; a caller on another thread may raise the abort flag (std::atomic<bool>), which
// an iteration callback turns into SOLVER_ABORT at the next iteration boundary.
//
// Solve keeps no state between calls, so one BundleAdjuster may serve several threads, each with
// its own BaProblem.
//
// Minimised: sum over observations of Huber(|r|^2) with r the sigma-normalised stereo / mono
// reprojection residual (optimization/reprojection_cost.h); Ceres SPARSE_SCHUR with SuiteSparse
// (BaOptions::linear_solver), landmarks eliminated first. Local BA: the newest
// `local_window_keyframes` keyframes and the landmarks they observe are free, keyframes outside the
// window that observe those landmarks are fixed (ORB-SLAM's local BA); after the solve,
// `outlier_rounds` times, observations above the chi-square bound are removed and the problem is
// rebuilt over the inliers and solved again from the solution. Gauge: keyframes flagged `fixed`
// stay; when no keyframe taking part is fixed, the oldest one (lowest id) is held constant (6 dof;
// stereo fixes the scale).

#include <Eigen/Core>
#include <atomic>
#include <cmath>
#include <string>
#include <vector>

#include "core/ids.h"
#include "core/pose.h"
#include "optimization/pose_manifold.h"
#include "optimization/reprojection_cost.h"
#include "optimization/solver_summary.h"

namespace dg::optimization {

struct BaKeyframe {
  KeyframeId id;
  Pose T_w_c = Pose::Identity();
  bool fixed = false;  ///< held constant (e.g. the first keyframe, or older keyframes)
};

struct BaLandmark {
  LandmarkId id;
  Eigen::Vector3d p_w = Eigen::Vector3d::Zero();  ///< world position, metres
  bool fixed = false;
};

/// A landmark seen in a keyframe's left image, with the right column when stereo (or the
/// virtual RGB-D column); u_right = NaN gives the mono residual.
struct BaObservation {
  KeyframeId keyframe;
  LandmarkId landmark;
  double u = 0.0, v = 0.0;  ///< left pixel
  double u_right = NAN;     ///< right column, pixels; NaN = mono
  double sigma_px = 1.0;    ///< measurement sigma, pixels (> 0)
};

/// The snapshot to optimise; Solve writes the result back into it when usable.
struct BaProblem {
  PinholeParams camera;  ///< left camera and baseline (the rig of every keyframe)
  std::vector<BaKeyframe> keyframes;
  std::vector<BaLandmark> landmarks;
  std::vector<BaObservation> observations;
};

/// Linear solver of the Levenberg-Marquardt steps (landmarks are eliminated first in all three).
enum class BaLinearSolver {
  kSparseSchur,     ///< SPARSE_SCHUR with SuiteSparse (default, DESIGN.md)
  kDenseSchur,      ///< DENSE_SCHUR: dense reduced camera system (small windows)
  kIterativeSchur,  ///< ITERATIVE_SCHUR with the SCHUR_JACOBI preconditioner
};

/// "sparse_schur", "dense_schur" or "iterative_schur"; anything else throws InputError naming
/// `key`.
BaLinearSolver ParseBaLinearSolver(const std::string& name, const std::string& key);
const char* BaLinearSolverName(BaLinearSolver solver);

struct BaOptions {
  /// 0: global BA over every keyframe; N > 0: local BA over the newest N keyframes (by id).
  int local_window_keyframes = 0;
  /// Huber scale on the sigma-normalised residual norm (unitless; sqrt(5.99) as ORB-SLAM2);
  /// 0 disables the robust loss (plain least squares).
  double huber_delta = 2.45;
  int max_iterations = 50;
  /// Ceres function tolerance (relative cost change) and a wall-time budget (0 = none), seconds.
  double function_tolerance = 1e-6;
  double max_solver_time_s = 0.0;
  /// Observations whose point lies closer than this in the camera (z) are left out, metres.
  double min_depth_m = 0.05;
  /// After the solve, residuals above these chi-square bounds are outliers (95 %, 3 / 2 dof).
  double chi2_stereo = 7.815;
  double chi2_mono = 5.991;
  /// Rounds of (remove the outliers, solve again from the solution); 0 = Huber only.
  int outlier_rounds = 1;
  /// Compute the 6x6 covariance of each free keyframe (ceres::Covariance, SPARSE_QR).
  bool compute_covariance = false;
  int num_threads = 1;
  BaLinearSolver linear_solver = BaLinearSolver::kSparseSchur;
  /// Hand-written Jacobians of the reprojection costs instead of autodiff (same residual).
  bool analytic_jacobians = false;
  /// A raised abort flag ends the solve at its last accepted iterate, which is kept and written
  /// back (termination kAborted, usable; no further rejection round) instead of being thrown
  /// away. Every accepted Levenberg-Marquardt step lowered the cost, so a stopped solve is
  /// still a better estimate than its start.
  bool abort_keeps_progress = false;

  /// Throws InputError naming the key (ba.<field>) when a value is out of range.
  void Check() const;
};

/// Covariance of xi in T_w_c,true = T_w_c ⊞ xi (optimization/pose_manifold.h), xi = (rotation rad,
/// translation m) in the camera frame, relative to the fixed gauge.
struct KeyframeCovariance {
  KeyframeId keyframe;
  Matrix6d covariance = Matrix6d::Zero();
};

struct BaSummary : SolverSummary {
  int keyframes_free = 0;
  int keyframes_fixed = 0;        ///< taking part but constant (flagged, outside the window, gauge)
  int landmarks = 0;              ///< landmarks taking part (free or fixed)
  int observations = 0;           ///< residual blocks
  int observations_skipped = 0;   ///< behind the camera / not finite at the start, or unknown ids
  int outliers = 0;               ///< above the chi-square bound at the final state
  int observations_rejected = 0;  ///< removed by the rejection rounds (outlier_rounds)
  double build_ms = 0.0;          ///< building the Ceres problem(s), every round (part of time_ms)
  bool covariance_ok = false;
  double covariance_ms = 0.0;
};

struct BaResult {
  BaSummary summary;
  /// One per free keyframe when compute_covariance and the covariance succeeded.
  std::vector<KeyframeCovariance> covariances;
};

class BundleAdjuster {
 public:
  explicit BundleAdjuster(const BaOptions& options);

  /// Optimises `problem` (see the header comment). Poses and landmark positions are written back
  /// into `problem` only when the summary is usable. `abort` may be null; when it becomes true
  /// (any thread), the solve stops at the next iteration with termination kAborted: unusable
  /// (nothing written back), or usable with the progress so far when abort_keeps_progress.
  /// Throws InputError when an observation has a non-positive sigma or ids repeat.
  BaResult Solve(BaProblem* problem, const std::atomic<bool>* abort = nullptr) const;

  const BaOptions& options() const { return options_; }

 private:
  BaOptions options_;
};

}  // namespace dg::optimization
