// The BA thread's landmark state (app/ba_landmarks.h): culling the landmarks one keyframe sees
// changes no solve (a global BA over a perturbed synthetic street gives the same poses to 1e-6 m
// with and without them), keeps every landmark two keyframes see, and the bookkeeping (held
// landmarks only, a loop's extra observation, the problem's window) is checked by hand.

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>

#include "app/ba_landmarks.h"

namespace dg::pipeline {
namespace {

using optimization::BaObservation;

optimization::PinholeParams Cam() { return {400.0, 400.0, 320.0, 240.0, 0.5}; }

// Projects p_w into keyframe k (T_w_c) with pixel noise; mono when `mono`. False when the point is
// not in front (1-40 m) or outside the 640x480 image.
bool Observe(const Pose& T_w_c, const Eigen::Vector3d& p_w, std::int64_t k, std::int64_t l,
             bool mono, double sigma_px, std::mt19937* rng, BaObservation* ob) {
  const optimization::PinholeParams c = Cam();
  const Eigen::Vector3d q = T_w_c.inverse() * p_w;
  if (q.z() < 1.0 || q.z() > 40.0) return false;
  const double u = c.fx * q.x() / q.z() + c.cx, v = c.fy * q.y() / q.z() + c.cy;
  const double u_r = u - c.fx * c.baseline_m / q.z();
  if (u < 0.0 || u_r < 0.0 || u > 639.0 || v < 0.0 || v > 479.0) return false;
  std::normal_distribution<double> n(0.0, sigma_px);
  ob->keyframe = KeyframeId(k);
  ob->landmark = LandmarkId(l);
  ob->u = u + n(*rng);
  ob->v = v + n(*rng);
  ob->u_right = mono ? NAN : u_r + n(*rng);
  ob->sigma_px = sigma_px;
  return true;
}

TEST(BaLandmarks, CullingSingleViewLandmarksChangesNoSolve) {
  constexpr int kKeyframes = 12, kShared = 400, kSinglePerKeyframe = 40;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::normal_distribution<double> n01(0.0, 1.0);
  // Ground truth: the camera drives along +z, 1 m per keyframe, with a little yaw.
  std::vector<Pose> gt;
  for (int k = 0; k < kKeyframes; ++k) {
    Pose T = Pose::Identity();
    T.linear() = Eigen::AngleAxisd(0.05 * std::sin(0.4 * k), Eigen::Vector3d::UnitY()).matrix();
    T.translation() = Eigen::Vector3d(0.3 * std::sin(0.3 * k), 0.0, 1.0 * k);
    gt.push_back(T);
  }
  // Shared points on two walls, seen from several keyframes; single-view points, each placed in
  // front of one keyframe and observed by it only (ids from 10 000).
  std::vector<std::vector<BaObservation>> observations(kKeyframes);
  std::vector<std::pair<LandmarkId, Eigen::Vector3d>> initial;
  std::size_t shared_kept = 0;
  for (int i = 0; i < kShared; ++i) {
    const double side = u01(rng) < 0.5 ? -1.0 : 1.0;
    const Eigen::Vector3d p(side * (4.0 + 2.0 * u01(rng)), -3.0 + 4.5 * u01(rng),
                            2.0 + 22.0 * u01(rng));
    std::vector<BaObservation> seen;
    for (int k = 0; k < kKeyframes; ++k) {
      BaObservation ob;
      if (Observe(gt[k], p, k, i, (i + k) % 5 == 0, 0.5, &rng, &ob)) seen.push_back(ob);
    }
    if (seen.size() < 2) continue;
    ++shared_kept;
    for (const BaObservation& ob : seen) observations[ob.keyframe.value()].push_back(ob);
    initial.emplace_back(LandmarkId(i), p + 0.1 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)));
  }
  std::size_t singles = 0;
  for (int k = 0; k < kKeyframes; ++k) {
    for (int j = 0; j < kSinglePerKeyframe; ++j) {
      const double z = 3.0 + 20.0 * u01(rng);
      const Eigen::Vector3d q((u01(rng) - 0.5) * z, (u01(rng) - 0.5) * 0.7 * z, z);
      const std::int64_t id = 10000 + k * kSinglePerKeyframe + j;
      BaObservation ob;
      ASSERT_TRUE(Observe(gt[k], gt[k] * q, k, id, j % 4 == 0, 0.5, &rng, &ob));
      observations[k].push_back(ob);
      initial.emplace_back(LandmarkId(id),
                           gt[k] * q + 0.3 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)));
      ++singles;
    }
  }
  ASSERT_GT(shared_kept, 150u);
  // Perturbed poses (keyframe 0 is the gauge).
  std::vector<std::pair<KeyframeId, Pose>> poses;
  for (int k = 0; k < kKeyframes; ++k) {
    Pose T = gt[k];
    if (k > 0) {
      T.translation() += 0.05 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
      T.linear() =
          T.linear() * Eigen::AngleAxisd(0.005 * n01(rng), Eigen::Vector3d::UnitX()).matrix();
    }
    poses.emplace_back(KeyframeId(k), T);
  }

  BaLandmarks all, culled;
  for (const auto& [id, p] : initial) {
    all.Set(id, p);
    culled.Set(id, p);
  }
  for (int k = 0; k < kKeyframes; ++k) {
    all.AddKeyframe(KeyframeId(k), observations[k]);
    culled.AddKeyframe(KeyframeId(k), observations[k]);
  }
  std::size_t dropped = 0;
  for (int k = 0; k < kKeyframes; ++k) dropped += culled.CullSingleView(KeyframeId(k));
  EXPECT_EQ(dropped, singles);  // every single-view landmark, no shared one
  EXPECT_EQ(culled.size(), shared_kept);
  EXPECT_EQ(all.size(), shared_kept + singles);

  optimization::BaOptions options;  // global
  options.function_tolerance = 1e-14;
  options.max_iterations = 200;
  options.outlier_rounds = 0;
  optimization::BaProblem with = all.Problem(poses, 0, Cam());
  optimization::BaProblem without = culled.Problem(poses, 0, Cam());
  EXPECT_EQ(with.landmarks.size(), shared_kept + singles);
  EXPECT_EQ(without.landmarks.size(), shared_kept);
  EXPECT_EQ(with.observations.size(), without.observations.size() + singles);
  const optimization::BundleAdjuster ba(options);
  ASSERT_TRUE(ba.Solve(&with).summary.usable);
  ASSERT_TRUE(ba.Solve(&without).summary.usable);
  ASSERT_EQ(with.keyframes.size(), without.keyframes.size());
  double diff_m = 0.0, diff_rad = 0.0, moved_m = 0.0, error_m = 0.0;
  for (std::size_t k = 0; k < with.keyframes.size(); ++k) {
    const Pose& a = with.keyframes[k].T_w_c;
    const Pose& b = without.keyframes[k].T_w_c;
    diff_m = std::max(diff_m, (a.translation() - b.translation()).norm());
    diff_rad = std::max(diff_rad, Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle());
    moved_m = std::max(moved_m, (a.translation() - poses[k].second.translation()).norm());
    error_m = std::max(error_m, (a.translation() - gt[k].translation()).norm());
  }
  std::printf(
      "[ figure ] poses with vs without the single-view landmarks: %.2e m, %.2e rad; "
      "the solve moved them up to %.3f m, error to ground truth %.4f m\n",
      diff_m, diff_rad, moved_m, error_m);
  EXPECT_GT(moved_m, 0.03);  // the solve did something ...
  EXPECT_LT(error_m, 0.02);  // ... right ...
  EXPECT_LT(diff_m, 1e-6);   // ... and the same without the culled landmarks
  EXPECT_LT(diff_rad, 1e-7);
}

