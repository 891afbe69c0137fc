#pragma once
// Reprojection costs of the motion-only pose refinement (issue 5). The pose is a 6-vector
// x = (omega, rho), a left perturbation of the initial world-to-camera transform:
//   p_c = Exp(omega) * p_c0 + rho,  p_c0 = T_c_w0 * p_w,
// so x = 0 is the initial pose and Exp is exact (Rodrigues, ceres::AngleAxisRotatePoint).
// Stereo residual (ORB-SLAM2's stereo error, ALGORITHMS.md §1 for the rig):
//   r = ( u_l - (fx x/z + cx),  v - (fy y/z + cy),  u_r - (fx (x - B)/z + cx) ) / sigma
// with the right camera at +B along x (docs/frames.md). Mono residual: the first two rows.
// Header-only so that tests compare autodiff against numeric Jacobians on the same functor.

#include <ceres/rotation.h>

#include <Eigen/Core>

namespace dg::tracking {

struct PinholeParams {
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
  double baseline_m = 0.0;  ///< real or virtual (RGB-D) baseline, metres
};

/// Transforms p_c0 by the perturbation x (6 values). Returns false when the point is not in front.
template <typename T>
bool PerturbPoint(const T* x, const Eigen::Vector3d& p_c0, T* q) {
  const T p[3] = {T(p_c0.x()), T(p_c0.y()), T(p_c0.z())};
  ceres::AngleAxisRotatePoint(x, p, q);
  q[0] += x[3];
  q[1] += x[4];
  q[2] += x[5];
  return q[2] > T(1e-6);
}

struct StereoReprojectionCost {
  StereoReprojectionCost(const Eigen::Vector3d& p_c0, double u_left, double v, double u_right,
                         const PinholeParams& cam, double inv_sigma)
      : p_c0_(p_c0), u_l_(u_left), v_(v), u_r_(u_right), cam_(cam), inv_sigma_(inv_sigma) {}

  template <typename T>
  bool operator()(const T* x, T* r) const {
    T q[3];
    if (!PerturbPoint(x, p_c0_, q)) return false;
    const T inv_z = T(1.0) / q[2];
    r[0] = (T(u_l_) - (T(cam_.fx) * q[0] * inv_z + T(cam_.cx))) * T(inv_sigma_);
    r[1] = (T(v_) - (T(cam_.fy) * q[1] * inv_z + T(cam_.cy))) * T(inv_sigma_);
    r[2] =
        (T(u_r_) - (T(cam_.fx) * (q[0] - T(cam_.baseline_m)) * inv_z + T(cam_.cx))) * T(inv_sigma_);
    return true;
  }

 private:
  Eigen::Vector3d p_c0_;
  double u_l_, v_, u_r_;
  PinholeParams cam_;
  double inv_sigma_;
};

struct MonoReprojectionCost {
  MonoReprojectionCost(const Eigen::Vector3d& p_c0, double u, double v, const PinholeParams& cam,
                       double inv_sigma)
      : p_c0_(p_c0), u_(u), v_(v), cam_(cam), inv_sigma_(inv_sigma) {}

  template <typename T>
  bool operator()(const T* x, T* r) const {
    T q[3];
    if (!PerturbPoint(x, p_c0_, q)) return false;
    const T inv_z = T(1.0) / q[2];
    r[0] = (T(u_) - (T(cam_.fx) * q[0] * inv_z + T(cam_.cx))) * T(inv_sigma_);
    r[1] = (T(v_) - (T(cam_.fy) * q[1] * inv_z + T(cam_.cy))) * T(inv_sigma_);
    return true;
  }

 private:
  Eigen::Vector3d p_c0_;
  double u_, v_;
  PinholeParams cam_;
  double inv_sigma_;
};

}  // namespace dg::tracking
