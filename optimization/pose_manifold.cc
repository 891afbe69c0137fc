#include "optimization/pose_manifold.h"

#include <ceres/autodiff_manifold.h>

#include <Eigen/Geometry>

namespace dg::optimization {

ceres::Manifold* NewPoseManifold() {
  return new ceres::AutoDiffManifold<PoseManifoldFunctor, 7, 6>();
}

void PoseToParams(const Pose& T, double* p) {
  const Eigen::Quaterniond q(T.linear());
  p[0] = q.w();
  p[1] = q.x();
  p[2] = q.y();
  p[3] = q.z();
  p[4] = T.translation().x();
  p[5] = T.translation().y();
  p[6] = T.translation().z();
}

Pose ParamsToPose(const double* p) {
  const Eigen::Quaterniond q = Eigen::Quaterniond(p[0], p[1], p[2], p[3]).normalized();
  Pose T = Pose::Identity();
  T.linear() = q.toRotationMatrix();
  T.translation() = Eigen::Vector3d(p[4], p[5], p[6]);
  return T;
}

Pose BoxPlus(const Pose& X, const Vector6d& xi) {
  double x[7], y[7];
  PoseToParams(X, x);
  PoseManifoldFunctor().Plus(x, xi.data(), y);
  return ParamsToPose(y);
}

Vector6d BoxMinus(const Pose& Y, const Pose& X) {
  double x[7], y[7];
  PoseToParams(X, x);
  PoseToParams(Y, y);
  Vector6d d;
  PoseManifoldFunctor().Minus(y, x, d.data());
  return d;
}

}  // namespace dg::optimization
