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
#include <unordered_map>

#include "app/ba_landmarks.h"

namespace dg::pipeline {
namespace {

using optimization::BaObservation;

optimization::PinholeParams Cam() { return {400.0, 400.0, 320.0, 240.0, 0.5}; }

// Projects p_w into keyframe k (T_w_c) with pixel noise; mono when `mono`. False when the point is
// not in front (1 m to max_depth_m) or outside the 640x480 image.
bool Observe(const Pose& T_w_c, const Eigen::Vector3d& p_w, std::int64_t k, std::int64_t l,
             bool mono, double sigma_px, std::mt19937* rng, BaObservation* ob,
             double max_depth_m = 40.0) {
  const optimization::PinholeParams c = Cam();
  const Eigen::Vector3d q = T_w_c.inverse() * p_w;
  if (q.z() < 1.0 || q.z() > max_depth_m) return false;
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

// A synthetic street: the camera drives along +z, 1 m per keyframe, with a little yaw; shared
// points on two walls seen from several keyframes (kept when two or more see them) and
// single-view points, each in front of one keyframe and observed by it only (ids from 10 000);
// landmarks start perturbed, and so do the poses (keyframe 0 is the gauge).
struct Street {
  std::vector<Pose> gt;
  std::vector<std::vector<BaObservation>> observations;  // per keyframe
  std::vector<std::pair<LandmarkId, Eigen::Vector3d>> initial;
  std::vector<std::pair<KeyframeId, Pose>> poses;
  std::size_t shared_kept = 0;
  std::size_t singles = 0;
};

// With lap_keyframes > 0 the drive starts again from the beginning every lap_keyframes keyframes
// (keyframe k is where keyframe k mod lap_keyframes was, with its own noise): laps that see the
// same points, as a loop closure gives them.
Street MakeStreet(int keyframes, int shared, int singles_per_keyframe, double max_depth_m = 40.0,
                  int lap_keyframes = 0) {
  Street st;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::normal_distribution<double> n01(0.0, 1.0);
  const int span = lap_keyframes > 0 ? std::min(lap_keyframes, keyframes) : keyframes;
  for (int k = 0; k < keyframes; ++k) {
    const int place = k % span;
    Pose T = Pose::Identity();
    T.linear() = Eigen::AngleAxisd(0.05 * std::sin(0.4 * place), Eigen::Vector3d::UnitY()).matrix();
    T.translation() = Eigen::Vector3d(0.3 * std::sin(0.3 * place), 0.0, 1.0 * place);
    st.gt.push_back(T);
  }
  st.observations.resize(static_cast<std::size_t>(keyframes));
  for (int i = 0; i < shared; ++i) {
    const double side = u01(rng) < 0.5 ? -1.0 : 1.0;
    const Eigen::Vector3d p(side * (4.0 + 2.0 * u01(rng)), -3.0 + 4.5 * u01(rng),
                            2.0 + (span + 10.0) * u01(rng));
    std::vector<BaObservation> seen;
    for (int k = 0; k < keyframes; ++k) {
      BaObservation ob;
      if (Observe(st.gt[k], p, k, i, (i + k) % 5 == 0, 0.5, &rng, &ob, max_depth_m))
        seen.push_back(ob);
    }
    if (seen.size() < 2) continue;
    ++st.shared_kept;
    for (const BaObservation& ob : seen) st.observations[ob.keyframe.value()].push_back(ob);
    st.initial.emplace_back(LandmarkId(i), p + 0.1 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)));
  }
  for (int k = 0; k < keyframes; ++k) {
    Pose T = st.gt[k];
    if (k > 0) {
      T.translation() += 0.05 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
      T.linear() =
          T.linear() * Eigen::AngleAxisd(0.005 * n01(rng), Eigen::Vector3d::UnitX()).matrix();
    }
    st.poses.emplace_back(KeyframeId(k), T);
  }
  // A single-view landmark starts where its keyframe (at its start pose) measured it, as the
  // tracker makes them: the stereo point of its observation, or its ray at the true depth (mono).
  const optimization::PinholeParams c = Cam();
  for (int k = 0; k < keyframes; ++k) {
    for (int j = 0; j < singles_per_keyframe; ++j) {
      const double z = 3.0 + (std::min(max_depth_m, 23.0) - 3.0) * u01(rng);
      const Eigen::Vector3d q((u01(rng) - 0.5) * z, (u01(rng) - 0.5) * 0.7 * z, z);
      const std::int64_t id = 10000 + k * singles_per_keyframe + j;
      BaObservation ob;
      EXPECT_TRUE(Observe(st.gt[k], st.gt[k] * q, k, id, j % 4 == 0, 0.5, &rng, &ob));
      st.observations[k].push_back(ob);
      const double zm = std::isnan(ob.u_right) ? z : c.fx * c.baseline_m / (ob.u - ob.u_right);
      const Eigen::Vector3d p_c((ob.u - c.cx) * zm / c.fx, (ob.v - c.cy) * zm / c.fy, zm);
      st.initial.emplace_back(LandmarkId(id), st.poses[k].second * p_c);
      ++st.singles;
    }
  }
  return st;
}

// Leaving out (Problem) or culling (CullSingleView) the landmarks one keyframe sees changes no
// solve: the poses of a global BA with them, built by hand, and without them agree to 1e-6 m;
// and MoveSingleView puts each such landmark where the solve with it did.
TEST(BaLandmarks, CullingSingleViewLandmarksChangesNoSolve) {
  constexpr int kKeyframes = 12;
  const Street st = MakeStreet(kKeyframes, 400, 40);
  const std::vector<Pose>& gt = st.gt;
  const auto& observations = st.observations;
  const auto& initial = st.initial;
  const auto& poses = st.poses;
  const std::size_t shared_kept = st.shared_kept, singles = st.singles;
  ASSERT_GT(shared_kept, 150u);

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
  // The reference: every landmark and observation, by hand.
  optimization::BaProblem with;
  with.camera = Cam();
  for (int k = 0; k < kKeyframes; ++k) {
    with.keyframes.push_back({poses[k].first, poses[k].second, k == 0});
    for (const BaObservation& ob : observations[k]) with.observations.push_back(ob);
  }
  for (const auto& [id, p] : initial) with.landmarks.push_back({id, p, false});
  optimization::BaProblem without = all.Problem(poses, 0, Cam());
  const optimization::BaProblem without_culled = culled.Problem(poses, 0, Cam());
  EXPECT_EQ(with.landmarks.size(), shared_kept + singles);
  EXPECT_EQ(without.landmarks.size(), shared_kept);
  EXPECT_EQ(with.observations.size(), without.observations.size() + singles);
  EXPECT_EQ(without_culled.landmarks.size(), without.landmarks.size());
  EXPECT_EQ(without_culled.observations.size(), without.observations.size());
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

  // The single-view landmarks follow their keyframe's correction to where the solve with them
  // put them (mono ones anywhere on their ray: compared in the image, as their residual).
  all.Update(without);
  for (std::size_t k = 0; k < without.keyframes.size(); ++k) {
    all.MoveSingleView(without.keyframes[k].id,
                       without.keyframes[k].T_w_c * poses[k].second.inverse());
  }
  std::unordered_map<std::int64_t, Eigen::Vector3d> moved;
  for (const auto& [id, p] : all.All()) moved[id.value()] = p;
  std::unordered_map<std::int64_t, Eigen::Vector3d> solved;
  for (const auto& l : with.landmarks) solved[l.id.value()] = l.p_w;
  double single_m = 0.0, single_px = 0.0;
  const optimization::PinholeParams c = Cam();
  for (int k = 0; k < kKeyframes; ++k) {
    const Pose T_c_w = with.keyframes[static_cast<std::size_t>(k)].T_w_c.inverse();
    for (const BaObservation& ob : observations[k]) {
      if (ob.landmark.value() < 10000) continue;
      const Eigen::Vector3d a = T_c_w * moved.at(ob.landmark.value());
      const Eigen::Vector3d b = T_c_w * solved.at(ob.landmark.value());
      if (std::isnan(ob.u_right)) {
        single_px = std::max(single_px, (Eigen::Vector2d(a.x() / a.z(), a.y() / a.z()) -
                                         Eigen::Vector2d(b.x() / b.z(), b.y() / b.z()))
                                                .norm() *
                                            c.fx);
      } else {
        single_m = std::max(single_m, (a - b).norm());
      }
    }
  }
  std::printf(
      "[ figure ] single-view landmarks moved with their keyframe vs solved: %.2e m "
      "(stereo), %.2e px (mono)\n",
      single_m, single_px);
  EXPECT_LT(single_m, 1e-4);
  EXPECT_LT(single_px, 1e-4);
}

TEST(BaLandmarks, GlobalBaChunksCoverEveryKeyframeWithHalfOverlap) {
  using Chunks = std::vector<std::pair<std::size_t, std::size_t>>;
  EXPECT_EQ(GlobalBaChunks(10, 0), (Chunks{{0, 10}}));  // no bound
  EXPECT_EQ(GlobalBaChunks(10, 10), (Chunks{{0, 10}}));
  EXPECT_EQ(GlobalBaChunks(10, 4), (Chunks{{0, 4}, {2, 6}, {4, 8}, {6, 10}}));
  EXPECT_EQ(GlobalBaChunks(11, 4), (Chunks{{0, 4}, {2, 6}, {4, 8}, {6, 10}, {8, 11}}));
  EXPECT_EQ(GlobalBaChunks(5, 3), (Chunks{{0, 3}, {1, 4}, {2, 5}}));  // stride 1
  EXPECT_EQ(GlobalBaChunks(0, 4), (Chunks{{0, 0}}));
}

// A BaLandmarks holding the street's landmarks and every keyframe's observations.
BaLandmarks Loaded(const Street& st) {
  BaLandmarks b;
  for (const auto& [id, p] : st.initial) b.Set(id, p);
  for (std::size_t k = 0; k < st.observations.size(); ++k)
    b.AddKeyframe(KeyframeId(static_cast<std::int64_t>(k)), st.observations[k]);
  return b;
}

// A global BA run to convergence, so that solves of the same problem can be compared.
optimization::BundleAdjuster ConvergedGlobalBa() {
  optimization::BaOptions options;  // global
  options.function_tolerance = 1e-12;
  options.max_iterations = 100;
  return optimization::BundleAdjuster(options);
}

// The bounded final BA (ba.global_max_keyframes): chunks of 10 free keyframes over a 36-keyframe
// street, each from the previous chunks' solution, end within a few millimetres of one global
// solve — both far closer to the ground truth than the perturbed start — and a chunk's problem
// frees its keyframes only.
TEST(BaLandmarks, ChunkedGlobalBaMatchesOneGlobalSolve) {
  constexpr int kKeyframes = 36;
  const Street st = MakeStreet(kKeyframes, 2000, 10, 12.0);  // each point in view for ~10 m
  const BaLandmarks one = Loaded(st);
  BaLandmarks chunked = Loaded(st);
  const optimization::BundleAdjuster ba = ConvergedGlobalBa();

  optimization::BaProblem whole = one.Problem(st.poses, 0, Cam());
  ASSERT_TRUE(ba.Solve(&whole).summary.usable);
  std::vector<std::pair<KeyframeId, Pose>> global_poses;
  for (const auto& kf : whole.keyframes) global_poses.emplace_back(kf.id, kf.T_w_c);
  ASSERT_EQ(global_poses.size(), st.poses.size());

  std::vector<std::pair<KeyframeId, Pose>> poses = st.poses;
  const auto chunks = GlobalBaChunks(poses.size(), 10);
  ASSERT_EQ(chunks.size(), 7u);  // [0,10) [5,15) ... [25,35) [30,36)
  std::size_t max_problem_keyframes = 0;
  for (const auto& [begin, end] : chunks) {
    optimization::BaProblem p = chunked.Problem(poses, begin, Cam(), end);
    max_problem_keyframes = std::max(max_problem_keyframes, p.keyframes.size());
    for (const auto& kf : p.keyframes) {
      const auto k = static_cast<std::size_t>(kf.id.value());
      EXPECT_LT(k, end);  // the keyframes after the chunk are not solved yet: left out
      EXPECT_EQ(kf.fixed, k == 0 || k < begin) << "keyframe " << k;
    }
    ASSERT_TRUE(ba.Solve(&p).summary.usable);
    for (const auto& kf : p.keyframes)
      poses[static_cast<std::size_t>(kf.id.value())].second = kf.T_w_c;
    chunked.Update(p);
  }
  EXPECT_LE(max_problem_keyframes, 20u);  // a chunk and the solved keyframes sharing its points
  double start_m = 0.0, global_m = 0.0, chunked_m = 0.0, apart_m = 0.0;
  for (std::size_t k = 0; k < poses.size(); ++k) {
    const Eigen::Vector3d& g = st.gt[k].translation();
    start_m = std::max(start_m, (st.poses[k].second.translation() - g).norm());
    global_m = std::max(global_m, (global_poses[k].second.translation() - g).norm());
    chunked_m = std::max(chunked_m, (poses[k].second.translation() - g).norm());
    apart_m = std::max(
        apart_m, (poses[k].second.translation() - global_poses[k].second.translation()).norm());
  }
  std::printf(
      "[ figure ] max position error: start %.4f m, one global BA %.4f m, 7 chunks of 10 %.4f m; "
      "chunked vs global %.4f m; largest chunk problem %zu keyframes\n",
      start_m, global_m, chunked_m, apart_m, max_problem_keyframes);
  EXPECT_GT(start_m, 0.1);
  EXPECT_LT(global_m, 0.05);
  EXPECT_LT(chunked_m, 0.05);
  EXPECT_LT(apart_m, 0.01);  // a chunk that also held the unsolved keyframes after it: 0.13 m
}

// The chunked final BA over two laps of a 20-keyframe street (keyframes 20..39 see what 0..19
// saw), the poses drifting: the first pass's early chunks leave out the second lap, whose
// keyframes were not solved yet, so the loop between the laps does not constrain them; a second
// pass (ba.global_chunk_passes), with the keyframes after each chunk fixed at their solved poses,
// takes it and comes closer to one global solve.
TEST(BaLandmarks, SecondChunkPassTakesTheLoopsBetweenChunks) {
  constexpr int kKeyframes = 40;
  Street st = MakeStreet(kKeyframes, 1200, 0, 12.0, 20);
  // Odometry drift on top of the noise: 1 cm and 0.05 degrees of yaw more per keyframe.
  for (int k = 1; k < kKeyframes; ++k) {
    Pose& T = st.poses[static_cast<std::size_t>(k)].second;
    T.translation() += 0.01 * k * Eigen::Vector3d(1.0, 0.2, 0.0);
    T.linear() =
        Eigen::AngleAxisd(0.05 * M_PI / 180.0 * k, Eigen::Vector3d::UnitY()).matrix() * T.linear();
  }
  const BaLandmarks one = Loaded(st);
  BaLandmarks chunked = Loaded(st);
  const optimization::BundleAdjuster ba = ConvergedGlobalBa();
  optimization::BaProblem whole = one.Problem(st.poses, 0, Cam());
  ASSERT_TRUE(ba.Solve(&whole).summary.usable);

  std::vector<std::pair<KeyframeId, Pose>> poses = st.poses;
  auto apart_m = [&] {
    double m = 0.0;
    for (std::size_t k = 0; k < poses.size(); ++k) {
      m = std::max(m,
                   (poses[k].second.translation() - whole.keyframes[k].T_w_c.translation()).norm());
    }
    return m;
  };
  double after_pass[2] = {0.0, 0.0};
  for (int pass = 0; pass < 2; ++pass) {
    for (const auto& [begin, end] : GlobalBaChunks(poses.size(), 10)) {
      optimization::BaProblem p = chunked.Problem(poses, begin, Cam(), end, pass > 0);
      bool any_later = false;
      for (const auto& kf : p.keyframes) {
        const auto k = static_cast<std::size_t>(kf.id.value());
        any_later = any_later || k >= end;
        EXPECT_EQ(kf.fixed, k == 0 || k < begin || k >= end) << "keyframe " << k;
      }
      // The second lap sees the first chunk's points: in the problem, fixed, in the second pass.
      if (begin == 0) {
        EXPECT_EQ(any_later, pass > 0);
      }
      ASSERT_TRUE(ba.Solve(&p).summary.usable);
      for (const auto& kf : p.keyframes)
        poses[static_cast<std::size_t>(kf.id.value())].second = kf.T_w_c;
      chunked.Update(p);
    }
    after_pass[pass] = apart_m();
  }
  std::printf(
      "[ figure ] two laps, chunks of 10: apart from one global solve after pass 1 %.4f m, "
      "after pass 2 %.4f m\n",
      after_pass[0], after_pass[1]);
  // Measured 12.0 -> 9.4 mm; more passes stay there (9.5, 9.3 mm: each chunk's outlier rejection
  // and the landmarks outside it keep a sweep from reaching the one-shot solve exactly).
  EXPECT_LT(after_pass[1], 0.85 * after_pass[0]);
  EXPECT_LT(after_pass[1], 0.015);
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
