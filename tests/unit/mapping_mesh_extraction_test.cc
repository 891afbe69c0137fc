// Mesh extraction (ALGORITHMS.md §10) against planes and the synthetic room's ground truth.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "eval/surface_eval.h"
#include "io/synth/scene.h"
#include "mapping/integrator.h"
#include "mapping/mesh_extraction.h"
#include "mapping/tsdf_grid.h"
#include "tests/unit/mapping_test_util.h"

namespace dg::mapping {
namespace {

using ::testing::HasSubstr;

constexpr double kVoxel = 0.02;

TsdfGrid PlaneGrid(bool color) {
  TsdfGridOptions o;
  o.voxel_size_m = kVoxel;
  o.truncation_m = 0.08;
  o.use_color = color;
  return TsdfGrid(o);
}

void FuseFrontoParallel(TsdfGrid* grid, double plane_z, const Eigen::Vector3d& camera,
                        const cv::Mat& color = {}) {
  const Camera cam = test::SmallCamera();
  MakeIntegrator("weighted", {})
      ->Integrate(test::FrontoParallelDepth(cam, plane_z, camera.z()), cam,
                  test::AxisAlignedPose(camera), grid, color);
}

TEST(MeshOptions, CheckNamesTheKey) {
  MeshOptions o;
  o.min_weight = -1;
  EXPECT_THAT(test::InputErrorMessage([&] { o.Check(); }), HasSubstr("key 'min_weight'"));
}

TEST(ExtractMesh, EmptyGridGivesAnEmptyMesh) {
  const Mesh mesh = ExtractMesh(PlaneGrid(false));
  EXPECT_TRUE(mesh.vertices.empty());
  EXPECT_TRUE(mesh.faces.empty());
}

TEST(ExtractMesh, PlaneAtOneMetreLiesAtOneMetre) {
  // Voxel centres at (k + 0.5) * 2 cm: the plane z = 1.000 m falls between centres 0.99 and 1.01,
  // mid-cell in OpenVDB's index space (49.5). Any half-voxel slip of the convention shows as 1 cm.
  TsdfGrid grid = PlaneGrid(false);
  for (const Eigen::Vector3d& c : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.1, 0, 0.2),
                                   Eigen::Vector3d(-0.06, 0.08, 0.3)}) {
    FuseFrontoParallel(&grid, 1.0, c);
  }
  const Mesh mesh = ExtractMesh(grid);
  ASSERT_GT(mesh.vertices.size(), 1000u);
  ASSERT_EQ(mesh.normals.size(), mesh.vertices.size());
  EXPECT_TRUE(mesh.colors.empty());
  double worst = 0.0, min_x = 1e9, max_x = -1e9;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Eigen::Vector3f& p = mesh.vertices[i];
    worst = std::max(worst, std::abs(p.z() - 1.0));
    min_x = std::min(min_x, static_cast<double>(p.x()));
    max_x = std::max(max_x, static_cast<double>(p.x()));
    ASSERT_GT(-mesh.normals[i].z(), 0.9999f) << "normal towards the cameras (free space)";
  }
  std::printf("[ plane ] %zu vertices, %zu faces, max |z - 1| = %.3g m\n", mesh.vertices.size(),
              mesh.faces.size(), worst);
  // No spurious surface: the band ends at d = -mu (z = 1.08) next to unobserved voxels.
  EXPECT_LT(worst, 0.1 * kVoxel);
  EXPECT_LT(worst, 1e-5);
  // The first camera sees x in [-0.67, 0.67] m at 1 m; the mesh spans most of it.
  EXPECT_LT(min_x, -0.55);
  EXPECT_GT(max_x, 0.6);
  for (const Eigen::Vector3i& f : mesh.faces) {
    const Eigen::Vector3f n = (mesh.vertices[f[1]] - mesh.vertices[f[0]])
                                  .cross(mesh.vertices[f[2]] - mesh.vertices[f[0]]);
    ASSERT_GT(n.norm(), 0.0f) << "degenerate triangle";
    ASSERT_LT(n.z(), 0.0f) << "winding: right-hand normal towards free space";
  }
}

TEST(ExtractMesh, TiltedPlaneIsSubVoxel) {
  // A plane at 30 degrees through (0, 0, 1.2): the nearest-pixel lookup (§2) makes d noisy by up
  // to half a pixel's depth change; five views average it.
  const Camera cam = test::SmallCamera();
  const double theta = 30.0 * M_PI / 180.0;
  const Eigen::Vector3d n(std::sin(theta), 0.0, -std::cos(theta));
  const double offset = n.dot(Eigen::Vector3d(0, 0, 1.2));
  TsdfGrid grid = PlaneGrid(false);
  auto integrator = MakeIntegrator("weighted", {});
  for (int f = 0; f < 5; ++f) {
    const Pose T = test::AxisAlignedPose({0.03 * f, -0.02 * f, 0.05 * f});
    integrator->Integrate(test::PlaneDepth(cam, T, n, offset), cam, T, &grid);
  }
  const Mesh mesh = ExtractMesh(grid);
  ASSERT_GT(mesh.vertices.size(), 1000u);
  // n points towards the cameras (n . (0 - p0) = cos(theta) > 0): the side of free space.
  double sum = 0.0, worst = 0.0;
  std::vector<double> angles_deg;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const double e = std::abs(n.dot(mesh.vertices[i].cast<double>()) - offset);
    sum += e;
    worst = std::max(worst, e);
    const double c = std::clamp(n.dot(mesh.normals[i].cast<double>()), -1.0, 1.0);
    angles_deg.push_back(std::acos(c) * 180.0 / M_PI);
  }
  std::sort(angles_deg.begin(), angles_deg.end());
  const double mean = sum / static_cast<double>(mesh.vertices.size());
  const double median_deg = angles_deg[angles_deg.size() / 2];
  const double p95_deg = angles_deg[angles_deg.size() * 95 / 100];
  std::printf(
      "[ tilted plane ] %zu vertices: distance mean %.2f mm, max %.2f mm (voxel %.0f mm); "
      "normal error median %.2f deg, p95 %.2f deg, max %.1f deg\n",
      mesh.vertices.size(), mean * 1e3, worst * 1e3, kVoxel * 1e3, median_deg, p95_deg,
      angles_deg.back());
  // Far from the cameras (1.8 m at f = 60 px) a pixel spans ~1.7 cm of depth on this slope, so
  // the nearest-pixel staircase tilts normals there; most stay close.
  EXPECT_LT(median_deg, 2.0);
  EXPECT_LT(p95_deg, 12.0);
  EXPECT_LT(angles_deg.back(), 90.0) << "every normal points to the free side";
  EXPECT_LT(mean, 0.1 * kVoxel);
  EXPECT_LT(worst, 0.5 * kVoxel);
}

