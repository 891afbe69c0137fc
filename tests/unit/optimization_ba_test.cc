// Bundle adjustment against ground truth: a synthetic street (known keyframe poses and points,
// stereo + mono observations with pixel noise) is perturbed and BA recovers the poses to a
// measured tolerance; gross outliers are handled by the Huber loss; fixed and out-of-window
// keyframes do not move; a raised abort flag stops the solve (unusable, nothing written back);
// the keyframe covariance matches the Monte-Carlo spread; the time of a 100-keyframe global BA.

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <random>
#include <thread>
#include <vector>

#include "core/error.h"
#include "optimization/bundle_adjustment.h"
#include "tests/support/test_support.h"

namespace dg::optimization {
namespace {

constexpr int kWidth = 1241, kHeight = 376;
PinholeParams Cam() { return {718.856, 718.856, 620.5, 187.5, 0.537}; }

struct Scene {
  std::vector<Pose> T_w_c;              // ground truth, keyframe k has id k
  std::vector<Eigen::Vector3d> points;  // ground truth, landmark i has id i
};

// A street: the camera drives along +z (step_m per keyframe) with a gentle sway and yaw; points
// on two facades (x = ±6..9 m), the ground (y = +1.65 m, y points down) and in between.
Scene MakeStreet(int keyframes, int points, double step_m, unsigned seed) {
  Scene s;
  for (int k = 0; k < keyframes; ++k) {
    Pose T = Pose::Identity();
    T.linear() = Eigen::AngleAxisd(0.06 * std::sin(0.3 * k), Eigen::Vector3d::UnitY()).matrix();
    T.translation() =
        Eigen::Vector3d(0.4 * std::sin(0.2 * k), 0.02 * std::cos(0.5 * k), step_m * k);
    s.T_w_c.push_back(T);
  }
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const double z_max = step_m * keyframes + 40.0;
  for (int i = 0; i < points; ++i) {
    const double z = -5.0 + (z_max + 5.0) * u01(rng);
    const double pick = u01(rng);
    Eigen::Vector3d p;
    if (pick < 0.7) {  // facades
      const double side = u01(rng) < 0.5 ? -1.0 : 1.0;
      p = {side * (6.0 + 3.0 * u01(rng)), -4.0 + 5.6 * u01(rng), z};
    } else if (pick < 0.9) {  // ground
      p = {-6.0 + 12.0 * u01(rng), 1.65, z};
    } else {  // clutter
      p = {-5.0 + 10.0 * u01(rng), -2.0 + 3.0 * u01(rng), z};
    }
    s.points.push_back(p);
  }
  return s;
}

struct NoiseSpec {
  double pixel_sigma_px = 1.0;
  double pose_sigma_m = 0.0;
  double pose_sigma_rad = 0.0;
  double point_sigma_m = 0.0;
  double outlier_share = 0.0;     // observations replaced by a gross error of 15-40 px
  int perturb_from_keyframe = 1;  // keyframes before this one stay at ground truth
};

// Observations of every point in every keyframe where it is in front (1-60 m) and inside both
// images; every 6th observation is mono. Landmarks seen fewer than twice are left out.
BaProblem MakeProblem(const Scene& s, const NoiseSpec& noise, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const PinholeParams cam = Cam();
  BaProblem p;
  p.camera = cam;
  std::vector<BaObservation> obs;
  std::vector<int> seen(s.points.size(), 0);
  int count = 0;
  for (std::size_t k = 0; k < s.T_w_c.size(); ++k) {
    const Pose T_c_w = s.T_w_c[k].inverse();
    for (std::size_t i = 0; i < s.points.size(); ++i) {
      const Eigen::Vector3d q = T_c_w * s.points[i];
      if (q.z() < 1.0 || q.z() > 60.0) continue;
      const double u = cam.fx * q.x() / q.z() + cam.cx, v = cam.fy * q.y() / q.z() + cam.cy;
      const double u_r = u - cam.fx * cam.baseline_m / q.z();
      if (u < 0 || u_r < 0 || u >= kWidth - 1 || v < 0 || v >= kHeight - 1) continue;
      BaObservation o;
      o.keyframe = KeyframeId(static_cast<std::int64_t>(k));
      o.landmark = LandmarkId(static_cast<std::int64_t>(i));
      o.u = u + noise.pixel_sigma_px * n01(rng);
      o.v = v + noise.pixel_sigma_px * n01(rng);
      o.u_right = (++count % 6 == 0) ? NAN : u_r + noise.pixel_sigma_px * n01(rng);
      if (u01(rng) < noise.outlier_share) {
        const double a = 2.0 * M_PI * u01(rng), m = 15.0 + 25.0 * u01(rng);
        o.u += m * std::cos(a);
        o.v += m * std::sin(a);
        if (std::isfinite(o.u_right)) o.u_right += m * std::cos(a);
      }
      obs.push_back(o);
      ++seen[i];
    }
  }
  for (const BaObservation& o : obs) {
    if (seen[static_cast<std::size_t>(o.landmark.value())] >= 2) p.observations.push_back(o);
  }
  for (std::size_t k = 0; k < s.T_w_c.size(); ++k) {
    Pose T = s.T_w_c[k];
    if (static_cast<int>(k) >= noise.perturb_from_keyframe) {
      Vector6d xi;
      for (int a = 0; a < 3; ++a) xi[a] = noise.pose_sigma_rad * n01(rng);
      for (int a = 3; a < 6; ++a) xi[a] = noise.pose_sigma_m * n01(rng);
      T = BoxPlus(T, xi);
    }
    p.keyframes.push_back({KeyframeId(static_cast<std::int64_t>(k)), T, false});
  }
  for (std::size_t i = 0; i < s.points.size(); ++i) {
    if (seen[i] < 2) continue;
    const Eigen::Vector3d d(n01(rng), n01(rng), n01(rng));
    p.landmarks.push_back(
        {LandmarkId(static_cast<std::int64_t>(i)), s.points[i] + noise.point_sigma_m * d, false});
  }
  return p;
}

struct PoseErrors {
  double rms_m = 0.0, max_m = 0.0, max_rad = 0.0;
};
PoseErrors Errors(const BaProblem& p, const Scene& s, int from = 0, int to = -1) {
  PoseErrors e;
  int n = 0;
  for (const BaKeyframe& kf : p.keyframes) {
    const int k = static_cast<int>(kf.id.value());
    if (k < from || (to >= 0 && k >= to)) continue;
    const double dt =
        (kf.T_w_c.translation() - s.T_w_c[static_cast<std::size_t>(k)].translation()).norm();
    e.rms_m += dt * dt;
    e.max_m = std::max(e.max_m, dt);
    e.max_rad = std::max(
        e.max_rad, RotationAngleRad(kf.T_w_c.inverse() * s.T_w_c[static_cast<std::size_t>(k)]));
    ++n;
  }
  e.rms_m = std::sqrt(e.rms_m / std::max(n, 1));
  return e;
}

bool SamePose(const Pose& a, const Pose& b) { return a.matrix() == b.matrix(); }

TEST(OptimizationBa, OptionsAreChecked) {
  BaOptions o;
  o.max_iterations = 0;
  EXPECT_NE(test::InputErrorMessage([&] { BundleAdjuster{o}; }).find("ba.max_iterations"),
            std::string::npos);
  o = BaOptions();
  o.huber_delta = -1.0;
  EXPECT_NE(test::InputErrorMessage([&] { BundleAdjuster{o}; }).find("ba.huber_delta"),
            std::string::npos);
  BaProblem p;
  p.keyframes = {{KeyframeId(1), Pose::Identity(), false},
                 {KeyframeId(1), Pose::Identity(), false}};
  EXPECT_NE(
      test::InputErrorMessage([&] { BundleAdjuster(BaOptions()).Solve(&p); }).find("appears twice"),
      std::string::npos);
  BaProblem empty;
  const BaResult r = BundleAdjuster(BaOptions()).Solve(&empty);
  EXPECT_EQ(r.summary.termination, SolveTermination::kNotRun);
  EXPECT_FALSE(r.summary.usable);
}

TEST(OptimizationBa, GlobalBaRecoversPerturbedPosesAndReducesTheCost) {
  const Scene s = MakeStreet(20, 1500, 1.0, 1);
  NoiseSpec noise;
  noise.pose_sigma_m = 0.10;
  noise.pose_sigma_rad = 0.5 * M_PI / 180.0;
  noise.point_sigma_m = 0.20;
  BaProblem p = MakeProblem(s, noise, 2);
  const Pose first = p.keyframes[0].T_w_c;
  const PoseErrors before = Errors(p, s);
  const BaResult r = BundleAdjuster(BaOptions()).Solve(&p);
  const PoseErrors after = Errors(p, s);
  const BaSummary& m = r.summary;
  std::printf(
      "[ figure ] global BA 20 kf, %d landmarks, %d obs: cost %.4g -> %.4g, %d it, %s, "
      "%.1f ms; pose RMS %.4f -> %.4f m, max %.4f m, max rot %.4f deg\n",
      m.landmarks, m.observations, m.initial_cost, m.final_cost, m.iterations,
      SolveTerminationName(m.termination), m.time_ms, before.rms_m, after.rms_m, after.max_m,
      after.max_rad * 180.0 / M_PI);
  ASSERT_TRUE(m.usable) << m.message;
  EXPECT_EQ(m.termination, SolveTermination::kConverged);
  EXPECT_EQ(m.keyframes_free, 19);
  EXPECT_EQ(m.keyframes_fixed, 1);  // the gauge
  EXPECT_TRUE(SamePose(p.keyframes[0].T_w_c, first));
  EXPECT_LT(m.final_cost, 0.05 * m.initial_cost);  // down to the noise floor
  // 1 px noise: the final cost is about half the number of residual rows (chi-square).
  int rows = 0;
  for (const BaObservation& o : p.observations) rows += std::isfinite(o.u_right) ? 3 : 2;
  EXPECT_GT(m.final_cost, 0.3 * rows);
  EXPECT_LT(m.final_cost, 0.6 * rows);
  EXPECT_GT(before.rms_m, 0.08);
  EXPECT_LT(after.rms_m, 0.015);  // metres; measured 8 mm (points up to 60 m, 1 px noise)
  EXPECT_LT(after.max_rad, 0.05 * M_PI / 180.0);
  EXPECT_LT(m.outliers, 0.06 * m.observations);  // chi-square 95 %: about 5 % by chance
}

// The three linear solvers (ba.global_linear_solver) solve the same problem to the same poses:
// each is an exact method at convergence (ITERATIVE_SCHUR to its conjugate-gradient tolerance).
// Their names parse back, and a wrong one is a one-line error naming the key.
TEST(OptimizationBa, LinearSolversReachTheSamePosesAndParseByName) {
  const Scene s = MakeStreet(15, 1200, 1.0, 21);
  NoiseSpec noise;
  noise.pose_sigma_m = 0.10;
  noise.pose_sigma_rad = 0.5 * M_PI / 180.0;
  noise.point_sigma_m = 0.20;
  const BaProblem input = MakeProblem(s, noise, 22);
  std::vector<BaProblem> solved;
  for (BaLinearSolver solver : {BaLinearSolver::kSparseSchur, BaLinearSolver::kDenseSchur,
                                BaLinearSolver::kIterativeSchur}) {
    EXPECT_EQ(ParseBaLinearSolver(BaLinearSolverName(solver), "key"), solver);
    BaOptions o;
    o.linear_solver = solver;
    o.function_tolerance = 1e-12;
    o.max_iterations = 100;
    solved.push_back(input);
    const BaResult r = BundleAdjuster(o).Solve(&solved.back());
    ASSERT_TRUE(r.summary.usable) << BaLinearSolverName(solver) << ": " << r.summary.message;
    EXPECT_LT(Errors(solved.back(), s).rms_m, 0.015) << BaLinearSolverName(solver);
  }
  double apart_m = 0.0;
  for (std::size_t i = 1; i < solved.size(); ++i) {
    for (std::size_t k = 0; k < input.keyframes.size(); ++k) {
      apart_m = std::max(apart_m, (solved[i].keyframes[k].T_w_c.translation() -
                                   solved[0].keyframes[k].T_w_c.translation())
                                      .norm());
    }
  }
  std::printf("[ figure ] linear solvers: poses at most %.2g m apart\n", apart_m);
  EXPECT_LT(apart_m, 1e-4);
  EXPECT_NE(test::InputErrorMessage([] {
              ParseBaLinearSolver("cholesky", "ba.global_linear_solver");
            }).find("ba.global_linear_solver"),
            std::string::npos);
}

TEST(OptimizationBa, HuberLossAndRejectionHandleGrossOutliers) {
  const Scene s = MakeStreet(15, 1200, 1.0, 3);
  NoiseSpec noise;
  noise.pose_sigma_m = 0.05;
  noise.pose_sigma_rad = 0.3 * M_PI / 180.0;
  noise.point_sigma_m = 0.1;
  noise.outlier_share = 0.10;
  const BaProblem input = MakeProblem(s, noise, 4);
  // Default: Huber + one rejection round; Huber only; plain least squares (no loss, no rounds).
  BaProblem robust = input, huber_only = input, plain = input;
  const BaResult rr = BundleAdjuster(BaOptions()).Solve(&robust);
  BaOptions huber;
  huber.outlier_rounds = 0;
  const BaResult rh = BundleAdjuster(huber).Solve(&huber_only);
  BaOptions no_loss = huber;
  no_loss.huber_delta = 0.0;
  const BaResult rp = BundleAdjuster(no_loss).Solve(&plain);
  const PoseErrors er = Errors(robust, s), eh = Errors(huber_only, s), ep = Errors(plain, s);
  int corrupted = 0;
  const PinholeParams cam = Cam();
  for (const BaObservation& o : input.observations) {
    const Eigen::Vector3d q = s.T_w_c[static_cast<std::size_t>(o.keyframe.value())].inverse() *
                              s.points[static_cast<std::size_t>(o.landmark.value())];
    const Eigen::Vector2d uv(cam.fx * q.x() / q.z() + cam.cx, cam.fy * q.y() / q.z() + cam.cy);
    if ((uv - Eigen::Vector2d(o.u, o.v)).norm() > 10.0) ++corrupted;
  }
  std::printf(
      "[ figure ] 10 %% gross outliers (%d of %d obs): pose RMS Huber + rejection %.4f m "
      "(max rot %.4f deg, %d rejected), Huber only %.4f m (%.4f deg), plain least squares "
      "%.4f m (%.4f deg)\n",
      corrupted, rr.summary.observations, er.rms_m, er.max_rad * 180.0 / M_PI,
      rr.summary.observations_rejected, eh.rms_m, eh.max_rad * 180.0 / M_PI, ep.rms_m,
      ep.max_rad * 180.0 / M_PI);
  ASSERT_TRUE(rr.summary.usable);
  ASSERT_TRUE(rh.summary.usable);
  EXPECT_LT(eh.rms_m, 0.03);  // measured 2.2 cm; plain least squares 7.9 cm
  EXPECT_LT(eh.rms_m, 0.5 * ep.rms_m);
  EXPECT_LT(er.rms_m, eh.rms_m);
  // Rejected: the corrupted ones plus about 5 % chance outliers of the chi-square test.
  EXPECT_GT(rr.summary.observations_rejected, 0.9 * corrupted);
  EXPECT_LT(rr.summary.observations_rejected, corrupted + 0.08 * rr.summary.observations);
}

TEST(OptimizationBa, LocalWindowMovesOnlyTheWindowAndFlaggedKeyframesStay) {
  const Scene s = MakeStreet(20, 1500, 1.0, 5);
  NoiseSpec noise;
  noise.pose_sigma_m = 0.10;
  noise.pose_sigma_rad = 0.5 * M_PI / 180.0;
  noise.point_sigma_m = 0.0;
  noise.perturb_from_keyframe = 14;  // the window: keyframes 14..19 start perturbed
  BaProblem p = MakeProblem(s, noise, 6);
  // A flagged keyframe inside the window (at its true pose, so that the window can recover).
  p.keyframes[16].T_w_c = s.T_w_c[16];
  p.keyframes[16].fixed = true;
  const BaProblem input = p;
  BaOptions options;
  options.local_window_keyframes = 6;
  const BaResult r = BundleAdjuster(options).Solve(&p);
  ASSERT_TRUE(r.summary.usable) << r.summary.message;
  EXPECT_EQ(r.summary.keyframes_free, 5);
  EXPECT_GT(r.summary.keyframes_fixed, 1);  // older keyframes sharing landmarks, and 16
  for (int k = 0; k < 14; ++k) {
    EXPECT_TRUE(SamePose(p.keyframes[static_cast<std::size_t>(k)].T_w_c,
                         input.keyframes[static_cast<std::size_t>(k)].T_w_c))
        << "keyframe " << k;
  }
  EXPECT_TRUE(SamePose(p.keyframes[16].T_w_c, input.keyframes[16].T_w_c));
  // Landmarks not seen from the window are not touched.
  int untouched = 0;
  for (std::size_t i = 0; i < p.landmarks.size(); ++i) {
    bool seen_in_window = false;
    for (const BaObservation& o : p.observations) {
      if (o.landmark == p.landmarks[i].id && o.keyframe.value() >= 14) seen_in_window = true;
    }
    if (!seen_in_window) {
      EXPECT_EQ(p.landmarks[i].p_w, input.landmarks[i].p_w);
      ++untouched;
    }
  }
  EXPECT_GT(untouched, 0);
  // The free window keyframes recover.
  BaProblem window_only = p;
  window_only.keyframes.erase(window_only.keyframes.begin() + 16);
  const PoseErrors before = Errors(input, s, 14), after = Errors(window_only, s, 14);
  std::printf(
      "[ figure ] local BA window 6 (one flagged fixed): window pose RMS %.4f -> %.4f m, "
      "%d fixed taking part, %.1f ms\n",
      before.rms_m, after.rms_m, r.summary.keyframes_fixed, r.summary.time_ms);
  EXPECT_LT(after.rms_m, 0.1 * before.rms_m);
}

TEST(OptimizationBa, RaisedAbortFlagStopsTheSolveAndNothingIsWrittenBack) {
  const Scene s = MakeStreet(20, 1500, 1.0, 7);
  NoiseSpec noise;
  noise.pose_sigma_m = 0.1;
  noise.point_sigma_m = 0.2;
  BaProblem p = MakeProblem(s, noise, 8);
  const BaProblem input = p;
  std::atomic<bool> abort{true};
  const BaResult r = BundleAdjuster(BaOptions()).Solve(&p, &abort);
  EXPECT_EQ(r.summary.termination, SolveTermination::kAborted);
  EXPECT_FALSE(r.summary.usable);
  EXPECT_LE(r.summary.iterations, 1);
  for (std::size_t k = 0; k < p.keyframes.size(); ++k) {
    EXPECT_TRUE(SamePose(p.keyframes[k].T_w_c, input.keyframes[k].T_w_c));
  }
  for (std::size_t i = 0; i < p.landmarks.size(); ++i) {
    EXPECT_EQ(p.landmarks[i].p_w, input.landmarks[i].p_w);
  }
}

TEST(OptimizationBa, TimeBudgetEndsTheSolveWithAUsablePartialResult) {
  const Scene s = MakeStreet(20, 1500, 1.0, 7);
  NoiseSpec noise;
  noise.pose_sigma_m = 0.1;
  noise.point_sigma_m = 0.2;
  BaProblem p = MakeProblem(s, noise, 8);
  BaOptions options;
  options.max_solver_time_s = 1e-3;  // used up before or right after the first iteration
  options.outlier_rounds = 0;
  const BaResult r = BundleAdjuster(options).Solve(&p);
  EXPECT_EQ(r.summary.termination, SolveTermination::kMaxIterations);
  // Out of budget is not a failure: the (partial) result is usable and written back.
  EXPECT_TRUE(r.summary.usable);
  EXPECT_LE(r.summary.iterations, 2);  // 8 without the budget
  EXPECT_LE(r.summary.final_cost, r.summary.initial_cost);
}

TEST(OptimizationBa, AbortFlagRaisedFromAnotherThreadStopsARunningSolve) {
  const Scene s = MakeStreet(60, 4000, 1.0, 9);
  NoiseSpec noise;
  noise.pose_sigma_m = 0.2;
  noise.pose_sigma_rad = 1.0 * M_PI / 180.0;
  noise.point_sigma_m = 0.3;
  BaProblem p = MakeProblem(s, noise, 10);
  const BaProblem input = p;
  BaOptions options;
  options.max_iterations = 500;
  options.function_tolerance = 1e-16;  // would run long without the flag
  std::atomic<bool> abort{false};
  std::thread raiser([&abort] {
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    abort.store(true, std::memory_order_release);
  });
  const BaResult r = BundleAdjuster(options).Solve(&p, &abort);
  raiser.join();
  std::printf("[ figure ] abort from another thread after 30 ms: %s after %d iterations, %.1f ms\n",
              SolveTerminationName(r.summary.termination), r.summary.iterations, r.summary.time_ms);
  EXPECT_EQ(r.summary.termination, SolveTermination::kAborted);
  EXPECT_FALSE(r.summary.usable);
  EXPECT_LT(r.summary.iterations, options.max_iterations);
  for (std::size_t k = 0; k < p.keyframes.size(); ++k) {
    EXPECT_TRUE(SamePose(p.keyframes[k].T_w_c, input.keyframes[k].T_w_c));
  }
}

// abort_keeps_progress (the pipeline's local BA): the flag ends the solve at its last iterate,
// which is kept. Raised before the start: usable, nothing moves. Raised from another thread
// during the solve (after 0.3 s; 1.2 or 4.8 s when no step was finished by then): the result is
// exactly that of a solve capped at the same number of iterations (whatever the machine's speed
// made it), and the steps taken brought the poses closer to the ground truth.
TEST(OptimizationBa, AbortWithKeepProgressWritesBackTheIterationsSoFar) {
  const Scene s = MakeStreet(60, 4000, 1.0, 9);
  NoiseSpec noise;
  noise.pose_sigma_m = 0.2;
  noise.pose_sigma_rad = 1.0 * M_PI / 180.0;
  noise.point_sigma_m = 0.3;
  BaOptions options;
  options.max_iterations = 500;
  options.function_tolerance = 1e-16;  // runs long without the flag
  options.outlier_rounds = 0;
  options.abort_keeps_progress = true;
  {
    BaProblem p = MakeProblem(s, noise, 10);
    const BaProblem input = p;
    std::atomic<bool> abort{true};
    const BaResult r = BundleAdjuster(options).Solve(&p, &abort);
    EXPECT_EQ(r.summary.termination, SolveTermination::kAborted);
    EXPECT_TRUE(r.summary.usable);
    EXPECT_LE(r.summary.iterations, 1);  // Ceres counts iteration 0 (the start) as a step
    for (std::size_t k = 0; k < p.keyframes.size(); ++k) {
      // Written back through the parameter blocks: equal up to the quaternion round trip.
      EXPECT_LT((p.keyframes[k].T_w_c.matrix() - input.keyframes[k].T_w_c.matrix()).norm(), 1e-9);
    }
  }
  // Raised after 0.3 s, or later when the (loaded) machine had not finished one step by then.
  const BaProblem input = MakeProblem(s, noise, 10);
  BaProblem p;
  BaResult r;
  int delay_ms = 300;
  for (int attempt = 0; attempt < 3; ++attempt, delay_ms *= 4) {
    p = input;
    std::atomic<bool> abort{false};
    std::thread raiser([&abort, delay_ms] {
      std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
      abort.store(true, std::memory_order_release);
    });
    r = BundleAdjuster(options).Solve(&p, &abort);
    raiser.join();
    if (r.summary.iterations >= 2) break;
  }
  EXPECT_EQ(r.summary.termination, SolveTermination::kAborted);
  EXPECT_TRUE(r.summary.usable);
  EXPECT_LT(r.summary.iterations, options.max_iterations);
  EXPECT_LE(r.summary.final_cost, r.summary.initial_cost);
  // The same problem capped at the iterations the stopped solve made (iteration 0 included).
  BaProblem capped = input;
  BaOptions capped_options = options;
  capped_options.max_iterations = std::max(1, r.summary.iterations - 1);
  const BaResult rc = BundleAdjuster(capped_options).Solve(&capped);
  const PoseErrors before = Errors(input, s, 1), after = Errors(p, s, 1);
  std::printf(
      "[ figure ] abort with keep-progress after %.1f s: %d iterations (capped: %d), cost %.1f "
      "-> %.1f, pose RMS %.4f -> %.4f m, %.0f ms\n",
      1e-3 * delay_ms, r.summary.iterations, rc.summary.iterations, r.summary.initial_cost,
      r.summary.final_cost, before.rms_m, after.rms_m, r.summary.time_ms);
  if (r.summary.iterations >= 2) {
    ASSERT_EQ(rc.summary.iterations, r.summary.iterations);
    for (std::size_t k = 0; k < p.keyframes.size(); ++k) {
      EXPECT_LT((p.keyframes[k].T_w_c.matrix() - capped.keyframes[k].T_w_c.matrix()).norm(), 1e-9)
          << k;
    }
    EXPECT_LT(after.rms_m, 0.5 * before.rms_m);  // one step: 0.32 -> 0.02 m
  } else {
    // The machine was too slow for one step in 4.8 s: nothing moved.
    EXPECT_LT(std::abs(after.rms_m - before.rms_m), 1e-9);
  }
}

TEST(OptimizationBa, KeyframeCovarianceMatchesTheMonteCarloSpread) {
  const Scene s = MakeStreet(6, 500, 1.0, 11);
  constexpr int kTrials = 50;
  const std::size_t probe = 5;  // the last keyframe: the largest uncertainty w.r.t. the gauge
  BaOptions options;
  options.huber_delta = 0.0;  // Gaussian noise: plain least squares, the covariance's model
  options.outlier_rounds = 0;
  options.compute_covariance = true;
  Matrix6d reported = Matrix6d::Zero();
  std::vector<Vector6d> errors;
  for (int t = 0; t < kTrials; ++t) {
    NoiseSpec noise;  // pixel noise 1 px, start at ground truth
    BaProblem p = MakeProblem(s, noise, 100 + static_cast<unsigned>(t));
    BaOptions o = options;
    o.compute_covariance = (t == 0);
    const BaResult r = BundleAdjuster(o).Solve(&p);
    ASSERT_TRUE(r.summary.usable);
    if (t == 0) {
      ASSERT_TRUE(r.summary.covariance_ok);
      ASSERT_EQ(r.covariances.size(), 5u);
      EXPECT_EQ(r.covariances.back().keyframe, KeyframeId(5));
      reported = r.covariances.back().covariance;
      std::printf("[ figure ] covariance of 5 keyframes: %.1f ms\n", r.summary.covariance_ms);
    }
    // T_true = T_est ⊞ xi
    errors.push_back(BoxMinus(s.T_w_c[probe], p.keyframes[probe].T_w_c));
  }
  Vector6d mean = Vector6d::Zero();
  for (const Vector6d& e : errors) mean += e;
  mean /= kTrials;
  Matrix6d empirical = Matrix6d::Zero();
  for (const Vector6d& e : errors) empirical += (e - mean) * (e - mean).transpose();
  empirical /= (kTrials - 1);
  EXPECT_LT((reported - reported.transpose()).norm(), 1e-9 * reported.norm());
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Matrix6d>(reported).eigenvalues().minCoeff(), 0.0);
  double lo = 1e9, hi = 0.0;
  for (int a = 0; a < 6; ++a) {
    const double ratio = std::sqrt(empirical(a, a) / reported(a, a));
    lo = std::min(lo, ratio);
    hi = std::max(hi, ratio);
  }
  std::printf(
      "[ figure ] Monte-Carlo (%d trials, 1 px): empirical sigma / reported sigma in "
      "[%.2f, %.2f]; reported sigma rot %.3g %.3g %.3g rad, trans %.3g %.3g %.3g m\n",
      kTrials, lo, hi, std::sqrt(reported(0, 0)), std::sqrt(reported(1, 1)),
      std::sqrt(reported(2, 2)), std::sqrt(reported(3, 3)), std::sqrt(reported(4, 4)),
      std::sqrt(reported(5, 5)));
  EXPECT_GT(lo, 0.65);
  EXPECT_LT(hi, 1.5);
}

TEST(OptimizationBa, GlobalBaOver100StreetKeyframesTiming) {
  const Scene s = MakeStreet(100, 6000, 1.0, 13);
  NoiseSpec noise;
  noise.pose_sigma_m = 0.05;
  noise.pose_sigma_rad = 0.2 * M_PI / 180.0;
  noise.point_sigma_m = 0.1;
  BaProblem global = MakeProblem(s, noise, 14);
  BaProblem local = global;
  const PoseErrors before = Errors(global, s);
  const BaResult r = BundleAdjuster(BaOptions()).Solve(&global);
  BaOptions lo;
  lo.local_window_keyframes = 10;
  const BaResult rl = BundleAdjuster(lo).Solve(&local);
  const PoseErrors after = Errors(global, s);
  std::printf(
      "[ figure ] BaStats global BA 100 kf, %d landmarks, %d obs: %.0f ms (build %.0f, solver "
      "%.0f, "
      "linear solver %.0f, jacobians %.0f), %d it (%.1f ms/it), %s; pose RMS %.4f -> %.4f "
      "m | local BA window 10: %d free, %d fixed, %d obs, %.0f ms, %d it\n",
      r.summary.landmarks, r.summary.observations, r.summary.time_ms, r.summary.build_ms,
      r.summary.solver_ms, r.summary.linear_solver_ms, r.summary.jacobian_ms, r.summary.iterations,
      r.summary.solver_ms / std::max(1, r.summary.iterations),
      SolveTerminationName(r.summary.termination), before.rms_m, after.rms_m,
      rl.summary.keyframes_free, rl.summary.keyframes_fixed, rl.summary.observations,
      rl.summary.time_ms, rl.summary.iterations);
  ASSERT_TRUE(r.summary.usable);
  ASSERT_TRUE(rl.summary.usable);
  EXPECT_LT(after.rms_m, 0.2 * before.rms_m);
}

// Not part of the suite (about 40 s): run with --gtest_also_run_disabled_tests to compare the
// linear solvers on the 100-keyframe street (docs/optimization.md).
TEST(OptimizationBa, DISABLED_LinearSolverComparison100Keyframes) {
  const Scene s = MakeStreet(100, 6000, 1.0, 13);
  NoiseSpec noise;
  noise.pose_sigma_m = 0.05;
  noise.pose_sigma_rad = 0.2 * M_PI / 180.0;
  noise.point_sigma_m = 0.1;
  const BaProblem input = MakeProblem(s, noise, 14);
  const std::pair<BaLinearSolver, const char*> solvers[] = {
      {BaLinearSolver::kSparseSchur, "SPARSE_SCHUR"},
      {BaLinearSolver::kDenseSchur, "DENSE_SCHUR"},
      {BaLinearSolver::kIterativeSchur, "ITERATIVE_SCHUR"}};
  for (const auto& [solver, name] : solvers) {
    for (int window : {0, 10}) {
      BaProblem p = input;
      BaOptions o;
      o.linear_solver = solver;
      o.local_window_keyframes = window;
      o.analytic_jacobians = std::getenv("DG_BA_ANALYTIC") != nullptr;
      const std::clock_t cpu_start = std::clock();  // CPU time: less sensitive to the load
      const BaResult r = BundleAdjuster(o).Solve(&p);
      const double cpu_ms = 1e3 * static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
      std::printf(
          "[ figure ] %s window %d: CPU %.0f ms; wall %.0f ms total, build %.0f, solver %.0f "
          "(linear %.0f, "
          "jacobians %.0f), %d it, cost %.6g, pose RMS %.4f m\n",
          name, window, cpu_ms, r.summary.time_ms, r.summary.build_ms, r.summary.solver_ms,
          r.summary.linear_solver_ms, r.summary.jacobian_ms, r.summary.iterations,
          r.summary.final_cost, Errors(p, s).rms_m);
      EXPECT_TRUE(r.summary.usable);
    }
  }
}

}  // namespace
}  // namespace dg::optimization
