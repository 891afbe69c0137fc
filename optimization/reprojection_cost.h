#pragma once
// Reprojection cost functors (issue 6; the motion-only pair moved here from tracking/stereo_cost.h
// so that tracking and bundle adjustment share one definition of the residual).
//
// Stereo residual (ORB-SLAM2's stereo error, ALGORITHMS.md §1 for the rig), of a camera-frame
// point p_c = (x, y, z):
//   r = ( u_l - (fx x/z + cx),  v - (fy y/z + cy),  u_r - (fx (x - B)/z + cx) ) / sigma
// with the right camera at +B along x (docs/frames.md). Mono residual: the first two rows.
//
// Two parameterisations use it:
// - bundle adjustment (StereoReprojectionCost, MonoReprojectionCost): parameter blocks
//   pose[7] = T_w_c as (qw, qx, qy, qz, tx, ty, tz) (optimization/pose_manifold.h) and
//   point[3] = p_w; p_c = R_w_c^T (p_w - t_w_c).
// - motion-only refinement (MotionOnlyStereoCost, MotionOnlyMonoCost, used by the tracker): a
//   6-vector x = (omega, rho), a left perturbation of the initial world-to-camera transform,
//   p_c = Exp(omega) p_c0 + rho, p_c0 = T_c_w0 p_w (Rodrigues, ceres::AngleAxisRotatePoint).
//
// Header-only templates (ceres/rotation.h only) so that tests compare autodiff against numeric
// Jacobians on the same functor; Create() is defined in reprojection_cost.cc so that this header
// does not pull in ceres/autodiff_cost_function.h.

#include <ceres/rotation.h>

#include <Eigen/Core>

namespace ceres {
class CostFunction;
}

namespace dg::optimization {

struct PinholeParams {
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
  double baseline_m = 0.0;  ///< real or virtual (RGB-D) baseline, metres
};

/// Points closer than this (camera z, metres) make a residual fail (Ceres rejects the step).
constexpr double kMinResidualDepthM = 1e-6;

/// Stereo residual of the camera-frame point q (3 rows). False when q is not in front.
template <typename T>
bool StereoResidual(const T* q, double u_left, double v, double u_right, const PinholeParams& cam,
                    double inv_sigma, T* r) {
  if (!(q[2] > T(kMinResidualDepthM))) return false;
  const T inv_z = T(1.0) / q[2];
  r[0] = (T(u_left) - (T(cam.fx) * q[0] * inv_z + T(cam.cx))) * T(inv_sigma);
  r[1] = (T(v) - (T(cam.fy) * q[1] * inv_z + T(cam.cy))) * T(inv_sigma);
  r[2] = (T(u_right) - (T(cam.fx) * (q[0] - T(cam.baseline_m)) * inv_z + T(cam.cx))) * T(inv_sigma);
  return true;
}

/// Mono residual of the camera-frame point q (2 rows). False when q is not in front.
template <typename T>
bool MonoResidual(const T* q, double u, double v, const PinholeParams& cam, double inv_sigma,
                  T* r) {
  if (!(q[2] > T(kMinResidualDepthM))) return false;
  const T inv_z = T(1.0) / q[2];
  r[0] = (T(u) - (T(cam.fx) * q[0] * inv_z + T(cam.cx))) * T(inv_sigma);
  r[1] = (T(v) - (T(cam.fy) * q[1] * inv_z + T(cam.cy))) * T(inv_sigma);
  return true;
}

/// p_c = R_w_c^T (p_w - t_w_c) for pose = (qw, qx, qy, qz, tx, ty, tz) = T_w_c (unit quaternion).
template <typename T>
void WorldToCamera(const T* pose, const T* p_w, T* p_c) {
  const T q_c_w[4] = {pose[0], -pose[1], -pose[2], -pose[3]};
  const T d[3] = {p_w[0] - pose[4], p_w[1] - pose[5], p_w[2] - pose[6]};
  ceres::UnitQuaternionRotatePoint(q_c_w, d, p_c);
}

/// Bundle-adjustment stereo cost: blocks pose[7] (T_w_c), point[3] (p_w); 3 residuals.
struct StereoReprojectionCost {
  StereoReprojectionCost(double u_left, double v, double u_right, const PinholeParams& cam,
                         double inv_sigma)
      : u_l_(u_left), v_(v), u_r_(u_right), cam_(cam), inv_sigma_(inv_sigma) {}

