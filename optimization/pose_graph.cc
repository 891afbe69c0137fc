#include "optimization/pose_graph.h"

#include <Eigen/Cholesky>
#include <array>
#include <chrono>
#include <memory>
#include <string>
#include <unordered_map>

#include "core/error.h"
#include "optimization/ceres_solve.h"

namespace dg::optimization {

RelativePoseCost::RelativePoseCost(const Pose& T_i_j_measured, const Matrix6d& sqrt_information)
    : sqrt_information_(sqrt_information) {
  double p[7];
  PoseToParams(T_i_j_measured, p);
  for (int i = 0; i < 4; ++i) q_meas_[i] = p[i];
  for (int i = 0; i < 3; ++i) t_meas_[i] = p[4 + i];
}

ceres::CostFunction* RelativePoseCost::Create(const Pose& T_i_j_measured,
                                              const Matrix6d& sqrt_information) {
  return new ceres::AutoDiffCostFunction<RelativePoseCost, 6, 7, 7>(
      new RelativePoseCost(T_i_j_measured, sqrt_information));
}

void PoseGraphOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (max_iterations < 1) fail("pose_graph.max_iterations", "must be >= 1");
  if (!(function_tolerance > 0.0)) fail("pose_graph.function_tolerance", "must be > 0");
  if (!(huber_delta >= 0.0)) fail("pose_graph.huber_delta", "must be >= 0 (0 = no robust loss)");
  if (num_threads < 1) fail("pose_graph.num_threads", "must be >= 1");
}

PoseGraphOptimizer::PoseGraphOptimizer(const PoseGraphOptions& options) : options_(options) {
  options_.Check();
}

PoseGraphSummary PoseGraphOptimizer::Solve(PoseGraphProblem* problem,
                                           const std::atomic<bool>* abort) const {
  const auto start = std::chrono::steady_clock::now();
  PoseGraphSummary summary;
  const std::size_t n = problem->nodes.size();
  std::unordered_map<KeyframeId, std::size_t> index;
  for (std::size_t i = 0; i < n; ++i) {
    if (!index.emplace(problem->nodes[i].id, i).second) {
      throw InputError(
          ErrorContext{"", 0, "pose_graph.nodes"},
          "node id " + std::to_string(problem->nodes[i].id.value()) + " appears twice");
    }
  }
  std::vector<std::array<double, 7>> poses(n);
  for (std::size_t i = 0; i < n; ++i) PoseToParams(problem->nodes[i].T_w_c, poses[i].data());

  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem ceres_problem(problem_options);
  std::unique_ptr<ceres::Manifold> manifold(NewPoseManifold());
  std::unique_ptr<ceres::LossFunction> loss;
  if (options_.huber_delta > 0.0) loss = std::make_unique<ceres::HuberLoss>(options_.huber_delta);

  std::vector<char> used(n, 0);
  for (std::size_t e = 0; e < problem->edges.size(); ++e) {
    const PoseGraphEdge& edge = problem->edges[e];
    const auto i = index.find(edge.from);
    const auto j = index.find(edge.to);
    if (i == index.end() || j == index.end() || i->second == j->second) {
      ++summary.edges_skipped;
      continue;
    }
    const Eigen::LLT<Matrix6d> llt(0.5 * (edge.information + edge.information.transpose()));
    if (llt.info() != Eigen::Success || !edge.information.allFinite()) {
      throw InputError(ErrorContext{"", 0, "pose_graph.edges"},
                       "information of edge " + std::to_string(e) + " is not positive definite");
    }
    const Matrix6d sqrt_information = llt.matrixU();  // U^T U = Ω
    for (std::size_t k : {i->second, j->second}) {
      if (!used[k]) {
        ceres_problem.AddParameterBlock(poses[k].data(), 7, manifold.get());
        used[k] = 1;
      }
    }
    ceres_problem.AddResidualBlock(RelativePoseCost::Create(edge.T_from_to, sqrt_information),
                                   loss.get(), poses[i->second].data(), poses[j->second].data());
    ++summary.edges;
  }

  std::size_t lowest = n;
  bool any_fixed = false;
  for (std::size_t i = 0; i < n; ++i) {
    if (!used[i]) continue;
    if (lowest == n || problem->nodes[i].id < problem->nodes[lowest].id) lowest = i;
    any_fixed = any_fixed || problem->nodes[i].fixed;
  }
  std::vector<char> free(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    if (!used[i]) continue;
    free[i] = !problem->nodes[i].fixed && (any_fixed || i != lowest);
    if (free[i]) {
      ++summary.nodes_free;
    } else {
      ++summary.nodes_fixed;
      ceres_problem.SetParameterBlockConstant(poses[i].data());
    }
  }
  if (summary.edges == 0 || summary.nodes_free == 0) {
    summary.message = "nothing to optimise";
    summary.time_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    return summary;
  }

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver_options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  solver_options.max_num_iterations = options_.max_iterations;
  solver_options.function_tolerance = options_.function_tolerance;
  solver_options.num_threads = options_.num_threads;
  solver_options.logging_type = ceres::SILENT;
  internal::AbortCallback abort_callback(abort);
  solver_options.callbacks.push_back(&abort_callback);
  ceres::Solver::Summary ceres_summary;
  ceres::Solve(solver_options, &ceres_problem, &ceres_summary);
  internal::FillSummary(ceres_summary, abort_callback.fired(), &summary);
  if (summary.usable) {
    for (std::size_t i = 0; i < n; ++i) {
      if (free[i]) problem->nodes[i].T_w_c = ParamsToPose(poses[i].data());
    }
  }
  summary.time_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace dg::optimization
