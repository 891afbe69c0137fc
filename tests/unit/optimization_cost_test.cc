// Cost functors and the pose manifold of dg::optimization against numeric differentiation and
// closed-form values: autodiff Jacobians of the stereo / mono reprojection costs and of the
// relative-pose cost equal central differences; the pose manifold satisfies Ceres' manifold
// invariants (ceres/manifold_test_utils.h) and matches T Exp(xi) to first order; the motion-only
// costs the tracker uses give the same residual as the bundle-adjustment costs (one residual
// definition).

#include <ceres/autodiff_cost_function.h>
#include <ceres/manifold_test_utils.h>
#include <ceres/numeric_diff_cost_function.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <memory>
#include <random>

#include "optimization/pose_graph.h"
#include "optimization/pose_manifold.h"
#include "optimization/reprojection_cost.h"

namespace dg::optimization {
namespace {

PinholeParams Cam() { return {718.856, 718.856, 620.5, 187.5, 0.537}; }

Pose SomePose(double a) {
  Pose T = Pose::Identity();
  T.linear() = (Eigen::AngleAxisd(0.4 * a, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(-0.1 * a, Eigen::Vector3d::UnitX()) *
                Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitZ()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(1.5 * a, -0.2, 4.0 + a);
  return T;
}

// Evaluates `cost` at `blocks` and returns the residuals and the Jacobians (row-major).
struct Eval {
  std::vector<double> r;
  std::vector<std::vector<double>> J;
};
Eval Evaluate(const ceres::CostFunction& cost, const std::vector<const double*>& blocks) {
  Eval e;
  e.r.resize(static_cast<std::size_t>(cost.num_residuals()));
  std::vector<double*> jac;
  for (std::size_t b = 0; b < blocks.size(); ++b) {
    e.J.emplace_back(
        static_cast<std::size_t>(cost.num_residuals() * cost.parameter_block_sizes()[b]));
  }
  for (auto& j : e.J) jac.push_back(j.data());
  EXPECT_TRUE(cost.Evaluate(blocks.data(), e.r.data(), jac.data()));
  return e;
}

void ExpectSameJacobians(const Eval& a, const Eval& b, double tol) {
  ASSERT_EQ(a.r.size(), b.r.size());
  for (std::size_t i = 0; i < a.r.size(); ++i) EXPECT_NEAR(a.r[i], b.r[i], 1e-9);
  double max_abs = 0.0, max_diff = 0.0;
  for (std::size_t k = 0; k < a.J.size(); ++k) {
    for (std::size_t i = 0; i < a.J[k].size(); ++i) {
      max_abs = std::max(max_abs, std::abs(a.J[k][i]));
      max_diff = std::max(max_diff, std::abs(a.J[k][i] - b.J[k][i]));
    }
  }
  EXPECT_GT(max_abs, 1.0);  // not a degenerate zero Jacobian
  EXPECT_LT(max_diff, tol * max_abs) << "max |J_auto - J_numeric| " << max_diff;
}

TEST(OptimizationCost, StereoAutodiffEqualsNumericAndVanishesAtTheProjection) {
  const PinholeParams cam = Cam();
  const Pose T_w_c = SomePose(0.7);
  const Eigen::Vector3d p_c(1.2, -0.4, 9.0);
  const Eigen::Vector3d p_w = T_w_c * p_c;
  const double u = cam.fx * p_c.x() / p_c.z() + cam.cx, v = cam.fy * p_c.y() / p_c.z() + cam.cy;
  const double u_r = u - cam.fx * cam.baseline_m / p_c.z();
  double pose[7];
  PoseToParams(T_w_c, pose);
  // At the true projection the residual is zero.
  const std::unique_ptr<ceres::CostFunction> exact(
      StereoReprojectionCost::Create(u, v, u_r, cam, 0.8));
  const Eval e0 = Evaluate(*exact, {pose, p_w.data()});
  for (double r : e0.r) EXPECT_NEAR(r, 0.0, 1e-9);
  // Off the projection: autodiff (Create) vs central differences of the same functor.
  const std::unique_ptr<ceres::CostFunction> autodiff(
      StereoReprojectionCost::Create(u + 3.0, v - 2.0, u_r + 1.0, cam, 0.8));
  ceres::NumericDiffCostFunction<StereoReprojectionCost, ceres::CENTRAL, 3, 7, 3> numeric(
      new StereoReprojectionCost(u + 3.0, v - 2.0, u_r + 1.0, cam, 0.8));
  const Eval a = Evaluate(*autodiff, {pose, p_w.data()});
  EXPECT_NEAR(a.r[0], 3.0 * 0.8, 1e-9);
  EXPECT_NEAR(a.r[1], -2.0 * 0.8, 1e-9);
  EXPECT_NEAR(a.r[2], 1.0 * 0.8, 1e-9);
  ExpectSameJacobians(a, Evaluate(numeric, {pose, p_w.data()}), 1e-6);
}

TEST(OptimizationCost, MonoAutodiffEqualsNumeric) {
  const PinholeParams cam = Cam();
  const Pose T_w_c = SomePose(-0.3);
  const Eigen::Vector3d p_w = T_w_c * Eigen::Vector3d(-2.0, 0.7, 14.0);
  double pose[7];
  PoseToParams(T_w_c, pose);
  const std::unique_ptr<ceres::CostFunction> autodiff(
      MonoReprojectionCost::Create(500.0, 210.0, cam, 1.0));
  ceres::NumericDiffCostFunction<MonoReprojectionCost, ceres::CENTRAL, 2, 7, 3> numeric(
      new MonoReprojectionCost(500.0, 210.0, cam, 1.0));
  ExpectSameJacobians(Evaluate(*autodiff, {pose, p_w.data()}),
                      Evaluate(numeric, {pose, p_w.data()}), 1e-6);
}

// The hand-written Jacobians equal autodiff in the tangent space (J_ambient * PlusJacobian, what
// the solver uses) and in the point block; the residuals are identical.
TEST(OptimizationCost, AnalyticJacobiansEqualAutodiffOnTheManifold) {
  const PinholeParams cam = Cam();
  std::unique_ptr<ceres::Manifold> manifold(NewPoseManifold());
  for (int trial = 0; trial < 4; ++trial) {
    const Pose T_w_c = SomePose(0.4 * trial - 0.6);
    const Eigen::Vector3d p_w =
        T_w_c * Eigen::Vector3d(1.0 - trial, 0.3 * trial - 0.5, 6.0 + 4 * trial);
    double pose[7];
    PoseToParams(T_w_c, pose);
    Eigen::Matrix<double, 7, 6, Eigen::RowMajor> plus_jacobian;
    ASSERT_TRUE(manifold->PlusJacobian(pose, plus_jacobian.data()));
    for (bool stereo : {true, false}) {
      const std::unique_ptr<ceres::CostFunction> autodiff(
          stereo ? StereoReprojectionCost::Create(650.0, 170.0, 610.0, cam, 0.7)
                 : MonoReprojectionCost::Create(650.0, 170.0, cam, 0.7));
      const std::unique_ptr<ceres::CostFunction> analytic(
          stereo ? StereoReprojectionCost::CreateAnalytic(650.0, 170.0, 610.0, cam, 0.7)
                 : MonoReprojectionCost::CreateAnalytic(650.0, 170.0, cam, 0.7));
      ASSERT_EQ(autodiff->num_residuals(), analytic->num_residuals());
      const Eval a = Evaluate(*autodiff, {pose, p_w.data()});
      const Eval b = Evaluate(*analytic, {pose, p_w.data()});
      const int rows = autodiff->num_residuals();
      for (int i = 0; i < rows; ++i) {
        EXPECT_NEAR(a.r[static_cast<std::size_t>(i)], b.r[static_cast<std::size_t>(i)], 1e-12);
      }
      using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
      const RowMat Ja = Eigen::Map<const RowMat>(a.J[0].data(), rows, 7) * plus_jacobian;
      const RowMat Jb = Eigen::Map<const RowMat>(b.J[0].data(), rows, 7) * plus_jacobian;
      EXPECT_LT((Ja - Jb).cwiseAbs().maxCoeff(), 1e-9 * Ja.cwiseAbs().maxCoeff())
          << "pose block, trial " << trial << (stereo ? " stereo" : " mono");
      const RowMat Pa = Eigen::Map<const RowMat>(a.J[1].data(), rows, 3);
      const RowMat Pb = Eigen::Map<const RowMat>(b.J[1].data(), rows, 3);
      EXPECT_LT((Pa - Pb).cwiseAbs().maxCoeff(), 1e-9 * Pa.cwiseAbs().maxCoeff()) << "point block";
    }
  }
}

TEST(OptimizationCost, PointBehindTheCameraFailsTheResidual) {
  const PinholeParams cam = Cam();
  double pose[7];
  PoseToParams(Pose::Identity(), pose);
  const double p_w[3] = {0.0, 0.0, -2.0};
  double r[3];
  EXPECT_FALSE(StereoReprojectionCost(600, 180, 590, cam, 1.0)(pose, p_w, r));
  EXPECT_FALSE(MonoReprojectionCost(600, 180, cam, 1.0)(pose, p_w, r));
}

TEST(OptimizationCost, MotionOnlyCostsGiveTheBundleAdjustmentResidual) {
  // The tracker's motion-only cost at x = 0 and the BA cost at the same pose: same residual.
  const PinholeParams cam = Cam();
  const Pose T_w_c = SomePose(1.1);
  const Eigen::Vector3d p_w = T_w_c * Eigen::Vector3d(0.5, 0.3, 7.0);
  const Eigen::Vector3d p_c0 = T_w_c.inverse() * p_w;
  double pose[7];
  PoseToParams(T_w_c, pose);
  const double x[6] = {0, 0, 0, 0, 0, 0};
  double r_ba[3], r_mo[3];
  ASSERT_TRUE(StereoReprojectionCost(640.0, 200.0, 600.0, cam, 0.5)(pose, p_w.data(), r_ba));
  ASSERT_TRUE(MotionOnlyStereoCost(p_c0, 640.0, 200.0, 600.0, cam, 0.5)(x, r_mo));
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(r_ba[i], r_mo[i], 1e-9);
  ASSERT_TRUE(MonoReprojectionCost(640.0, 200.0, cam, 0.5)(pose, p_w.data(), r_ba));
  ASSERT_TRUE(MotionOnlyMonoCost(p_c0, 640.0, 200.0, cam, 0.5)(x, r_mo));
  for (int i = 0; i < 2; ++i) EXPECT_NEAR(r_ba[i], r_mo[i], 1e-9);
  // Motion-only autodiff vs numeric (the Jacobian the tracker's refinement uses).
  const std::unique_ptr<ceres::CostFunction> autodiff(
      MotionOnlyStereoCost::Create(p_c0, 700.0, 150.0, 640.0, cam, 0.8));
  ceres::NumericDiffCostFunction<MotionOnlyStereoCost, ceres::CENTRAL, 3, 6> numeric(
      new MotionOnlyStereoCost(p_c0, 700.0, 150.0, 640.0, cam, 0.8));
  const double x1[6] = {0.01, -0.02, 0.005, 0.1, -0.05, 0.2};
  ExpectSameJacobians(Evaluate(*autodiff, {x1}), Evaluate(numeric, {x1}), 1e-6);
}

TEST(OptimizationCost, PoseManifoldInvariantsAndFirstOrderExp) {
  std::unique_ptr<ceres::Manifold> manifold(NewPoseManifold());
  ASSERT_EQ(manifold->AmbientSize(), 7);
  ASSERT_EQ(manifold->TangentSize(), 6);
  std::mt19937 rng(3);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (int trial = 0; trial < 5; ++trial) {
    double x[7];
    PoseToParams(SomePose(0.3 * trial - 0.5), x);
    Vector6d y_tangent;
    for (int i = 0; i < 6; ++i) y_tangent[i] = 0.3 * n01(rng);
    double y[7];
    manifold->Plus(x, y_tangent.data(), y);
    const Eigen::VectorXd xv = Eigen::Map<const Eigen::VectorXd>(x, 7);
    const Eigen::VectorXd yv = Eigen::Map<const Eigen::VectorXd>(y, 7);
    const Eigen::VectorXd delta = y_tangent, zero = Eigen::VectorXd::Zero(6);
    const double tol = 1e-9;
    EXPECT_THAT(*manifold, ceres::XPlusZeroIsXAt(xv, tol));
    EXPECT_THAT(*manifold, ceres::XMinusXIsZeroAt(xv, tol));
    EXPECT_THAT(*manifold, ceres::MinusPlusIsIdentityAt(xv, delta, tol));
    EXPECT_THAT(*manifold, ceres::MinusPlusIsIdentityAt(xv, zero, tol));
    EXPECT_THAT(*manifold, ceres::PlusMinusIsIdentityAt(xv, xv, tol));
    EXPECT_THAT(*manifold, ceres::PlusMinusIsIdentityAt(xv, yv, tol));
    EXPECT_THAT(*manifold, ceres::HasCorrectPlusJacobianAt(xv, tol));
    EXPECT_THAT(*manifold, ceres::HasCorrectMinusJacobianAt(xv, tol));
    EXPECT_THAT(*manifold, ceres::MinusPlusJacobianIsIdentityAt(xv, tol));
    EXPECT_THAT(*manifold, ceres::HasCorrectRightMultiplyByPlusJacobianAt(xv, tol));
  }
  // X ⊞ xi agrees with X Exp(xi) on SE(3) to first order; ⊟ inverts ⊞.
  const Pose X = SomePose(0.9);
  Vector6d xi;
  xi << 1e-3, -2e-3, 5e-4, 2e-3, 1e-3, -3e-3;
  const Pose Y = BoxPlus(X, xi);
  Pose exp_xi = Pose::Identity();
  exp_xi.linear() = Eigen::AngleAxisd(xi.head<3>().norm(), xi.head<3>().normalized()).matrix();
  exp_xi.translation() = xi.tail<3>();
  const Pose Y_se3 = X * exp_xi;
  EXPECT_LT((Y.linear() - Y_se3.linear()).norm(), 1e-12);
  EXPECT_LT((Y.translation() - Y_se3.translation()).norm(), 1e-5);  // O(|xi|^2)
  EXPECT_LT((BoxMinus(Y, X) - xi).norm(), 1e-12);
}

TEST(OptimizationCost, RelativePoseAutodiffEqualsNumericAndErrorIsTheTangent) {
  const Pose T_w_i = SomePose(0.2), T_w_j = SomePose(0.8);
  const Pose T_i_j = T_w_i.inverse() * T_w_j;
  Matrix6d sqrt_info = Matrix6d::Identity();
  sqrt_info.diagonal() << 100, 100, 100, 20, 20, 20;
  sqrt_info(0, 4) = 3.0;  // a correlated (upper-triangular) square-root information
  double pi[7], pj[7];
  PoseToParams(T_w_i, pi);
  PoseToParams(T_w_j, pj);
  // Consistent measurement: zero residual.
  const std::unique_ptr<ceres::CostFunction> exact(RelativePoseCost::Create(T_i_j, sqrt_info));
  for (double r : Evaluate(*exact, {pi, pj}).r) EXPECT_NEAR(r, 0.0, 1e-9);
  // T_w_j = T_w_i T_i_j (Exp omega, rho): the whitened error is sqrt_info (omega, rho) exactly.
  Vector6d xi;
  xi << 0.02, -0.01, 0.03, 0.1, -0.2, 0.05;
  Pose err_pose = Pose::Identity();
  err_pose.linear() = Eigen::AngleAxisd(xi.head<3>().norm(), xi.head<3>().normalized()).matrix();
  err_pose.translation() = xi.tail<3>();
  double pj2[7];
  PoseToParams(T_w_i * T_i_j * err_pose, pj2);
  const Eval e = Evaluate(*exact, {pi, pj2});
  const Vector6d expected = sqrt_info * xi;
  for (int a = 0; a < 6; ++a) EXPECT_NEAR(e.r[static_cast<std::size_t>(a)], expected[a], 1e-9);
  ceres::NumericDiffCostFunction<RelativePoseCost, ceres::CENTRAL, 6, 7, 7> numeric(
      new RelativePoseCost(T_i_j, sqrt_info));
  ExpectSameJacobians(Evaluate(*exact, {pi, pj2}), Evaluate(numeric, {pi, pj2}), 1e-6);
}

}  // namespace
}  // namespace dg::optimization
