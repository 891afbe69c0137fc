// Surface metrics against hand-computed cases (issue 3, docs/evaluation.md).

#include <gtest/gtest.h>

#include <cmath>

#include "eval/distance_stats.h"
#include "eval/surface_eval.h"
#include "io/synth/scene.h"

namespace dg::eval {
namespace {

Mesh Square(double half, double z, int n) {
  // An n x n grid of quads in the plane at height z.
  Mesh m;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      m.vertices.emplace_back(static_cast<float>(-half + 2 * half * i / n),
                              static_cast<float>(-half + 2 * half * j / n), static_cast<float>(z));
    }
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const int a = j * (n + 1) + i;
      m.faces.emplace_back(a, a + 1, a + n + 2);
      m.faces.emplace_back(a, a + n + 2, a + n + 1);
    }
  }
  return m;
}

TEST(DistanceStats, HandComputed) {
  // 1..10 mm: mean 5.5, median 5.5, rms sqrt(38.5), p90 = 9 (rank 9), p95 = 10 (rank ceil(9.5)).
  std::vector<double> d;
  for (int i = 10; i >= 1; --i) d.push_back(i * 1e-3);
  const DistanceStats s = ComputeDistanceStats(d);
  EXPECT_EQ(s.count, 10u);
  EXPECT_NEAR(s.mean_m, 5.5e-3, 1e-12);
  EXPECT_NEAR(s.median_m, 5.5e-3, 1e-12);
  EXPECT_NEAR(s.rms_m, std::sqrt(38.5) * 1e-3, 1e-12);
  EXPECT_NEAR(s.std_m, std::sqrt(38.5 - 5.5 * 5.5) * 1e-3, 1e-12);
  EXPECT_NEAR(s.min_m, 1e-3, 1e-15);
  EXPECT_NEAR(s.max_m, 1e-2, 1e-15);
  EXPECT_NEAR(s.p90_m, 9e-3, 1e-15);
  EXPECT_NEAR(s.p95_m, 10e-3, 1e-15);
  EXPECT_DOUBLE_EQ(s.within_1cm, 1.0);
  d.push_back(0.03);
  EXPECT_NEAR(ComputeDistanceStats(d).within_2cm, 10.0 / 11.0, 1e-12);
  EXPECT_EQ(ComputeDistanceStats({}).count, 0u);
}

TEST(SurfaceSampling, IsAreaWeighted) {
  Mesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {10, 0, 0}, {13, 0, 0}, {10, 2, 0}};
  m.faces = {{0, 1, 2}, {3, 4, 5}};  // areas 0.5 and 3
  const auto samples = SampleSurface(m, 70000, 3);
  ASSERT_EQ(samples.size(), 70000u);
  std::size_t small = 0;
  for (const auto& s : samples) {
    small += s.x() < 5;
    ASSERT_EQ(s.z(), 0.0);
    if (s.x() < 5) {
      ASSERT_LE(s.x() + s.y(), 1.0 + 1e-12);  // inside the first triangle
    }
  }
  EXPECT_NEAR(static_cast<double>(small) / samples.size(), 0.5 / 3.5, 0.005);
}

TEST(SurfaceEval, MeshAgainstItselfIsZero) {
  const Mesh gt = synth::BuildRoom(1).GroundTruthMesh(0.1);
  SurfaceEvalOptions o;
  o.gt_samples = 200000;
  const SurfaceEvalResult r = EvaluateSurface(gt, gt, o);
  EXPECT_LT(r.accuracy.max_m, 1e-6);
  EXPECT_LT(r.completeness.max_m, 1e-6);
  EXPECT_EQ(r.completeness.count, 200000u);
  EXPECT_DOUBLE_EQ(r.accuracy.within_1cm, 1.0);
}

TEST(SurfaceEval, PlaneOffsetByOneCentimetreGivesOneCentimetre) {
  const Mesh gt = Square(1.0, 0.0, 20);
  const Mesh rec = Square(1.0, 0.01, 7);
  SurfaceEvalOptions o;
  o.gt_samples = 100000;
  const SurfaceEvalResult r = EvaluateSurface(gt, rec, o);
  EXPECT_NEAR(r.accuracy.mean_m, 0.01, 1e-6);
  EXPECT_NEAR(r.accuracy.max_m, 0.01, 1e-6);
  EXPECT_NEAR(r.completeness.mean_m, 0.01, 1e-6);
  EXPECT_NEAR(r.completeness.median_m, 0.01, 1e-6);
}

TEST(SurfaceEval, CompletenessSeesMissingParts) {
  // The reconstruction covers only the left half: half the GT samples are far from it.
  const Mesh gt = Square(1.0, 0.0, 10);
  Mesh half = Square(1.0, 0.0, 5);
  for (auto& v : half.vertices) v.x() = 0.5f * (v.x() - 1.0f);  // x in [-1, 0], y in [-1, 1]
  SurfaceEvalOptions o;
  o.gt_samples = 100000;
  const SurfaceEvalResult r = EvaluateSurface(gt, half, o);
  EXPECT_LT(r.accuracy.max_m, 1e-6);                          // everything reconstructed is right
  EXPECT_NEAR(r.completeness.within_1cm, 0.5 + 0.005, 0.01);  // ... but half is missing
  EXPECT_NEAR(r.completeness.mean_m, 0.25, 0.01);  // mean distance of [0, 1] is 1/2 * 1/2
}

TEST(SurfaceEval, PointCloudReconstructionUsesNearestPoint) {
  const Mesh gt = Square(1.0, 0.0, 4);
  Mesh cloud;
  cloud.vertices = {{0, 0, 0.02f}};
  SurfaceEvalOptions o;
  o.gt_samples = 1000;
  const SurfaceEvalResult r = EvaluateSurface(gt, cloud, o);
  EXPECT_NEAR(r.accuracy.mean_m, 0.02, 1e-6);
  EXPECT_GT(r.completeness.min_m, 0.02 - 1e-6);
}

TEST(SurfaceEval, HeatMapColoursBySaturatedError) {
  Mesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  const Mesh h = ErrorHeatMap(m, {0.0, 0.025, 1.0}, 0.05);
  ASSERT_EQ(h.colors.size(), 3u);
  EXPECT_EQ(h.colors[0], Color8(0, 0, 255));  // blue at 0
  EXPECT_EQ(h.colors[2], Color8(255, 0, 0));  // red when saturated
  EXPECT_EQ(h.colors[1][1], 255);             // green in the middle
}

}  // namespace
}  // namespace dg::eval
