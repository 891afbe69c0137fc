#include "optimization/reprojection_cost.h"

#include <ceres/autodiff_cost_function.h>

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
