#include "optimization/bundle_adjustment.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <memory>
#include <string>
#include <unordered_map>

#include "core/error.h"
#include "optimization/ceres_solve.h"

namespace dg::optimization {

BaLinearSolver ParseBaLinearSolver(const std::string& name, const std::string& key) {
  for (BaLinearSolver solver : {BaLinearSolver::kSparseSchur, BaLinearSolver::kDenseSchur,
                                BaLinearSolver::kIterativeSchur}) {
    if (name == BaLinearSolverName(solver)) return solver;
  }
  throw InputError(ErrorContext{"", 0, key},
                   "expected sparse_schur, dense_schur or iterative_schur, got '" + name + "'");
}

const char* BaLinearSolverName(BaLinearSolver solver) {
  switch (solver) {
    case BaLinearSolver::kSparseSchur:
      return "sparse_schur";
    case BaLinearSolver::kDenseSchur:
      return "dense_schur";
    case BaLinearSolver::kIterativeSchur:
      return "iterative_schur";
  }
  return "?";
}

const char* SolveTerminationName(SolveTermination t) {
  switch (t) {
    case SolveTermination::kNotRun:
      return "not_run";
    case SolveTermination::kConverged:
      return "converged";
    case SolveTermination::kMaxIterations:
      return "max_iterations";
    case SolveTermination::kAborted:
      return "aborted";
    case SolveTermination::kFailed:
      return "failed";
  }
  return "unknown";
}

void BaOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (local_window_keyframes < 0) fail("ba.local_window_keyframes", "must be >= 0 (0 = global)");
  if (!(huber_delta >= 0.0)) fail("ba.huber_delta", "must be >= 0 (0 = no robust loss)");
  if (max_iterations < 1) fail("ba.max_iterations", "must be >= 1");
  if (!(function_tolerance > 0.0)) fail("ba.function_tolerance", "must be > 0");
  if (!(max_solver_time_s >= 0.0)) fail("ba.max_solver_time_s", "must be >= 0 (0 = no limit)");
  if (!(min_depth_m > 0.0)) fail("ba.min_depth_m", "must be > 0");
  if (!(chi2_stereo > 0.0)) fail("ba.chi2_stereo", "must be > 0");
  if (!(chi2_mono > 0.0)) fail("ba.chi2_mono", "must be > 0");
  if (outlier_rounds < 0) fail("ba.outlier_rounds", "must be >= 0");
  if (num_threads < 1) fail("ba.num_threads", "must be >= 1");
}

BundleAdjuster::BundleAdjuster(const BaOptions& options) : options_(options) { options_.Check(); }

namespace {

double MsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

// Squared sigma-normalised residual of one observation; false when the point is behind.
bool Chi2(const BaObservation& o, const PinholeParams& cam, const double* pose, const double* p_w,
          double* chi2) {
  double p_c[3], r[3];
  WorldToCamera(pose, p_w, p_c);
  const double inv_sigma = 1.0 / o.sigma_px;
  if (std::isfinite(o.u_right)) {
    if (!StereoResidual(p_c, o.u, o.v, o.u_right, cam, inv_sigma, r)) return false;
    *chi2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
  } else {
    if (!MonoResidual(p_c, o.u, o.v, cam, inv_sigma, r)) return false;
    *chi2 = r[0] * r[0] + r[1] * r[1];
  }
  return true;
}

}  // namespace