  template <typename T>
  bool operator()(const T* pose, const T* p_w, T* r) const {
    T p_c[3];
    WorldToCamera(pose, p_w, p_c);
    return StereoResidual(p_c, u_l_, v_, u_r_, cam_, inv_sigma_, r);
  }

  /// Autodiff cost function (3 residuals; blocks 7, 3); the caller owns it (or a Problem does).
  static ceres::CostFunction* Create(double u_left, double v, double u_right,
                                     const PinholeParams& cam, double inv_sigma);
  /// The same cost with hand-written Jacobians (reprojection_cost.cc; tested against autodiff).
  static ceres::CostFunction* CreateAnalytic(double u_left, double v, double u_right,
                                             const PinholeParams& cam, double inv_sigma);

 private:
  double u_l_, v_, u_r_;
  PinholeParams cam_;
  double inv_sigma_;
};

/// Bundle-adjustment mono cost: blocks pose[7] (T_w_c), point[3] (p_w); 2 residuals.
struct MonoReprojectionCost {
  MonoReprojectionCost(double u, double v, const PinholeParams& cam, double inv_sigma)
      : u_(u), v_(v), cam_(cam), inv_sigma_(inv_sigma) {}

  template <typename T>
  bool operator()(const T* pose, const T* p_w, T* r) const {
    T p_c[3];
    WorldToCamera(pose, p_w, p_c);
    return MonoResidual(p_c, u_, v_, cam_, inv_sigma_, r);
  }

  static ceres::CostFunction* Create(double u, double v, const PinholeParams& cam,
                                     double inv_sigma);
  static ceres::CostFunction* CreateAnalytic(double u, double v, const PinholeParams& cam,
                                             double inv_sigma);

 private:
  double u_, v_;
  PinholeParams cam_;
  double inv_sigma_;
};

/// Transforms p_c0 by the perturbation x (6 values). Returns false when the point is not in front.
template <typename T>
bool PerturbPoint(const T* x, const Eigen::Vector3d& p_c0, T* q) {
  const T p[3] = {T(p_c0.x()), T(p_c0.y()), T(p_c0.z())};
  ceres::AngleAxisRotatePoint(x, p, q);
  q[0] += x[3];
  q[1] += x[4];
  q[2] += x[5];
  return q[2] > T(kMinResidualDepthM);
}

/// Motion-only stereo cost: block x[6] (left perturbation of T_c_w0); 3 residuals.
struct MotionOnlyStereoCost {
  MotionOnlyStereoCost(const Eigen::Vector3d& p_c0, double u_left, double v, double u_right,
                       const PinholeParams& cam, double inv_sigma)
      : p_c0_(p_c0), u_l_(u_left), v_(v), u_r_(u_right), cam_(cam), inv_sigma_(inv_sigma) {}

  template <typename T>
  bool operator()(const T* x, T* r) const {
    T q[3];
    if (!PerturbPoint(x, p_c0_, q)) return false;
    return StereoResidual(q, u_l_, v_, u_r_, cam_, inv_sigma_, r);
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& p_c0, double u_left, double v,
                                     double u_right, const PinholeParams& cam, double inv_sigma);

 private:
  Eigen::Vector3d p_c0_;
  double u_l_, v_, u_r_;
  PinholeParams cam_;
  double inv_sigma_;
};

/// Motion-only mono cost: block x[6]; 2 residuals.
struct MotionOnlyMonoCost {
  MotionOnlyMonoCost(const Eigen::Vector3d& p_c0, double u, double v, const PinholeParams& cam,
                     double inv_sigma)
      : p_c0_(p_c0), u_(u), v_(v), cam_(cam), inv_sigma_(inv_sigma) {}

  template <typename T>
  bool operator()(const T* x, T* r) const {
    T q[3];
    if (!PerturbPoint(x, p_c0_, q)) return false;
    return MonoResidual(q, u_, v_, cam_, inv_sigma_, r);
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& p_c0, double u, double v,
                                     const PinholeParams& cam, double inv_sigma);

 private:
  Eigen::Vector3d p_c0_;
  double u_, v_;
  PinholeParams cam_;
  double inv_sigma_;
};

}  // namespace dg::optimization