BaObservation Ob(std::int64_t k, std::int64_t l) {
  BaObservation ob;
  ob.keyframe = KeyframeId(k);
  ob.landmark = LandmarkId(l);
  ob.u = 100.0 + static_cast<double>(l);
  ob.v = 50.0;
  return ob;
}

TEST(BaLandmarks, HeldLandmarksOnlyALoopObservationAndTheProblemWindow) {
  BaLandmarks b;
  b.Set(LandmarkId(1), {0.0, 0.0, 5.0});
  b.Set(LandmarkId(2), {1.0, 0.0, 5.0});
  b.AddKeyframe(KeyframeId(0), {Ob(0, 1), Ob(0, 2), Ob(0, 3)});  // 3 is not held: dropped
  EXPECT_THROW(b.AddKeyframe(KeyframeId(0), {}), std::logic_error);
  EXPECT_EQ(b.dropped_observations(), 1u);
  EXPECT_FALSE(b.AddObservation(Ob(0, 3)));  // not held
  EXPECT_FALSE(b.AddObservation(Ob(9, 1)));  // unknown keyframe
  b.AddKeyframe(KeyframeId(1), {Ob(1, 2)});
  // Landmark 1 is seen by keyframe 0 only, until a loop adds keyframe 1's observation of it.
  EXPECT_TRUE(b.AddObservation(Ob(1, 1)));
  EXPECT_EQ(b.CullSingleView(KeyframeId(0)), 0u);
  b.Set(LandmarkId(4), {0.0, 1.0, 5.0});
  b.AddKeyframe(KeyframeId(2), {Ob(2, 4), Ob(2, 2)});
  EXPECT_EQ(b.CullSingleView(KeyframeId(2)), 1u);  // 4 only
  EXPECT_FALSE(b.Contains(LandmarkId(4)));
  EXPECT_TRUE(b.Contains(LandmarkId(2)));
  EXPECT_EQ(b.size(), 2u);

  const std::vector<std::pair<KeyframeId, Pose>> poses = {{KeyframeId(0), Pose::Identity()},
                                                          {KeyframeId(1), Pose::Identity()},
                                                          {KeyframeId(2), Pose::Identity()}};
  // Keyframe 2 free: it sees landmark 2 (4 went), which keyframes 0 and 1 see too.
  const optimization::BaProblem p = b.Problem(poses, 2, Cam());
  ASSERT_EQ(p.landmarks.size(), 1u);
  EXPECT_EQ(p.landmarks[0].id, LandmarkId(2));
  ASSERT_EQ(p.keyframes.size(), 3u);
  EXPECT_TRUE(p.keyframes[0].fixed);
  EXPECT_FALSE(p.keyframes[2].fixed);
  EXPECT_EQ(p.observations.size(), 3u);  // 0-2, 1-2, 2-2
  // Keyframe 1 free: landmarks 1 and 2, observed by keyframes 0, 1 and 2.
  EXPECT_EQ(b.Problem(poses, 1, Cam()).observations.size(), 5u);

  // The landmarks follow their first observer (keyframe 0) by its correction.
  Pose correction = Pose::Identity();
  correction.translation() = Eigen::Vector3d(1.0, 0.0, 0.0);
  b.MoveWithFirstObserver({{0, correction}});
  const optimization::BaProblem moved = b.Problem(poses, 0, Cam());
  for (const auto& l : moved.landmarks) {
    EXPECT_DOUBLE_EQ(l.p_w.x(), l.id == LandmarkId(1) ? 1.0 : 2.0);
  }

  // Tracks: landmarks 1 and 2 in 2 and 3 keyframes, plus the one culled.
  const BaLandmarks::TrackStats t = b.Tracks(1);
  EXPECT_EQ(t.landmarks, 3u);
  EXPECT_DOUBLE_EQ(t.mean_keyframes, 2.0);
  EXPECT_EQ(t.max, 3u);
  EXPECT_EQ(t.observations, 5u);
}

}  // namespace
}  // namespace dg::pipeline
