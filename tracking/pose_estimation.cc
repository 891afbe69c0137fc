#include "tracking/pose_estimation.h"

#include <ceres/ceres.h>

#include <cmath>
#include <memory>
#include <opengv/absolute_pose/CentralAbsoluteAdapter.hpp>
#include <opengv/sac/Ransac.hpp>
#include <opengv/sac_problems/absolute_pose/AbsolutePoseSacProblem.hpp>

#include "core/error.h"

namespace dg::tracking {

void RansacOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (!(threshold_px > 0.0)) fail("ransac.threshold_px", "must be > 0");
  if (max_iterations < 1) fail("ransac.max_iterations", "must be >= 1");
  if (!(probability > 0.0 && probability < 1.0)) fail("ransac.probability", "must be in (0, 1)");
  if (min_inliers < 4) fail("ransac.min_inliers", "must be >= 4");
}

void PoseRefineOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (!(huber_delta > 0.0)) fail("refine.huber_delta", "must be > 0");
  if (rounds < 1) fail("refine.rounds", "must be >= 1");
  if (iterations_per_round < 1) fail("refine.iterations_per_round", "must be >= 1");
  if (!(chi2_stereo > 0.0)) fail("refine.chi2_stereo", "must be > 0");
  if (!(chi2_mono > 0.0)) fail("refine.chi2_mono", "must be > 0");
}

RansacResult EstimatePoseRansac(const std::vector<PoseCorrespondence>& c, const PinholeParams& cam,
                                const RansacOptions& options) {
  RansacResult result;
  if (static_cast<int>(c.size()) < std::max(options.min_inliers, 4)) return result;
  opengv::bearingVectors_t bearings;
  opengv::points_t points;
  bearings.reserve(c.size());
  points.reserve(c.size());
  for (const PoseCorrespondence& k : c) {
    bearings.push_back(
        Eigen::Vector3d((k.u - cam.cx) / cam.fx, (k.v - cam.cy) / cam.fy, 1.0).normalized());
    points.push_back(k.p_w);
  }
  opengv::absolute_pose::CentralAbsoluteAdapter adapter(bearings, points);
  using Problem = opengv::sac_problems::absolute_pose::AbsolutePoseSacProblem;
  opengv::sac::Ransac<Problem> ransac;
  ransac.sac_model_ = std::make_shared<Problem>(adapter, Problem::KNEIP, options.random_seed);
  // OpenGV scores 1 - cos(angle between bearing and reprojected ray).
  ransac.threshold_ = 1.0 - std::cos(std::atan(options.threshold_px / cam.fx));
  ransac.max_iterations_ = options.max_iterations;
  ransac.probability_ = options.probability;
  if (!ransac.computeModel(0)) return result;
  result.iterations = ransac.iterations_;
  result.inliers = ransac.inliers_;
  if (static_cast<int>(result.inliers.size()) < options.min_inliers) return result;
  // model = [R | t] with R = R_w_c and t the camera centre in the world: T_w_c.
  const opengv::transformation_t& m = ransac.model_coefficients_;
  result.T_w_c.linear() = m.leftCols<3>();
  result.T_w_c.translation() = m.col(3);
  if (!result.T_w_c.linear().allFinite() || !result.T_w_c.translation().allFinite()) return result;
  result.ok = true;
  return result;
}

