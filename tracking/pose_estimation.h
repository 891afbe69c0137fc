#pragma once
// Absolute pose from 2-D/3-D correspondences (issue 5): OpenGV RANSAC with Kneip's P3P for the
// initial estimate, then a Ceres motion-only refinement of the stereo reprojection error
// (tracking/stereo_cost.h) with a Huber loss, outlier rejection by chi-square between rounds,
// and the pose covariance from ceres::Covariance.

#include <Eigen/Core>
#include <vector>

#include "core/pose.h"
#include "tracking/stereo_cost.h"

namespace dg::tracking {

/// A landmark (world point) seen at a pixel of the current left image.
struct PoseCorrespondence {
  Eigen::Vector3d p_w = Eigen::Vector3d::Zero();
  double u = 0.0, v = 0.0;  ///< left pixel
  double u_right = NAN;     ///< right column (stereo / RGB-D virtual); NaN = mono residual
  double sigma_px = 1.0;    ///< measurement sigma, pixels (grows with the pyramid level)
};

struct RansacOptions {
  /// Inlier threshold as an image distance at the focal length, pixels.
  double threshold_px = 2.5;
  int max_iterations = 200;
  double probability = 0.99;
  /// Fewer inliers than this is a failure.
  int min_inliers = 10;
  /// false: a fixed random seed, so that runs are repeatable.
  bool random_seed = false;

  void Check() const;
};

struct RansacResult {
  bool ok = false;
  Pose T_w_c = Pose::Identity();
  std::vector<int> inliers;  ///< indices into the correspondences
  int iterations = 0;
};

/// P3P (Kneip) RANSAC, opengv::sac::Ransac over opengv AbsolutePoseSacProblem.
RansacResult EstimatePoseRansac(const std::vector<PoseCorrespondence>& correspondences,
                                const PinholeParams& camera, const RansacOptions& options);

struct PoseRefineOptions {
  /// Huber loss scale on the sigma-normalised residual norm.
  double huber_delta = 2.45;  // sqrt(5.99)
  /// Rounds of (solve, reclassify); correspondences above the chi-square bound are outliers for
  /// the next round (ORB-SLAM2's motion-only BA uses 4 rounds of 10 iterations).
  int rounds = 3;
  int iterations_per_round = 10;
  double chi2_stereo = 7.815;  ///< 95 % of chi2 with 3 dof
  double chi2_mono = 5.991;    ///< 95 % of chi2 with 2 dof
  bool compute_covariance = true;

  void Check() const;
};

using Matrix6d = Eigen::Matrix<double, 6, 6>;

struct PoseRefineResult {
  bool ok = false;
  Pose T_w_c = Pose::Identity();
  std::vector<char> inlier;  ///< one per correspondence
  int num_inliers = 0;
  /// Covariance of xi in T_w_c_true = T_w_c * Exp(xi), xi = (rotation rad, translation m) in the
  /// camera frame (first order); valid when covariance_ok.
  Matrix6d covariance = Matrix6d::Zero();
  bool covariance_ok = false;
  double final_cost = 0.0;
};

/// Motion-only refinement from `T_w_c_initial`. `use` (optional, one per correspondence) selects
/// those that take part in the first round.
PoseRefineResult RefinePose(const std::vector<PoseCorrespondence>& correspondences,
                            const PinholeParams& camera, const Pose& T_w_c_initial,
                            const PoseRefineOptions& options,
                            const std::vector<char>* use = nullptr);

}  // namespace dg::tracking