TEST(ExtractMesh, MinWeightMasksLowConfidenceCells) {
  // Three frames from x = 0 and one from x = 0.6: the strip seen only by the last has W = 1.
  TsdfGrid grid = PlaneGrid(false);
  for (int f = 0; f < 3; ++f) FuseFrontoParallel(&grid, 1.0, {0, 0, 0});
  FuseFrontoParallel(&grid, 1.0, {0.6, 0, 0});
  MeshOptions all, confident;
  confident.min_weight = 2.0;
  const Mesh everything = ExtractMesh(grid, all);
  const Mesh masked = ExtractMesh(grid, confident);
  auto max_x = [](const Mesh& m) {
    float x = -1e9f;
    for (const auto& p : m.vertices) x = std::max(x, p.x());
    return x;
  };
  EXPECT_GT(max_x(everything), 1.2f);  // the x = 0.6 camera sees up to x = 1.27 m
  EXPECT_LT(max_x(masked), 0.68f);     // the x = 0 cameras see up to x = 0.67 m
  ASSERT_GT(masked.vertices.size(), 1000u);
  // Every kept vertex sits in a cell whose 8 corners all have W >= 2.
  for (const auto& p : masked.vertices) {
    const Eigen::Vector3d q = p.cast<double>() / kVoxel - Eigen::Vector3d::Constant(0.5);
    const Eigen::Vector3i c(static_cast<int>(std::floor(q.x())),
                            static_cast<int>(std::floor(q.y())),
                            static_cast<int>(std::floor(q.z())));
    for (int k = 0; k < 8; ++k) {
      const auto v = grid.GetVoxel(c + Eigen::Vector3i(k >> 2, (k >> 1) & 1, k & 1));
      ASSERT_TRUE(v.has_value());
      ASSERT_GE(v->weight, 2.0f);
    }
  }
}

TEST(ExtractMesh, VertexColoursComeFromTheColourGrid) {
  TsdfGrid grid = PlaneGrid(true);
  const Camera cam = test::SmallCamera();
  const cv::Mat bgr(cam.height, cam.width, CV_8UC3, cv::Scalar(30, 120, 240));
  FuseFrontoParallel(&grid, 1.0, {0, 0, 0}, bgr);
  const Mesh mesh = ExtractMesh(grid);
  ASSERT_EQ(mesh.colors.size(), mesh.vertices.size());
  ASSERT_FALSE(mesh.colors.empty());
  for (const Color8& c : mesh.colors) ASSERT_EQ(c, Color8(240, 120, 30));
  MeshOptions no_color;
  no_color.compute_colors = false;
  no_color.compute_normals = false;
  const Mesh bare = ExtractMesh(grid, no_color);
  EXPECT_TRUE(bare.colors.empty());
  EXPECT_TRUE(bare.normals.empty());
  EXPECT_EQ(bare.vertices.size(), mesh.vertices.size());
}

TEST(ExtractMesh, SyntheticRoomIsAccurateToAFractionOfAVoxel) {
  // Clean depth, 25 frames of the orbit at 160 x 120, 2 cm voxels, mu = 3 voxels.
  const auto& room = test::SmallRoom();
  TsdfGridOptions o;
  o.voxel_size_m = kVoxel;
  o.truncation_m = 3 * kVoxel;
  TsdfGrid grid(o);
  auto integrator = MakeIntegrator("weighted", {});
  for (std::size_t f = 0; f < room.depth.size(); ++f) {
    integrator->Integrate(room.depth[f], room.camera, room.poses[f], &grid);
  }
  const Mesh mesh = ExtractMesh(grid);
  const Mesh gt = synth::BuildRoom(1).GroundTruthMesh(0.1);
  eval::SurfaceEvalOptions eo;
  eo.gt_samples = 200'000;
  const eval::SurfaceEvalResult r = eval::EvaluateSurface(gt, mesh, eo);
  std::printf(
      "[ room ] %zu vertices; accuracy mean %.2f mm median %.2f p90 %.2f max %.1f; "
      "completeness mean %.1f mm, within 2 cm %.1f %%\n",
      mesh.vertices.size(), r.accuracy.mean_m * 1e3, r.accuracy.median_m * 1e3,
      r.accuracy.p90_m * 1e3, r.accuracy.max_m * 1e3, r.completeness.mean_m * 1e3,
      100.0 * r.completeness.within_2cm);
  RecordProperty("room_accuracy_mean_mm", r.accuracy.mean_m * 1e3);
  EXPECT_GT(mesh.vertices.size(), 100'000u);
  EXPECT_LT(r.accuracy.mean_m, 0.5 * kVoxel);
}

}  // namespace
}  // namespace dg::mapping