namespace {

// Adds the residual of correspondence k at the camera-frame point p_c0 to `problem`.
void AddResidual(ceres::Problem* problem, double* x, const PoseCorrespondence& k,
                 const Eigen::Vector3d& p_c0, const PinholeParams& cam, ceres::LossFunction* loss) {
  const double inv_sigma = 1.0 / k.sigma_px;
  if (std::isfinite(k.u_right)) {
    problem->AddResidualBlock(
        new ceres::AutoDiffCostFunction<StereoReprojectionCost, 3, 6>(
            new StereoReprojectionCost(p_c0, k.u, k.v, k.u_right, cam, inv_sigma)),
        loss, x);
  } else {
    problem->AddResidualBlock(new ceres::AutoDiffCostFunction<MonoReprojectionCost, 2, 6>(
                                  new MonoReprojectionCost(p_c0, k.u, k.v, cam, inv_sigma)),
                              loss, x);
  }
}

// Squared sigma-normalised residual of k at T_c_w.
double Chi2(const PoseCorrespondence& k, const Pose& T_c_w, const PinholeParams& cam) {
  const Eigen::Vector3d p = T_c_w * k.p_w;
  if (p.z() <= 1e-6) return std::numeric_limits<double>::infinity();
  const double eu = k.u - (cam.fx * p.x() / p.z() + cam.cx);
  const double ev = k.v - (cam.fy * p.y() / p.z() + cam.cy);
  double e2 = eu * eu + ev * ev;
  if (std::isfinite(k.u_right)) {
    const double er = k.u_right - (cam.fx * (p.x() - cam.baseline_m) / p.z() + cam.cx);
    e2 += er * er;
  }
  return e2 / (k.sigma_px * k.sigma_px);
}

Pose ApplyPerturbation(const double* x, const Pose& T_c_w0) {
  Pose d = Pose::Identity();
  const Eigen::Vector3d w(x[0], x[1], x[2]);
  const double angle = w.norm();
  if (angle > 0.0) d.linear() = Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
  d.translation() = Eigen::Vector3d(x[3], x[4], x[5]);
  return d * T_c_w0;
}

}  // namespace

PoseRefineResult RefinePose(const std::vector<PoseCorrespondence>& c, const PinholeParams& cam,
                            const Pose& T_w_c_initial, const PoseRefineOptions& options,
                            const std::vector<char>* use) {
  PoseRefineResult result;
  const std::size_t n = c.size();
  result.inlier.assign(n, 1);
  if (use != nullptr) result.inlier = *use;
  Pose T_c_w = T_w_c_initial.inverse();

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.iterations_per_round;
  solver_options.minimizer_progress_to_stdout = false;
  solver_options.logging_type = ceres::SILENT;
  solver_options.num_threads = 1;

  for (int round = 0; round < options.rounds; ++round) {
    double x[6] = {0, 0, 0, 0, 0, 0};
    ceres::Problem::Options problem_options;
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(problem_options);
    ceres::HuberLoss loss(options.huber_delta);
    int used = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (!result.inlier[i]) continue;
      const Eigen::Vector3d p_c0 = T_c_w * c[i].p_w;
      if (p_c0.z() <= 1e-6) continue;
      AddResidual(&problem, x, c[i], p_c0, cam, &loss);
      ++used;
    }
    if (used < 3) return result;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &problem, &summary);
    if (!std::isfinite(summary.final_cost)) return result;
    T_c_w = ApplyPerturbation(x, T_c_w);
    result.final_cost = summary.final_cost;
    // Reclassify every correspondence (an outlier may come back once the pose is better).
    result.num_inliers = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const double bound = std::isfinite(c[i].u_right) ? options.chi2_stereo : options.chi2_mono;
      result.inlier[i] = Chi2(c[i], T_c_w, cam) <= bound ? 1 : 0;
      result.num_inliers += result.inlier[i];
    }
  }
  result.T_w_c = T_c_w.inverse();
  result.ok = result.num_inliers >= 3;

  if (options.compute_covariance && result.num_inliers >= 3) {
    // Covariance of the perturbation at the solution (x = 0), inliers only, robust loss as
    // solved. x is a left perturbation of T_c_w, i.e. T_w_c_true = T_w_c * Exp(-x) to first order;
    // Cov(-x) = Cov(x), so it is also the covariance of xi in PoseRefineResult.
    double x[6] = {0, 0, 0, 0, 0, 0};
    ceres::Problem::Options problem_options;
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(problem_options);
    ceres::HuberLoss loss(options.huber_delta);
    for (std::size_t i = 0; i < n; ++i) {
      if (!result.inlier[i]) continue;
      AddResidual(&problem, x, c[i], T_c_w * c[i].p_w, cam, &loss);
    }
    ceres::Covariance::Options cov_options;
    cov_options.algorithm_type = ceres::DENSE_SVD;
    cov_options.num_threads = 1;
    ceres::Covariance covariance(cov_options);
    std::vector<std::pair<const double*, const double*>> blocks = {{x, x}};
    if (covariance.Compute(blocks, &problem)) {
      Eigen::Matrix<double, 6, 6, Eigen::RowMajor> cov;
      if (covariance.GetCovarianceBlock(x, x, cov.data())) {
        result.covariance = cov;
        result.covariance_ok = result.covariance.allFinite();
      }
    }
  }
  return result;
}

}  // namespace dg::tracking
