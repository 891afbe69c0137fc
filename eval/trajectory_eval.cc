#include "eval/trajectory_eval.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.h"

namespace dg::eval {

Alignment ParseAlignment(const std::string& name) {
  if (name == "none") return Alignment::kNone;
  if (name == "se3") return Alignment::kSe3;
  if (name == "sim3") return Alignment::kSim3;
  throw InputError(ErrorContext{"", 0, "align"},
                   "unknown alignment '" + name + "' (se3 | sim3 | none)");
}

AssociatedPoses AssociateByIndex(const Trajectory& gt, const Trajectory& est, bool allow_prefix) {
  if (gt.size() != est.size() && !allow_prefix) {
    throw InputError(ErrorContext{"", 0, "est"}, "pose count " + std::to_string(est.size()) +
                                                     " differs from the ground truth's " +
                                                     std::to_string(gt.size()));
  }
  AssociatedPoses out;
  const std::size_t n = std::min(gt.size(), est.size());
  for (std::size_t i = 0; i < n; ++i) {
    out.gt.push_back(gt[i].T_w_c);
    out.est.push_back(est[i].T_w_c);
    out.t_ns.push_back(est[i].t_ns);
  }
  return out;
}

AssociatedPoses AssociateByTime(const Trajectory& gt, const Trajectory& est, TimeNs tolerance_ns) {
  AssociatedPoses out;
  for (std::size_t i = 0; i < est.size(); ++i) {
    const auto j = gt.Nearest(est[i].t_ns, tolerance_ns);
    if (!j) continue;
    out.gt.push_back(gt[*j].T_w_c);
    out.est.push_back(est[i].T_w_c);
    out.t_ns.push_back(est[i].t_ns);
  }
  return out;
}

Eigen::Matrix4d Align(const AssociatedPoses& pairs, Alignment alignment, double* scale) {
  if (scale) *scale = 1.0;
  const std::size_t n = pairs.gt.size();
  if (alignment == Alignment::kNone || n < 3) return Eigen::Matrix4d::Identity();
  Eigen::Matrix3Xd src(3, n), dst(3, n);
  for (std::size_t i = 0; i < n; ++i) {
    src.col(static_cast<Eigen::Index>(i)) = pairs.est[i].translation();
    dst.col(static_cast<Eigen::Index>(i)) = pairs.gt[i].translation();
  }
  const Eigen::Matrix4d S = Eigen::umeyama(src, dst, alignment == Alignment::kSim3);
  if (scale) *scale = S.block<3, 3>(0, 0).col(0).norm();
  return S;
}

std::size_t KittiRelativeErrors(const AssociatedPoses& p, double* t_rel, double* r_rel) {
  const std::size_t n = p.gt.size();
  std::vector<double> dist(n, 0.0);
  for (std::size_t i = 1; i < n; ++i) {
    dist[i] = dist[i - 1] + (p.gt[i].translation() - p.gt[i - 1].translation()).norm();
  }
  constexpr double kLengths[] = {100, 200, 300, 400, 500, 600, 700, 800};
  constexpr std::size_t kStep = 10;
  double t_sum = 0.0, r_sum = 0.0;
  std::size_t count = 0;
  for (std::size_t first = 0; first < n; first += kStep) {
    for (double len : kLengths) {
      // Last frame: the first whose distance from `first` reaches `len` (devkit
      // lastFrameFromSegmentLength).
      std::size_t last = first;
      while (last < n && dist[last] <= dist[first] + len) ++last;
      if (last >= n) continue;
      const Pose delta_gt = p.gt[first].inverse() * p.gt[last];
      const Pose delta_est = p.est[first].inverse() * p.est[last];
      const Pose error = delta_est.inverse() * delta_gt;
      const double d = std::clamp(0.5 * (error.linear().trace() - 1.0), -1.0, 1.0);
      r_sum += std::acos(d) / len;
      t_sum += error.translation().norm() / len;
      ++count;
    }
  }
  if (count > 0) {
    *t_rel = t_sum / count;
    *r_rel = r_sum / count;
  }
  return count;
}

TrajectoryErrors EvaluateTrajectory(const AssociatedPoses& input, Alignment alignment) {
  TrajectoryErrors e;
  e.pairs = input.gt.size();
  if (e.pairs == 0) throw InputError(ErrorContext{"", 0, "est"}, "no pose pairs to evaluate");
  const Eigen::Matrix4d S = Align(input, alignment, &e.scale);
  const Eigen::Matrix3d sR = S.block<3, 3>(0, 0);
  const Eigen::Vector3d st = S.block<3, 1>(0, 3);
  const Eigen::Matrix3d R = sR / e.scale;

  // The estimate in the GT frame: positions through S, orientations through R; relative metrics
  // use the scaled estimate (scale only matters for Sim(3)).
  AssociatedPoses p = input;
  for (auto& T : p.est) {
    Pose aligned = Pose::Identity();
    aligned.linear() = R * T.linear();
    aligned.translation() = sR * T.translation() + st;
    T = aligned;
  }

  double sum2 = 0.0, sum = 0.0;
  e.distance_m.assign(e.pairs, 0.0);
  for (std::size_t i = 0; i < e.pairs; ++i) {
    const double err = (p.gt[i].translation() - p.est[i].translation()).norm();
    e.ate_per_pair_m.push_back(err);
    sum += err;
    sum2 += err * err;
    e.ate_max_m = std::max(e.ate_max_m, err);
    if (i > 0) {
      e.distance_m[i] =
          e.distance_m[i - 1] + (p.gt[i].translation() - p.gt[i - 1].translation()).norm();
    }
  }
  e.ate_rmse_m = std::sqrt(sum2 / e.pairs);
  e.ate_mean_m = sum / e.pairs;
  e.gt_length_m = e.distance_m.back();

  double rt2 = 0.0, rr2 = 0.0, rt_sum = 0.0;
  for (std::size_t i = 1; i < e.pairs; ++i) {
    const Pose d_gt = p.gt[i - 1].inverse() * p.gt[i];
    const Pose d_est = p.est[i - 1].inverse() * p.est[i];
    const Pose err = d_gt.inverse() * d_est;
    const double t = err.translation().norm();
    const double a = std::acos(std::clamp(0.5 * (err.linear().trace() - 1.0), -1.0, 1.0));
    rt2 += t * t;
    rr2 += a * a;
    rt_sum += t;
  }
  if (e.pairs > 1) {
    e.rpe_trans_m = std::sqrt(rt2 / (e.pairs - 1));
    e.rpe_rot_deg = std::sqrt(rr2 / (e.pairs - 1)) * 180.0 / M_PI;
    e.rpe_trans_per_m = e.gt_length_m > 0.0 ? rt_sum / e.gt_length_m : 0.0;
  }

  double t_rel = 0.0, r_rel = 0.0;
  e.kitti_segments = KittiRelativeErrors(p, &t_rel, &r_rel);
  if (e.kitti_segments > 0) {
    e.t_rel_pct = 100.0 * t_rel;
    e.r_rel_deg_per_100m = r_rel * 180.0 / M_PI * 100.0;
  }
  return e;
}

}  // namespace dg::eval
