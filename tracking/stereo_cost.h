#pragma once
// Reprojection costs of the motion-only pose refinement (issue 5). Since issue 6 the functors
// live in optimization/reprojection_cost.h (one definition shared with bundle adjustment); this
// header keeps the tracking names:
// - PinholeParams: fx, fy, cx, cy, baseline_m;
// - StereoReprojectionCost / MonoReprojectionCost: the motion-only costs on x = (omega, rho), a
//   left perturbation of the initial world-to-camera transform, p_c = Exp(omega) p_c0 + rho
//   (optimization::MotionOnlyStereoCost / MotionOnlyMonoCost; the residual is ORB-SLAM2's stereo
//   error (u_l, v, u_r) / sigma, mono: the first two rows).

#include "optimization/reprojection_cost.h"

namespace dg::tracking {

using PinholeParams = optimization::PinholeParams;
using optimization::PerturbPoint;
using StereoReprojectionCost = optimization::MotionOnlyStereoCost;
using MonoReprojectionCost = optimization::MotionOnlyMonoCost;

}  // namespace dg::tracking
