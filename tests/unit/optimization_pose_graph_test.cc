// Pose-graph optimisation against ground truth: a synthetic loop (a circle of keyframes) with
// biased, noisy odometry drifts; one loop edge with the true relative pose closes it, and the
// optimised trajectory's position error (ATE, no alignment: node 0 is the shared gauge) drops by
// a measured factor. Gauge, abort and input checks.

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <atomic>
#include <cstdio>
#include <random>

#include "optimization/pose_graph.h"
#include "tests/support/test_support.h"

namespace dg::optimization {
namespace {

// Ground truth: N keyframes on a circle of radius r (camera looking along the tangent, y down),
// with a small vertical wave.
std::vector<Pose> Circle(int n, double radius_m) {
  std::vector<Pose> out;
  for (int k = 0; k < n; ++k) {
    const double a = 2.0 * M_PI * k / n;
    Pose T = Pose::Identity();
    // Yaw about -y (up) by a; the camera's z axis is the direction of travel.
    T.linear() = Eigen::AngleAxisd(-a, Eigen::Vector3d::UnitY()).matrix();
    T.translation() = Eigen::Vector3d(radius_m * (1.0 - std::cos(a)), 0.3 * std::sin(3.0 * a),
                                      radius_m * std::sin(a));
    out.push_back(T);
  }
  return out;
}

struct Loop {
  std::vector<Pose> truth;
  PoseGraphProblem graph;  // nodes start at the dead-reckoned odometry
};

// Odometry i -> i+1: the true relative pose ⊞ (bias + noise); the loop edge N-1 -> 0 is exact.
Loop MakeLoop(int n, unsigned seed, bool with_loop_edge) {
  Loop loop;
  loop.truth = Circle(n, 25.0);
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  const double sigma_rad = 0.002, sigma_m = 0.01;
  Vector6d bias;
  bias << 0.0005, 0.004, -0.0005, 0.005, 0.0, 0.01;  // yaw 0.23 deg and 1 cm forward per step
  Matrix6d info = Matrix6d::Zero();
  info.diagonal() << Vector6d::Constant(1.0).head<3>() / (sigma_rad * sigma_rad),
      Eigen::Vector3d::Constant(1.0 / (sigma_m * sigma_m));
  Pose T = loop.truth[0];
  loop.graph.nodes.push_back({KeyframeId(0), T, false});
  for (int k = 0; k + 1 < n; ++k) {
    Vector6d xi = bias;
    for (int a = 0; a < 3; ++a) xi[a] += sigma_rad * n01(rng);
    for (int a = 3; a < 6; ++a) xi[a] += sigma_m * n01(rng);
    const Pose T_true = loop.truth[static_cast<std::size_t>(k)].inverse() *
                        loop.truth[static_cast<std::size_t>(k + 1)];
    const Pose T_meas = BoxPlus(T_true, xi);
    loop.graph.edges.push_back({KeyframeId(k), KeyframeId(k + 1), T_meas, info});
    T = T * T_meas;
    loop.graph.nodes.push_back({KeyframeId(k + 1), T, false});
  }
  if (with_loop_edge) {
    const Pose T_loop = loop.truth.back().inverse() * loop.truth.front();
    loop.graph.edges.push_back({KeyframeId(n - 1), KeyframeId(0), T_loop, 10.0 * info});
  }
  return loop;
}

double Ate(const PoseGraphProblem& g, const std::vector<Pose>& truth) {
  double sum = 0.0;
  for (const PoseGraphNode& node : g.nodes) {
    sum +=
        (node.T_w_c.translation() - truth[static_cast<std::size_t>(node.id.value())].translation())
            .squaredNorm();
  }
  return std::sqrt(sum / static_cast<double>(g.nodes.size()));
}

TEST(OptimizationPoseGraph, LoopEdgeClosesADriftedLoop) {
  Loop loop = MakeLoop(120, 1, true);
  const Pose first = loop.graph.nodes[0].T_w_c;
  const double ate_before = Ate(loop.graph, loop.truth);
  const PoseGraphSummary s = PoseGraphOptimizer(PoseGraphOptions()).Solve(&loop.graph);
  const double ate_after = Ate(loop.graph, loop.truth);
  std::printf(
      "[ figure ] pose graph, 120-node loop (r 25 m, 157 m): ATE %.3f -> %.3f m (%.1fx), "
      "cost %.4g -> %.4g, %d it, %.1f ms\n",
      ate_before, ate_after, ate_before / ate_after, s.initial_cost, s.final_cost, s.iterations,
      s.time_ms);
  ASSERT_TRUE(s.usable) << s.message;
  EXPECT_EQ(s.edges, 120);
  EXPECT_EQ(s.nodes_fixed, 1);
  EXPECT_EQ(s.nodes_free, 119);
  EXPECT_TRUE(loop.graph.nodes[0].T_w_c.matrix() == first.matrix());
  EXPECT_GT(ate_before, 3.0);  // the odometry bias drifts several metres around the loop
  EXPECT_LT(ate_after, 0.1 * ate_before);
  EXPECT_LT(s.final_cost, 0.05 * s.initial_cost);
}

TEST(OptimizationPoseGraph, WithoutALoopEdgeOdometryIsAlreadyOptimal) {
  Loop loop = MakeLoop(30, 2, false);
  const PoseGraphProblem input = loop.graph;
  const PoseGraphSummary s = PoseGraphOptimizer(PoseGraphOptions()).Solve(&loop.graph);
  ASSERT_TRUE(s.usable);
  EXPECT_LT(s.initial_cost, 1e-12);  // the chain agrees with every edge
  for (std::size_t i = 0; i < input.nodes.size(); ++i) {
    EXPECT_LT((loop.graph.nodes[i].T_w_c.translation() - input.nodes[i].T_w_c.translation()).norm(),
              1e-9);
  }
}

TEST(OptimizationPoseGraph, FlaggedNodesStayAndAbortLeavesTheInput) {
  Loop loop = MakeLoop(60, 3, true);
  loop.graph.nodes[0].fixed = true;
  loop.graph.nodes[30].fixed = true;
  const PoseGraphProblem input = loop.graph;
  std::atomic<bool> abort{true};
  const PoseGraphSummary aborted =
      PoseGraphOptimizer(PoseGraphOptions()).Solve(&loop.graph, &abort);
  EXPECT_EQ(aborted.termination, SolveTermination::kAborted);
  EXPECT_FALSE(aborted.usable);
  for (std::size_t i = 0; i < input.nodes.size(); ++i) {
    EXPECT_TRUE(loop.graph.nodes[i].T_w_c.matrix() == input.nodes[i].T_w_c.matrix());
  }
  abort = false;
  const PoseGraphSummary s = PoseGraphOptimizer(PoseGraphOptions()).Solve(&loop.graph, &abort);
  ASSERT_TRUE(s.usable);
  EXPECT_EQ(s.nodes_fixed, 2);
  EXPECT_TRUE(loop.graph.nodes[30].T_w_c.matrix() == input.nodes[30].T_w_c.matrix());
  EXPECT_FALSE(loop.graph.nodes[59].T_w_c.matrix() == input.nodes[59].T_w_c.matrix());
}

TEST(OptimizationPoseGraph, BadInputIsRejected) {
  PoseGraphOptions o;
  o.max_iterations = 0;
  EXPECT_NE(
      test::InputErrorMessage([&] { PoseGraphOptimizer{o}; }).find("pose_graph.max_iterations"),
      std::string::npos);
  PoseGraphProblem g;
  g.nodes = {{KeyframeId(0), Pose::Identity(), false}, {KeyframeId(1), Pose::Identity(), false}};
  g.edges = {{KeyframeId(0), KeyframeId(1), Pose::Identity(), -Matrix6d::Identity()}};
  EXPECT_NE(test::InputErrorMessage([&] {
              PoseGraphOptimizer(PoseGraphOptions()).Solve(&g);
            }).find("not positive definite"),
            std::string::npos);
  g.edges = {{KeyframeId(0), KeyframeId(7), Pose::Identity(), Matrix6d::Identity()}};
  const PoseGraphSummary s = PoseGraphOptimizer(PoseGraphOptions()).Solve(&g);
  EXPECT_EQ(s.edges_skipped, 1);
  EXPECT_EQ(s.termination, SolveTermination::kNotRun);
}

}  // namespace
}  // namespace dg::optimization
