// Pose estimation against ground truth: P3P RANSAC + Ceres refinement recover a known pose from
// synthetic stereo correspondences with outliers; the autodiff Jacobian of the stereo
// reprojection cost equals a numeric one; the Ceres covariance matches the Monte-Carlo spread.

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <random>

#include "tracking/pose_estimation.h"
#include "tracking/stereo_cost.h"

namespace dg::tracking {
namespace {

PinholeParams Cam() { return {718.856, 718.856, 620.0, 188.0, 0.537}; }

Pose TruePose() {
  Pose T = Pose::Identity();
  T.linear() = (Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(-0.05, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(1.5, -0.2, 4.0);
  return T;
}

// Points in front of the true camera, observed with pixel noise; a share are outliers.
std::vector<PoseCorrespondence> MakeCorrespondences(const Pose& T_w_c, int n, double outliers,
                                                    double noise_px, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uu(0, 1241), uv(0, 376), uz(3, 30), u01(0, 1);
  std::normal_distribution<double> noise(0.0, noise_px);
  const PinholeParams c = Cam();
  std::vector<PoseCorrespondence> out;
  for (int i = 0; i < n; ++i) {
    const double u = uu(rng), v = uv(rng), z = uz(rng);
    const Eigen::Vector3d p_c((u - c.cx) / c.fx * z, (v - c.cy) / c.fy * z, z);
    PoseCorrespondence k;
    k.p_w = T_w_c * p_c;
    k.u = u + noise(rng);
    k.v = v + noise(rng);
    k.u_right = u - c.fx * c.baseline_m / z + noise(rng);
    if (i % 5 == 4) k.u_right = NAN;  // some mono observations
    k.sigma_px = 1.0;
    if (u01(rng) < outliers) {
      k.u = uu(rng);
      k.v = uv(rng);
    }
    out.push_back(k);
  }
  return out;
}

double PositionError(const Pose& a, const Pose& b) {
  return (a.translation() - b.translation()).norm();
}
double AngleErrorRad(const Pose& a, const Pose& b) { return RotationAngleRad(a.inverse() * b); }

TEST(TrackingPose, RansacAndRefinementRecoverAKnownPoseWithOutliers) {
  const Pose T = TruePose();
  const auto c = MakeCorrespondences(T, 400, 0.35, 0.5, 1);
  RansacOptions ro;
  const RansacResult rr = EstimatePoseRansac(c, Cam(), ro);
  ASSERT_TRUE(rr.ok);
  EXPECT_LT(PositionError(rr.T_w_c, T), 0.1);
  EXPECT_LT(AngleErrorRad(rr.T_w_c, T), 0.01);
  std::vector<char> use(c.size(), 0);
  for (int i : rr.inliers) use[static_cast<std::size_t>(i)] = 1;
  const PoseRefineResult r = RefinePose(c, Cam(), rr.T_w_c, PoseRefineOptions(), &use);
  ASSERT_TRUE(r.ok);
  EXPECT_LT(PositionError(r.T_w_c, T), 0.01);  // metres, points at 3-30 m, 0.5 px noise
  EXPECT_LT(AngleErrorRad(r.T_w_c, T), 5e-4);
  EXPECT_GT(r.num_inliers, 0.55 * c.size());
  EXPECT_LT(r.num_inliers, 0.70 * c.size());
  ASSERT_TRUE(r.covariance_ok);
  // Symmetric positive definite.
  EXPECT_LT((r.covariance - r.covariance.transpose()).norm(), 1e-12);
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Matrix6d>(r.covariance).eigenvalues().minCoeff(), 0.0);
}

TEST(TrackingPose, RefinementConvergesFromAPerturbedPrior) {
  const Pose T = TruePose();
  const auto c = MakeCorrespondences(T, 200, 0.0, 0.3, 2);
  Pose prior = T;
  prior.translation() += Eigen::Vector3d(0.3, -0.1, 0.5);
  prior.linear() = prior.linear() * Eigen::AngleAxisd(0.03, Eigen::Vector3d::UnitZ());
  const PoseRefineResult r = RefinePose(c, Cam(), prior, PoseRefineOptions());
  ASSERT_TRUE(r.ok);
  EXPECT_LT(PositionError(r.T_w_c, T), 0.01);
  EXPECT_LT(AngleErrorRad(r.T_w_c, T), 5e-4);
}

TEST(TrackingPose, CovarianceMatchesTheMonteCarloSpread) {
  // Noise sigma_px = 1 as declared: the reported covariance should predict the spread of xi.
  const Pose T = TruePose();
  PoseRefineOptions o;
  std::vector<Eigen::Matrix<double, 6, 1>> xis;
  Matrix6d reported = Matrix6d::Zero();
  const int trials = 60;
  for (int t = 0; t < trials; ++t) {
    const auto c = MakeCorrespondences(T, 150, 0.0, 1.0, 100 + t);
    const PoseRefineResult r = RefinePose(c, Cam(), T, o);
    ASSERT_TRUE(r.ok && r.covariance_ok);
    // xi with T_true = T_est * Exp(xi), first order.
    const Pose d = r.T_w_c.inverse() * T;
    const Eigen::AngleAxisd aa(d.linear());
    Eigen::Matrix<double, 6, 1> xi;
    xi << aa.angle() * aa.axis(), d.translation();
    xis.push_back(xi);
    reported += r.covariance / trials;
  }
  Matrix6d empirical = Matrix6d::Zero();
  for (const auto& xi : xis) empirical += xi * xi.transpose() / trials;
  for (int k = 0; k < 6; ++k) {
    const double ratio = std::sqrt(empirical(k, k) / reported(k, k));
    EXPECT_GT(ratio, 0.65) << "axis " << k;
    EXPECT_LT(ratio, 1.5) << "axis " << k;
  }
}

TEST(TrackingPose, StereoCostAutodiffMatchesNumericJacobian) {
  const PinholeParams cam = Cam();
  const Eigen::Vector3d p_c0(1.2, -0.4, 7.5);
  auto* functor = new StereoReprojectionCost(p_c0, 700.0, 150.0, 640.0, cam, 0.8);
  ceres::AutoDiffCostFunction<StereoReprojectionCost, 3, 6> autodiff(functor);
  ceres::NumericDiffCostFunction<StereoReprojectionCost, ceres::CENTRAL, 3, 6> numeric(
      new StereoReprojectionCost(p_c0, 700.0, 150.0, 640.0, cam, 0.8));
  for (const std::array<double, 6>& x0 :
       {std::array<double, 6>{0, 0, 0, 0, 0, 0},
        std::array<double, 6>{0.05, -0.1, 0.02, 0.3, -0.2, 0.5}}) {
    const double* params[1] = {x0.data()};
    double ra[3], rn[3], ja[18], jn[18];
    double* jac_a[1] = {ja};
    double* jac_n[1] = {jn};
    ASSERT_TRUE(autodiff.Evaluate(params, ra, jac_a));
    ASSERT_TRUE(numeric.Evaluate(params, rn, jac_n));
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(ra[i], rn[i], 1e-12);
    for (int i = 0; i < 18; ++i)
      EXPECT_NEAR(ja[i], jn[i], 1e-5 * std::max(1.0, std::abs(ja[i]))) << i;
  }
  // At x = 0 the translation Jacobian is the analytic one: d r_u / d t_x = -fx / z * inv_sigma.
  const double x0[6] = {0, 0, 0, 0, 0, 0};
  const double* params[1] = {x0};
  double r[3], j[18];
  double* jac[1] = {j};
  ASSERT_TRUE(autodiff.Evaluate(params, r, jac));
  EXPECT_NEAR(j[0 * 6 + 3], -cam.fx / p_c0.z() * 0.8, 1e-9);
  EXPECT_NEAR(j[0 * 6 + 5], cam.fx * p_c0.x() / (p_c0.z() * p_c0.z()) * 0.8, 1e-9);
  EXPECT_NEAR(j[2 * 6 + 5], cam.fx * (p_c0.x() - cam.baseline_m) / (p_c0.z() * p_c0.z()) * 0.8,
              1e-9);
}

TEST(TrackingPose, TooFewCorrespondencesFailWithoutThrowing) {
  const auto c = MakeCorrespondences(TruePose(), 5, 0.0, 0.5, 3);
  EXPECT_FALSE(EstimatePoseRansac(c, Cam(), RansacOptions()).ok);
  EXPECT_FALSE(RefinePose({}, Cam(), Pose::Identity(), PoseRefineOptions()).ok);
}

}  // namespace
}  // namespace dg::tracking
