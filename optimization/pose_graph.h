#pragma once
// Pose-graph optimisation over keyframe poses (issue 6, for loop closure; docs/optimization.md).
// Each edge i -> j carries a measured relative pose T_i_j and a 6x6 information matrix Ω of the
// error xi = (rotation rad, translation m); the residual is
//   e_ij = Log(T_i_j,meas^-1 · T_w_i^-1 · T_w_j)   with Log = (Log_SO3(R), t)
//   r_ij = L e_ij,  L^T L = Ω   (minimised: sum 1/2 rho(|r_ij|^2))
// (the SO(3) x R^3 error of optimization/pose_manifold.h, identical to the SE(3) log to first
// order). Synchronous, no threads; the abort flag works as in BundleAdjuster. Gauge: nodes
// flagged `fixed` stay; when none is, the node with the lowest id is held constant.

#include <atomic>
#include <vector>

#include "core/ids.h"
#include "core/pose.h"
#include "optimization/pose_manifold.h"
#include "optimization/solver_summary.h"

namespace ceres {
class CostFunction;
}

namespace dg::optimization {

/// Relative-pose residual (6 rows) on blocks pose_i[7], pose_j[7] (T_w_c, pose_manifold.h).
struct RelativePoseCost {
  RelativePoseCost(const Pose& T_i_j_measured, const Matrix6d& sqrt_information);

  template <typename T>
  bool operator()(const T* pose_i, const T* pose_j, T* r) const {
    const T qi_inv[4] = {pose_i[0], -pose_i[1], -pose_i[2], -pose_i[3]};
    T q_ij[4];
    ceres::QuaternionProduct(qi_inv, pose_j, q_ij);
    const T dt[3] = {pose_j[4] - pose_i[4], pose_j[5] - pose_i[5], pose_j[6] - pose_i[6]};
    T t_ij[3];
    ceres::UnitQuaternionRotatePoint(qi_inv, dt, t_ij);
    const T qm_inv[4] = {T(q_meas_[0]), T(-q_meas_[1]), T(-q_meas_[2]), T(-q_meas_[3])};
    T q_err[4];
    ceres::QuaternionProduct(qm_inv, q_ij, q_err);
    T e[6];
    ceres::QuaternionToAngleAxis(q_err, e);
    const T d[3] = {t_ij[0] - T(t_meas_[0]), t_ij[1] - T(t_meas_[1]), t_ij[2] - T(t_meas_[2])};
    ceres::UnitQuaternionRotatePoint(qm_inv, d, e + 3);
    for (int a = 0; a < 6; ++a) {
      r[a] = T(0.0);
      for (int b = 0; b < 6; ++b) r[a] += T(sqrt_information_(a, b)) * e[b];
    }
    return true;
  }

  /// Autodiff cost function (6 residuals; blocks 7, 7); the caller or a Problem owns it.
  static ceres::CostFunction* Create(const Pose& T_i_j_measured, const Matrix6d& sqrt_information);

 private:
  double q_meas_[4];  // w, x, y, z
  double t_meas_[3];
  Matrix6d sqrt_information_;
};

struct PoseGraphNode {
  KeyframeId id;
  Pose T_w_c = Pose::Identity();
  bool fixed = false;
};

struct PoseGraphEdge {
  KeyframeId from;                              ///< i
  KeyframeId to;                                ///< j
  Pose T_from_to = Pose::Identity();            ///< measured T_i_j
  Matrix6d information = Matrix6d::Identity();  ///< Ω of (rotation rad, translation m)
};

struct PoseGraphProblem {
  std::vector<PoseGraphNode> nodes;
  std::vector<PoseGraphEdge> edges;
};

struct PoseGraphOptions {
  int max_iterations = 100;
  double function_tolerance = 1e-8;
  /// Huber scale on the whitened residual norm (unitless); 0 = plain least squares (default:
  /// loop edges are verified before they get here).
  double huber_delta = 0.0;
  int num_threads = 1;

  /// Throws InputError naming the key (pose_graph.<field>).
  void Check() const;
};

struct PoseGraphSummary : SolverSummary {
  int nodes_free = 0;
  int nodes_fixed = 0;
  int edges = 0;
  int edges_skipped = 0;  ///< an end node is unknown, or from == to
};

class PoseGraphOptimizer {
 public:
  explicit PoseGraphOptimizer(const PoseGraphOptions& options);

  /// Optimises the node poses; writes them back only when the summary is usable. Throws
  /// InputError when node ids repeat or an information matrix is not positive definite.
  PoseGraphSummary Solve(PoseGraphProblem* problem, const std::atomic<bool>* abort = nullptr) const;

  const PoseGraphOptions& options() const { return options_; }

 private:
  PoseGraphOptions options_;
};

}  // namespace dg::optimization
