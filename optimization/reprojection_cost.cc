#include "optimization/reprojection_cost.h"

#include <ceres/autodiff_cost_function.h>
#include <ceres/sized_cost_function.h>

#include <Eigen/Geometry>

namespace dg::optimization {

ceres::CostFunction* StereoReprojectionCost::Create(double u_left, double v, double u_right,
                                                    const PinholeParams& cam, double inv_sigma) {
  return new ceres::AutoDiffCostFunction<StereoReprojectionCost, 3, 7, 3>(
      new StereoReprojectionCost(u_left, v, u_right, cam, inv_sigma));
}

ceres::CostFunction* MonoReprojectionCost::Create(double u, double v, const PinholeParams& cam,
                                                  double inv_sigma) {
  return new ceres::AutoDiffCostFunction<MonoReprojectionCost, 2, 7, 3>(
      new MonoReprojectionCost(u, v, cam, inv_sigma));
}

namespace {

// Hand-written Jacobians of the BA costs (the same residual as the functors). With
// p_c = R(q)^T d, d = p_w - t, q = (w, v) unit: p_c = d - 2w (v x d) + 2 v x (v x d), so
//   dp_c/dw = -2 (v x d),  dp_c/dv = 2w [d]x + 2 ((v.d) I + v d^T - 2 d v^T),
//   dp_c/dt = -R^T,        dp_c/dp_w = R^T.
// Off the unit sphere this polynomial differs from ceres::UnitQuaternionRotatePoint's, so the
// ambient Jacobians agree with autodiff only along the sphere (the manifold's tangent), which
// is what the solver uses (tests compare J * PlusJacobian).
template <int kRows>
class AnalyticReprojectionCost : public ceres::SizedCostFunction<kRows, 7, 3> {
 public:
  AnalyticReprojectionCost(double u_left, double v, double u_right, const PinholeParams& cam,
                           double inv_sigma)
      : u_l_(u_left), v_(v), u_r_(u_right), cam_(cam), s_(inv_sigma) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const double* pose = parameters[0];
    const double* p_w = parameters[1];
    double p_c[3];
    WorldToCamera(pose, p_w, p_c);
    if constexpr (kRows == 3) {
      if (!StereoResidual(p_c, u_l_, v_, u_r_, cam_, s_, residuals)) return false;
    } else {
      if (!MonoResidual(p_c, u_l_, v_, cam_, s_, residuals)) return false;
    }
    if (jacobians == nullptr || (jacobians[0] == nullptr && jacobians[1] == nullptr)) return true;
    const double inv_z = 1.0 / p_c[2];
    // dr/dp_c (kRows x 3).
    Eigen::Matrix<double, kRows, 3> J_p;
    J_p.setZero();
    J_p(0, 0) = -cam_.fx * s_ * inv_z;
    J_p(0, 2) = cam_.fx * s_ * p_c[0] * inv_z * inv_z;
    J_p(1, 1) = -cam_.fy * s_ * inv_z;
    J_p(1, 2) = cam_.fy * s_ * p_c[1] * inv_z * inv_z;
    if constexpr (kRows == 3) {
      J_p(2, 0) = -cam_.fx * s_ * inv_z;
      J_p(2, 2) = cam_.fx * s_ * (p_c[0] - cam_.baseline_m) * inv_z * inv_z;
    }
    const Eigen::Quaterniond q(pose[0], pose[1], pose[2], pose[3]);
    const Eigen::Matrix3d R_t = q.toRotationMatrix().transpose();
    if (jacobians[0] != nullptr) {
      const double w = pose[0];
      const Eigen::Vector3d v(pose[1], pose[2], pose[3]);
      const Eigen::Vector3d d(p_w[0] - pose[4], p_w[1] - pose[5], p_w[2] - pose[6]);
      Eigen::Matrix3d d_cross;
      d_cross << 0, -d.z(), d.y(), d.z(), 0, -d.x(), -d.y(), d.x(), 0;
      Eigen::Matrix<double, 3, 7> dp;
      dp.col(0) = -2.0 * v.cross(d);
      dp.block<3, 3>(0, 1) =
          2.0 * w * d_cross + 2.0 * (v.dot(d) * Eigen::Matrix3d::Identity() + v * d.transpose() -
                                     2.0 * d * v.transpose());
      dp.block<3, 3>(0, 4) = -R_t;
      Eigen::Map<Eigen::Matrix<double, kRows, 7, Eigen::RowMajor>> J_pose(jacobians[0]);
      J_pose = J_p * dp;
    }
    if (jacobians[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, kRows, 3, Eigen::RowMajor>> J_point(jacobians[1]);
      J_point = J_p * R_t;
    }
    return true;
  }

 private:
  double u_l_, v_, u_r_;
  PinholeParams cam_;
  double s_;
};

}  // namespace

ceres::CostFunction* StereoReprojectionCost::CreateAnalytic(double u_left, double v, double u_right,
                                                            const PinholeParams& cam,
                                                            double inv_sigma) {
  return new AnalyticReprojectionCost<3>(u_left, v, u_right, cam, inv_sigma);
}

ceres::CostFunction* MonoReprojectionCost::CreateAnalytic(double u, double v,
                                                          const PinholeParams& cam,
                                                          double inv_sigma) {
  return new AnalyticReprojectionCost<2>(u, v, 0.0, cam, inv_sigma);
}

ceres::CostFunction* MotionOnlyStereoCost::Create(const Eigen::Vector3d& p_c0, double u_left,
                                                  double v, double u_right,
                                                  const PinholeParams& cam, double inv_sigma) {
  return new ceres::AutoDiffCostFunction<MotionOnlyStereoCost, 3, 6>(
      new MotionOnlyStereoCost(p_c0, u_left, v, u_right, cam, inv_sigma));
}

ceres::CostFunction* MotionOnlyMonoCost::Create(const Eigen::Vector3d& p_c0, double u, double v,
                                                const PinholeParams& cam, double inv_sigma) {
  return new ceres::AutoDiffCostFunction<MotionOnlyMonoCost, 2, 6>(
      new MotionOnlyMonoCost(p_c0, u, v, cam, inv_sigma));
}

}  // namespace dg::optimization
