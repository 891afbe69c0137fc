#pragma once
// Trajectory metrics (issue 3, ALGORITHMS.md §12, docs/evaluation.md): ATE after Umeyama
// alignment, RPE, and the KITTI odometry devkit's t_rel / r_rel.

#include <optional>
#include <vector>

#include "core/trajectory.h"

namespace dg::eval {

enum class Alignment { kNone, kSe3, kSim3 };
Alignment ParseAlignment(const std::string& name);  ///< none | se3 | sim3; throws InputError

/// Pairs of poses (ground truth, estimate) that describe the same instant.
struct AssociatedPoses {
  std::vector<Pose, Eigen::aligned_allocator<Pose>> gt;
  std::vector<Pose, Eigen::aligned_allocator<Pose>> est;
  std::vector<TimeNs> t_ns;  ///< time of each pair (the estimate's)
};

/// Associates by index (same count required unless `allow_prefix`: the shorter length is used).
AssociatedPoses AssociateByIndex(const Trajectory& gt, const Trajectory& est, bool allow_prefix);
/// Associates each estimate pose with the GT pose nearest in time within `tolerance_ns`
/// (TUM/evo style); estimates without a partner are skipped.
AssociatedPoses AssociateByTime(const Trajectory& gt, const Trajectory& est, TimeNs tolerance_ns);

/// Umeyama alignment (Umeyama 1991) of the estimate positions onto the GT positions:
/// returns S with S * p_est ~ p_gt (S has scale when kSim3, identity for kNone) and the scale.
Eigen::Matrix4d Align(const AssociatedPoses& pairs, Alignment alignment, double* scale = nullptr);

struct TrajectoryErrors {
  std::size_t pairs = 0;
  double ate_rmse_m = 0.0;  ///< RMSE of position errors after alignment
  double ate_mean_m = 0.0;
  double ate_max_m = 0.0;
  double scale = 1.0;               ///< scale of the Sim(3) alignment (1 otherwise)
  double rpe_trans_m = 0.0;         ///< RMSE of per-frame relative translation error
  double rpe_rot_deg = 0.0;         ///< RMSE of per-frame relative rotation error
  double rpe_trans_per_m = 0.0;     ///< sum of per-frame translation errors / GT distance travelled
  std::optional<double> t_rel_pct;  ///< KITTI devkit, null when shorter than 100 m
  std::optional<double> r_rel_deg_per_100m;  ///< KITTI devkit, null when shorter than 100 m
  std::size_t kitti_segments = 0;
  double gt_length_m = 0.0;
  std::vector<double> ate_per_pair_m;  ///< after alignment, one per pair
  std::vector<double> distance_m;      ///< GT distance travelled at each pair
};

/// All metrics. Relative metrics (RPE, t_rel, r_rel) do not depend on the alignment except for the
/// Sim(3) scale, which is applied to the estimate's translations first.
TrajectoryErrors EvaluateTrajectory(const AssociatedPoses& pairs, Alignment alignment);

/// KITTI devkit (evaluate_odometry.cpp): segments of 100, 200, ..., 800 m starting every 10th
/// frame; error of each segment = inv(delta_est) * delta_gt; t_rel = mean |t_err| / length,
/// r_rel = mean angle(R_err) / length. Returns the number of segments (0 when too short).
std::size_t KittiRelativeErrors(const AssociatedPoses& pairs, double* t_rel,
                                double* r_rel_rad_per_m);

}  // namespace dg::eval
