#pragma once
// The pose parameter block of bundle adjustment and the pose graph: T_w_c stored as 7 doubles
// (qw, qx, qy, qz, tx, ty, tz) (Ceres' w-first quaternion order, ceres/rotation.h), with the
// tangent xi = (omega, rho) (rotation rad, translation m) of a right perturbation in the camera
// frame, the convention of the tracker's covariance (docs/tracking.md):
//   T ⊞ xi = (R Exp(omega), t + R rho)        (to first order T Exp(xi) on SE(3))
//   Y ⊟ X  = (Log(R_X^T R_Y), R_X^T (t_Y - t_X))
// so Covariance blocks in the tangent space are covariances of xi in T_true = T_est ⊞ xi.

#include <ceres/rotation.h>

#include <Eigen/Core>

#include "core/pose.h"

namespace ceres {
class Manifold;
}

namespace dg::optimization {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

/// Plus / Minus for ceres::AutoDiffManifold<PoseManifoldFunctor, 7, 6>.
struct PoseManifoldFunctor {
  template <typename T>
  bool Plus(const T* x, const T* delta, T* x_plus_delta) const {
    T dq[4];
    ceres::AngleAxisToQuaternion(delta, dq);  // first order at delta = 0: correct derivative
    ceres::QuaternionProduct(x, dq, x_plus_delta);
    T dt[3];
    ceres::UnitQuaternionRotatePoint(x, delta + 3, dt);
    for (int i = 0; i < 3; ++i) x_plus_delta[4 + i] = x[4 + i] + dt[i];
    return true;
  }

  template <typename T>
  bool Minus(const T* y, const T* x, T* y_minus_x) const {
    const T x_inv[4] = {x[0], -x[1], -x[2], -x[3]};
    T dq[4];
    ceres::QuaternionProduct(x_inv, y, dq);
    ceres::QuaternionToAngleAxis(dq, y_minus_x);
    const T d[3] = {y[4] - x[4], y[5] - x[5], y[6] - x[6]};
    ceres::UnitQuaternionRotatePoint(x_inv, d, y_minus_x + 3);
    return true;
  }
};

/// A new AutoDiffManifold over PoseManifoldFunctor; the caller (or a ceres::Problem) owns it.
ceres::Manifold* NewPoseManifold();

/// T_w_c -> (qw, qx, qy, qz, tx, ty, tz).
void PoseToParams(const Pose& T, double* params7);
/// (qw, qx, qy, qz, tx, ty, tz) -> T (the quaternion is normalised).
Pose ParamsToPose(const double* params7);

/// X ⊞ xi and Y ⊟ X of the pose manifold, on Eigen poses.
Pose BoxPlus(const Pose& X, const Vector6d& xi);
Vector6d BoxMinus(const Pose& Y, const Pose& X);

}  // namespace dg::optimization