BaResult BundleAdjuster::Solve(BaProblem* problem, const std::atomic<bool>* abort) const {
  const auto start = std::chrono::steady_clock::now();
  BaResult result;
  BaSummary& summary = result.summary;
  const std::size_t num_kf = problem->keyframes.size();
  const std::size_t num_lm = problem->landmarks.size();

  std::unordered_map<KeyframeId, std::size_t> kf_index;
  std::unordered_map<LandmarkId, std::size_t> lm_index;
  for (std::size_t i = 0; i < num_kf; ++i) {
    if (!kf_index.emplace(problem->keyframes[i].id, i).second) {
      throw InputError(
          ErrorContext{"", 0, "ba.keyframes"},
          "keyframe id " + std::to_string(problem->keyframes[i].id.value()) + " appears twice");
    }
  }
  for (std::size_t i = 0; i < num_lm; ++i) {
    if (!lm_index.emplace(problem->landmarks[i].id, i).second) {
      throw InputError(
          ErrorContext{"", 0, "ba.landmarks"},
          "landmark id " + std::to_string(problem->landmarks[i].id.value()) + " appears twice");
    }
  }

  // Window: the newest local_window_keyframes keyframes by id (all of them for global BA).
  std::vector<char> in_window(num_kf, 1);
  if (options_.local_window_keyframes > 0 &&
      num_kf > static_cast<std::size_t>(options_.local_window_keyframes)) {
    std::vector<std::size_t> order(num_kf);
    for (std::size_t i = 0; i < num_kf; ++i) order[i] = i;
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      return problem->keyframes[a].id < problem->keyframes[b].id;
    });
    std::fill(in_window.begin(), in_window.end(), 0);
    for (std::size_t k = num_kf - static_cast<std::size_t>(options_.local_window_keyframes);
         k < num_kf; ++k) {
      in_window[order[k]] = 1;
    }
  }

  // Landmarks taking part: observed in a window keyframe.
  struct Obs {
    std::size_t kf, lm, index;
  };
  std::vector<char> lm_active(num_lm, 0);
  std::vector<Obs> obs;
  obs.reserve(problem->observations.size());
  for (std::size_t i = 0; i < problem->observations.size(); ++i) {
    const BaObservation& o = problem->observations[i];
    if (!(o.sigma_px > 0.0) || !std::isfinite(o.sigma_px)) {
      throw InputError(ErrorContext{"", 0, "ba.observations"},
                       "observation " + std::to_string(i) + " has sigma_px <= 0 or not finite");
    }
    const auto k = kf_index.find(o.keyframe);
    const auto l = lm_index.find(o.landmark);
    if (k == kf_index.end() || l == lm_index.end()) {
      ++summary.observations_skipped;
      continue;
    }
    if (in_window[k->second]) lm_active[l->second] = 1;
    obs.push_back({k->second, l->second, i});
  }

  // Parameter storage (the snapshot stays untouched until the write-back).
  std::vector<std::array<double, 7>> poses(num_kf);
  std::vector<std::array<double, 3>> points(num_lm);
  for (std::size_t i = 0; i < num_kf; ++i)
    PoseToParams(problem->keyframes[i].T_w_c, poses[i].data());
  for (std::size_t i = 0; i < num_lm; ++i) {
    for (int d = 0; d < 3; ++d)
      points[i][static_cast<std::size_t>(d)] = problem->landmarks[i].p_w[d];
  }

  // Observations taking part: the landmark is seen from the window, finite, in front.
  const PinholeParams& cam = problem->camera;
  std::vector<Obs> used;
  used.reserve(obs.size());
  std::vector<char> kf_used(num_kf, 0), lm_used(num_lm, 0);
  for (const Obs& ob : obs) {
    if (!lm_active[ob.lm]) continue;
    const BaObservation& o = problem->observations[ob.index];
    double p_c[3];
    WorldToCamera(poses[ob.kf].data(), points[ob.lm].data(), p_c);
    const bool finite = std::isfinite(o.u) && std::isfinite(o.v) && std::isfinite(p_c[0]) &&
                        std::isfinite(p_c[1]) && std::isfinite(p_c[2]);
    if (!finite || p_c[2] < options_.min_depth_m) {
      ++summary.observations_skipped;
      continue;
    }
    kf_used[ob.kf] = 1;
    lm_used[ob.lm] = 1;
    used.push_back(ob);
  }
  summary.observations = static_cast<int>(used.size());

  // Fixed keyframes: flagged, outside the window; the gauge when none is.
  std::vector<char> kf_free(num_kf, 0);
  std::size_t oldest = num_kf;
  bool any_fixed = false;
  for (std::size_t i = 0; i < num_kf; ++i) {
    if (!kf_used[i]) continue;
    if (oldest == num_kf || problem->keyframes[i].id < problem->keyframes[oldest].id) oldest = i;
    kf_free[i] = in_window[i] && !problem->keyframes[i].fixed;
    if (!kf_free[i]) any_fixed = true;
  }
  if (!any_fixed && oldest < num_kf) kf_free[oldest] = 0;
  int landmarks_free = 0;
  for (std::size_t i = 0; i < num_kf; ++i) {
    if (kf_used[i]) ++(kf_free[i] ? summary.keyframes_free : summary.keyframes_fixed);
  }
  for (std::size_t i = 0; i < num_lm; ++i) {
    if (!lm_used[i]) continue;
    ++summary.landmarks;
    if (!problem->landmarks[i].fixed) ++landmarks_free;
  }
  if (used.empty() || (summary.keyframes_free == 0 && landmarks_free == 0)) {
    summary.termination = SolveTermination::kNotRun;
    summary.message = "nothing to optimise";
    summary.time_ms = MsSince(start);
    return result;
  }

  std::unique_ptr<ceres::Manifold> manifold(NewPoseManifold());
  std::unique_ptr<ceres::LossFunction> loss;
  if (options_.huber_delta > 0.0) loss = std::make_unique<ceres::HuberLoss>(options_.huber_delta);
  internal::AbortCallback abort_callback(abort, options_.abort_keeps_progress);

  // Builds a Ceres problem over the observations not rejected, from the current parameters, and
  // solves it. A rejection round builds a new problem (cheaper than removing residual blocks,
  // which needs Ceres' fast-removal bookkeeping on every block). in_problem: keyframes in it.
  std::unique_ptr<ceres::Problem> ceres_problem;
  std::vector<char> kf_in_problem;
  auto build_and_solve = [&](const std::vector<char>& rejected) {
    const auto build_start = std::chrono::steady_clock::now();
    ceres::Problem::Options problem_options;
    problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres_problem = std::make_unique<ceres::Problem>(problem_options);
    kf_in_problem.assign(num_kf, 0);
    std::vector<char> lm_in(num_lm, 0);
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    for (std::size_t u = 0; u < used.size(); ++u) {
      if (rejected[u]) continue;
      const Obs& ob = used[u];
      const BaObservation& o = problem->observations[ob.index];
      if (!kf_in_problem[ob.kf]) {
        ceres_problem->AddParameterBlock(poses[ob.kf].data(), 7, manifold.get());
        if (!kf_free[ob.kf]) ceres_problem->SetParameterBlockConstant(poses[ob.kf].data());
        ordering->AddElementToGroup(poses[ob.kf].data(), 1);
        kf_in_problem[ob.kf] = 1;
      }
      if (!lm_in[ob.lm]) {
        ceres_problem->AddParameterBlock(points[ob.lm].data(), 3);
        if (problem->landmarks[ob.lm].fixed) {
          ceres_problem->SetParameterBlockConstant(points[ob.lm].data());
        }
        ordering->AddElementToGroup(points[ob.lm].data(), 0);
        lm_in[ob.lm] = 1;
      }
      const double inv_sigma = 1.0 / o.sigma_px;
      ceres::CostFunction* cost = nullptr;
      if (std::isfinite(o.u_right)) {
        cost = options_.analytic_jacobians
                   ? StereoReprojectionCost::CreateAnalytic(o.u, o.v, o.u_right, cam, inv_sigma)
                   : StereoReprojectionCost::Create(o.u, o.v, o.u_right, cam, inv_sigma);
      } else {
        cost = options_.analytic_jacobians
                   ? MonoReprojectionCost::CreateAnalytic(o.u, o.v, cam, inv_sigma)
                   : MonoReprojectionCost::Create(o.u, o.v, cam, inv_sigma);
      }
      ceres_problem->AddResidualBlock(cost, loss.get(), poses[ob.kf].data(), points[ob.lm].data());
    }
    // A rejection round may have taken every observation of the gauge keyframe: hold the
    // oldest keyframe left constant then, so the problem keeps a fixed gauge.
    bool any_constant_pose = false;
    std::size_t oldest_in = num_kf;
    for (std::size_t i = 0; i < num_kf; ++i) {
      if (!kf_in_problem[i]) continue;
      any_constant_pose = any_constant_pose || !kf_free[i];
      if (oldest_in == num_kf || problem->keyframes[i].id < problem->keyframes[oldest_in].id) {
        oldest_in = i;
      }
    }
    if (!any_constant_pose && oldest_in < num_kf) {
      ceres_problem->SetParameterBlockConstant(poses[oldest_in].data());
    }
    summary.build_ms += MsSince(build_start);

    ceres::Solver::Options solver_options;
    switch (options_.linear_solver) {
      case BaLinearSolver::kSparseSchur:
        solver_options.linear_solver_type = ceres::SPARSE_SCHUR;
        break;
      case BaLinearSolver::kDenseSchur:
        solver_options.linear_solver_type = ceres::DENSE_SCHUR;
        break;
      case BaLinearSolver::kIterativeSchur:
        solver_options.linear_solver_type = ceres::ITERATIVE_SCHUR;
        solver_options.preconditioner_type = ceres::SCHUR_JACOBI;
        break;
    }
    solver_options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
    solver_options.linear_solver_ordering = ordering;
    solver_options.max_num_iterations = options_.max_iterations;
    solver_options.function_tolerance = options_.function_tolerance;
    if (options_.max_solver_time_s > 0.0) {
      solver_options.max_solver_time_in_seconds = options_.max_solver_time_s;
    }
    solver_options.num_threads = options_.num_threads;
    solver_options.logging_type = ceres::SILENT;
    solver_options.minimizer_progress_to_stdout = false;
    solver_options.callbacks.push_back(&abort_callback);
    ceres::Solver::Summary ceres_summary;
    ceres::Solve(solver_options, ceres_problem.get(), &ceres_summary);
    return ceres_summary;
  };

  std::vector<char> rejected(used.size(), 0);
  {
    const ceres::Solver::Summary ceres_summary = build_and_solve(rejected);
    internal::FillSummary(ceres_summary, abort_callback.fired(), &summary,
                          options_.abort_keeps_progress);
  }

  // Rejection rounds (ORB-SLAM2's local BA): drop observations above the chi-square bound at the
  // solution and solve again from it.
  for (int round = 0; round < options_.outlier_rounds && summary.usable && !abort_callback.fired();
       ++round) {
    int dropped = 0;
    for (std::size_t u = 0; u < used.size(); ++u) {
      if (rejected[u]) continue;
      const BaObservation& o = problem->observations[used[u].index];
      double chi2 = 0.0;
      const bool ok = Chi2(o, cam, poses[used[u].kf].data(), points[used[u].lm].data(), &chi2);
      const double bound = std::isfinite(o.u_right) ? options_.chi2_stereo : options_.chi2_mono;
      if (ok && chi2 <= bound) continue;
      rejected[u] = 1;
      ++dropped;
    }
    summary.observations_rejected += dropped;
    if (dropped == 0 || summary.observations_rejected == summary.observations) break;
    const SolverSummary first = summary;
    {
      const ceres::Solver::Summary ceres_summary = build_and_solve(rejected);
      internal::FillSummary(ceres_summary, abort_callback.fired(), &summary,
                            options_.abort_keeps_progress);
    }
    summary.initial_cost = first.initial_cost;  // over every observation; final: the inliers
    summary.iterations += first.iterations;
    summary.solver_ms += first.solver_ms;
    summary.linear_solver_ms += first.linear_solver_ms;
    summary.jacobian_ms += first.jacobian_ms;
  }

  // Outliers at the state that is kept (the solution when usable, else the input).
  for (const Obs& ob : used) {
    const BaObservation& o = problem->observations[ob.index];
    double chi2 = 0.0;
    const bool ok =
        summary.usable ? Chi2(o, cam, poses[ob.kf].data(), points[ob.lm].data(), &chi2) : [&] {
          double p[7];
          PoseToParams(problem->keyframes[ob.kf].T_w_c, p);
          return Chi2(o, cam, p, problem->landmarks[ob.lm].p_w.data(), &chi2);
        }();
    const double bound = std::isfinite(o.u_right) ? options_.chi2_stereo : options_.chi2_mono;
    if (!ok || chi2 > bound) ++summary.outliers;
  }

  if (summary.usable) {
    for (std::size_t i = 0; i < num_kf; ++i) {
      if (kf_used[i] && kf_free[i]) problem->keyframes[i].T_w_c = ParamsToPose(poses[i].data());
    }
    for (std::size_t i = 0; i < num_lm; ++i) {
      if (lm_used[i] && !problem->landmarks[i].fixed) {
        problem->landmarks[i].p_w = Eigen::Vector3d(points[i][0], points[i][1], points[i][2]);
      }
    }
  }

  if (summary.usable && options_.compute_covariance && summary.keyframes_free > 0) {
    const auto cov_start = std::chrono::steady_clock::now();
    ceres::Covariance::Options cov_options;
    cov_options.num_threads = options_.num_threads;
    cov_options.algorithm_type = ceres::SPARSE_QR;
    cov_options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
    ceres::Covariance covariance(cov_options);
    std::vector<std::pair<const double*, const double*>> blocks;
    for (std::size_t i = 0; i < num_kf; ++i) {
      if (kf_in_problem[i] && kf_free[i]) blocks.emplace_back(poses[i].data(), poses[i].data());
    }
    if (covariance.Compute(blocks, ceres_problem.get())) {
      summary.covariance_ok = true;
      for (std::size_t i = 0; i < num_kf; ++i) {
        if (!(kf_in_problem[i] && kf_free[i])) continue;
        Eigen::Matrix<double, 6, 6, Eigen::RowMajor> c;
        covariance.GetCovarianceBlockInTangentSpace(poses[i].data(), poses[i].data(), c.data());
        result.covariances.push_back({problem->keyframes[i].id, c});
      }
    }
    summary.covariance_ms = MsSince(cov_start);
  }
  summary.time_ms = MsSince(start);
  return result;
}

}  // namespace dg::optimization
