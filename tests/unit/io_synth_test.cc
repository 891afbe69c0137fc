// The synthetic world (issue 3): exact ray casting, BVH against brute force, rendering against
// analytic depth, the GT mesh against the rendered surface, noise models against their formulas,
// determinism and the round trip through the dataset readers.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <random>

#include "core/error.h"
#include "io/dataset_reader.h"
#include "io/synth/generator.h"
#include "io/synth/noise.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/synth/trajectories.h"
#include "io/trajectory_io.h"
#include "tests/support/test_support.h"

namespace dg::synth {
namespace {

using test::TempDir;

Eigen::Isometry3d At(double x, double y, double z) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

TEST(SynthGeometry, RayHitsBoxSphereCylinderAtAnalyticDistance) {
  const Ray ray(Eigen::Vector3d(-5, 0, 0), Eigen::Vector3d::UnitX());
  Hit hit;
  ASSERT_TRUE(Intersect(Primitive::Box(At(0, 0, 0), Eigen::Vector3d(1, 2, 3), 0), ray, 0, &hit));
  EXPECT_DOUBLE_EQ(hit.t, 4.0);
  EXPECT_TRUE(hit.normal_w.isApprox(-Eigen::Vector3d::UnitX()));

  hit = Hit();
  ASSERT_TRUE(Intersect(Primitive::Sphere(Eigen::Vector3d(0, 0.6, 0), 1.0, 0), ray, 0, &hit));
  EXPECT_NEAR(hit.t, 5.0 - 0.8, 1e-12);  // x = -sqrt(1 - 0.36)
  EXPECT_NEAR(hit.normal_w.x(), -0.8, 1e-12);

  hit = Hit();  // vertical cylinder: side hit
  ASSERT_TRUE(Intersect(Primitive::Cylinder(At(0, 0, 0), 0.5, 1.0, 0), ray, 0, &hit));
  EXPECT_NEAR(hit.t, 4.5, 1e-12);
  hit = Hit();  // from above: cap hit
  const Ray down(Eigen::Vector3d(0.2, 0, 5), -Eigen::Vector3d::UnitZ());
  ASSERT_TRUE(Intersect(Primitive::Cylinder(At(0, 0, 0), 0.5, 1.0, 0), down, 0, &hit));
  EXPECT_NEAR(hit.t, 4.0, 1e-12);
  EXPECT_TRUE(hit.normal_w.isApprox(Eigen::Vector3d::UnitZ()));

  // A rotated box: 45 degrees about z, half size 1: the corner faces the ray at sqrt(2).
  Eigen::Isometry3d R = At(0, 0, 0);
  R.linear() = Eigen::AngleAxisd(M_PI / 4, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  hit = Hit();
  ASSERT_TRUE(Intersect(Primitive::Box(R, Eigen::Vector3d(1, 1, 1), 0), ray, 0, &hit));
  EXPECT_NEAR(hit.t, 5.0 - std::sqrt(2.0), 1e-12);
}

TEST(SynthGeometry, InsideOutBoxIsSeenFromInsideWithInwardNormal) {
  Primitive room = Primitive::Box(At(0, 0, 0), Eigen::Vector3d(3, 2, 1), 0);
  room.inside_out = true;
  const Ray ray(Eigen::Vector3d(1, 0, 0), Eigen::Vector3d::UnitX());
  Hit hit;
  ASSERT_TRUE(Intersect(room, ray, 0, &hit));
  EXPECT_DOUBLE_EQ(hit.t, 2.0);
  EXPECT_TRUE(hit.normal_w.isApprox(-Eigen::Vector3d::UnitX()));
  EXPECT_FALSE(Contains(room, Eigen::Vector3d(0, 0, 0)));
  EXPECT_TRUE(Contains(room, Eigen::Vector3d(4, 0, 0)));
}

TEST(SynthBvh, AgreesWithBruteForce) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-10, 10), r(0.1, 1.0);
  std::vector<Primitive> prims;
  for (int i = 0; i < 300; ++i) {
    switch (i % 3) {
      case 0:
        prims.push_back(
            Primitive::Box(At(u(rng), u(rng), u(rng)), Eigen::Vector3d(r(rng), r(rng), r(rng)), 0));
        break;
      case 1:
        prims.push_back(Primitive::Sphere(Eigen::Vector3d(u(rng), u(rng), u(rng)), r(rng), 0));
        break;
      default:
        prims.push_back(Primitive::Cylinder(At(u(rng), u(rng), u(rng)), r(rng), r(rng), 0));
        break;
    }
  }
  const Bvh bvh(prims);
  int hits = 0;
  for (int k = 0; k < 2000; ++k) {
    const Ray ray(Eigen::Vector3d(u(rng), u(rng), u(rng)),
                  Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized());
    Hit brute;
    brute.t = 1e4;
    for (std::size_t i = 0; i < prims.size(); ++i) {
      if (Intersect(prims[i], ray, 1e-9, &brute)) brute.primitive = static_cast<int>(i);
    }
    const Hit fast = bvh.Cast(prims, ray, 1e-9, 1e4);
    ASSERT_EQ(fast.primitive, brute.primitive) << k;
    if (brute.primitive >= 0) {
      ++hits;
      EXPECT_DOUBLE_EQ(fast.t, brute.t);
    }
  }
  EXPECT_GT(hits, 200);  // the test exercises real hits
}

TEST(SynthRender, FrontoParallelWallHasExactDepth) {
  Scene scene;
  scene.Add(Primitive::Box(At(5.0, 0, 0), Eigen::Vector3d(0.5, 50, 50), 0), Material{});
  scene.Finalize();
  const Camera cam{100, 100, 31.5, 23.5, 64, 48};
  // Camera looking along +x: z axis = world x.
  const Pose T_w_c = LookAt(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0));
  const RenderedView view = Render(scene, cam, T_w_c);
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      ASSERT_NEAR(view.depth.at<float>(v, u), 4.5f, 1e-5f);
      ASSERT_EQ(view.primitive.at<int>(v, u), 0);
    }
  }
  EXPECT_NEAR(view.cos_incidence.at<float>(24, 32), 1.0f, 1e-3f);
}

double PointTriangleDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                             const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  // Project onto the plane; inside the triangle: plane distance; else nearest edge.
  const Eigen::Vector3d n = (b - a).cross(c - a).normalized();
  const Eigen::Vector3d q = p - n * n.dot(p - a);
  auto inside = [&](const Eigen::Vector3d& x, const Eigen::Vector3d& y) {
    return (y - x).cross(q - x).dot(n) >= 0;
  };
  if (inside(a, b) && inside(b, c) && inside(c, a)) return std::abs(n.dot(p - a));
  auto seg = [&](const Eigen::Vector3d& x, const Eigen::Vector3d& y) {
    const double t = std::clamp((p - x).dot(y - x) / (y - x).squaredNorm(), 0.0, 1.0);
    return (p - (x + t * (y - x))).norm();
  };
  return std::min({seg(a, b), seg(b, c), seg(c, a)});
}

TEST(SynthScene, RenderedRoomSurfaceLiesOnTheGroundTruthMesh) {
  const Scene scene = BuildRoom(1);
  const Mesh mesh = scene.GroundTruthMesh(0.05);
  ASSERT_GT(mesh.faces.size(), 10000u);
  const Camera cam{200, 200, 79.5, 59.5, 160, 120};
  const Trajectory traj = MakeTrajectory(SceneKind::kRoom, TrajectoryKind::kOrbit, 8, 30);
  std::mt19937 rng(5);
  double worst = 0.0;
  int checked = 0;
  for (std::size_t f = 0; f < traj.size(); f += 3) {
    const RenderedView view = Render(scene, cam, traj[f].T_w_c);
    for (int k = 0; k < 40; ++k) {
      const int u = static_cast<int>(rng() % cam.width), v = static_cast<int>(rng() % cam.height);
      const float z = view.depth.at<float>(v, u);
      ASSERT_TRUE(std::isfinite(z)) << "the room is closed: every pixel sees a surface";
      const Eigen::Vector3d p = traj[f].T_w_c * cam.Unproject(u, v, z);
      double best = 1e9;
      for (const auto& t : mesh.faces) {
        best = std::min(best, PointTriangleDistance(p, mesh.vertices[t[0]].cast<double>(),
                                                    mesh.vertices[t[1]].cast<double>(),
                                                    mesh.vertices[t[2]].cast<double>()));
      }
      worst = std::max(worst, best);
      ++checked;
    }
  }
  EXPECT_EQ(checked, 120);
  EXPECT_LT(worst, 5e-4) << "rendered surface and GT mesh differ by at most the chord error";
}

TEST(SynthScene, HiddenFacesAreCulledFromTheGroundTruth) {
  // A box standing on the floor of a closed room: its bottom face is never visible.
  Scene scene;
  Primitive room = Primitive::Box(At(0, 0, 1), Eigen::Vector3d(2, 2, 1), 0);
  room.inside_out = true;
  scene.Add(room, Material{});
  scene.Add(Primitive::Box(At(0, 0, 0.5), Eigen::Vector3d(0.5, 0.5, 0.5), 0), Material{});
  scene.Finalize();
  const Mesh mesh = scene.GroundTruthMesh(0.25);
  double area = 0.0;
  for (const auto& t : mesh.faces) {
    const Eigen::Vector3f a = mesh.vertices[t[0]], b = mesh.vertices[t[1]], c = mesh.vertices[t[2]];
    area += 0.5 * (b - a).cross(c - a).norm();
  }
  // Room: 6 faces 4x4, 4x2 (x4) minus the 1x1 footprint; box: 5 visible faces of 1x1.
  EXPECT_NEAR(area, (2 * 16.0 + 4 * 8.0 - 1.0) + 5.0, 1e-3);
}

TEST(SynthRender, EveryVisibleSurfaceCarriesOrbCorners) {
  const Scene scene = BuildRoom(1);
  const Camera cam{525, 525, 319.5, 239.5, 640, 480};
  const Trajectory traj = MakeTrajectory(SceneKind::kRoom, TrajectoryKind::kOrbit, 6, 30);
  auto orb = cv::ORB::create(20000);  // no budget cap: count all corners
  for (std::size_t f = 0; f < traj.size(); f += 2) {
    const RenderedView view = Render(scene, cam, traj[f].T_w_c);
    std::vector<cv::KeyPoint> keypoints;
    orb->detect(ToGray(view.color), keypoints);
    EXPECT_GT(keypoints.size(), 1000u) << "frame " << f;
    // Every solid covering >= 2 % of the image has corners on it.
    std::map<int, int> area, corners;
    for (int v = 0; v < cam.height; ++v) {
      for (int u = 0; u < cam.width; ++u) ++area[view.primitive.at<int>(v, u)];
    }
    for (const auto& k : keypoints) {
      ++corners[view.primitive.at<int>(static_cast<int>(k.pt.y), static_cast<int>(k.pt.x))];
    }
    for (const auto& [prim, pixels] : area) {
      if (pixels < 0.02 * cam.width * cam.height) continue;
      EXPECT_GE(corners[prim], 10) << "primitive " << prim << " (" << pixels << " px), frame " << f;
    }
  }
}

TEST(SynthNoise, KinectQuantisationIsUnbiasedUnlessLegacyOffset) {
  const Camera cam{525, 525, 99.5, 99.5, 200, 200};
  std::mt19937_64 rng(11);
  // A smooth depth field keeps the bilinear pixel shift from mixing unrelated depths.
  cv::Mat smooth(200, 200, CV_32FC1);
  for (int v = 0; v < 200; ++v) {
    for (int u = 0; u < 200; ++u) smooth.at<float>(v, u) = 1.0f + 3.0f * (u + 200 * v) / 40000.0f;
  }
  const cv::Mat cos1(200, 200, CV_32FC1, cv::Scalar(1.0f));
  double expected_legacy = 0.0;
  for (int v = 0; v < 200; ++v) {
    for (int u = 0; u < 200; ++u) {
      const double zz = smooth.at<float>(v, u);
      expected_legacy -= 0.5 * zz * zz / 351.3;  // half a disparity step, dz/dd = -z^2 / 351.3
    }
  }
  expected_legacy /= 40000.0;
  for (bool legacy : {false, true}) {
    DepthNoiseOptions o;
    o.model = DepthNoise::kKinect;
    o.kinect_legacy_half_offset = legacy;
    cv::Mat noisy = smooth.clone();
    ApplyDepthNoise(o, cam, cos1, &rng, &noisy);
    double bias = 0.0;
    int n = 0;
    for (int v = 2; v < 198; ++v) {
      for (int u = 2; u < 198; ++u) {
        const float a = noisy.at<float>(v, u);
        if (std::isnan(a)) continue;
        bias += a - smooth.at<float>(v, u);
        ++n;
      }
    }
    bias /= n;
    if (legacy) {
      EXPECT_NEAR(bias, expected_legacy, 0.2 * std::abs(expected_legacy));
      EXPECT_LT(bias, -0.006);
    } else {
      EXPECT_LT(std::abs(bias), 0.0015) << "bias " << bias;
    }
  }
}

TEST(SynthNoise, KinectDropsGrazingPixels) {
  const Camera cam{525, 525, 9.5, 9.5, 20, 20};
  cv::Mat depth(20, 20, CV_32FC1, cv::Scalar(2.0f));
  cv::Mat cosines(20, 20, CV_32FC1, cv::Scalar(1.0f));
  cosines.at<float>(5, 5) = static_cast<float>(std::cos((90.0 - 7.0) * M_PI / 180));  // 7 deg: drop
  cosines.at<float>(6, 6) = static_cast<float>(std::cos((90.0 - 10.0) * M_PI / 180));  // keep
  DepthNoiseOptions o;
  o.model = DepthNoise::kKinect;
  std::mt19937_64 rng(1);
  ApplyDepthNoise(o, cam, cosines, &rng, &depth);
  EXPECT_TRUE(std::isnan(depth.at<float>(5, 5)));
  EXPECT_FALSE(std::isnan(depth.at<float>(6, 6)));
}

TEST(SynthNoise, StereoDepthNoiseFollowsZSquaredLaw) {
  const Camera cam{500, 500, 49.5, 49.5, 100, 100};
  const cv::Mat cos1(100, 100, CV_32FC1, cv::Scalar(1.0f));
  DepthNoiseOptions o;
  o.model = DepthNoise::kStereo;
  o.stereo_baseline_m = 0.1;
  o.stereo_sigma_px = 0.5;
  std::mt19937_64 rng(2);
  for (float z : {1.0f, 3.0f}) {
    cv::Mat depth(100, 100, CV_32FC1, cv::Scalar(z));
    ApplyDepthNoise(o, cam, cos1, &rng, &depth);
    cv::Scalar mean, stddev;
    cv::meanStdDev(depth, mean, stddev);
    const double expected = z * z * o.stereo_sigma_px / (cam.fx * o.stereo_baseline_m);
    EXPECT_NEAR(stddev[0], expected, 0.05 * expected) << z;
  }
}

TEST(SynthNoise, OutliersAreLabelledAndCounted) {
  cv::Mat depth(100, 200, CV_32FC1, cv::Scalar(2.0f));
  depth(cv::Rect(100, 0, 100, 100)).setTo(4.0f);  // a discontinuity at u = 100
  const cv::Mat clean = depth.clone();
  OutlierOptions o;
  o.rate = 0.04;
  std::mt19937_64 rng(4);
  const cv::Mat labels = InjectOutliers(o, &rng, &depth);
  int counts[4] = {0, 0, 0, 0};
  for (int v = 0; v < 100; ++v) {
    for (int u = 0; u < 200; ++u) {
      const int l = labels.at<std::uint8_t>(v, u);
      ++counts[l];
      if (l == kInlier) {
        ASSERT_EQ(depth.at<float>(v, u), clean.at<float>(v, u));
      }
      if (l == kFlyingPixel) {
        ASSERT_EQ(u, 99) << "flying pixels sit on the foreground side of the edge";
        ASSERT_GT(depth.at<float>(v, u), 2.0f);
        ASSERT_LT(depth.at<float>(v, u), 4.0f);
      }
    }
  }
  EXPECT_NEAR(counts[kFlyingPixel], 0.5 * 98, 20);
  // Sparse outliers may hit the same pixel twice or be overwritten by clusters: a little below.
  EXPECT_NEAR(counts[kSparseOutlier], 0.02 * 20000, 60);
  EXPECT_NEAR(counts[kCluster], 0.02 * 20000, 100);
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

SynthOptions SmallRoom(const std::string& out, std::uint64_t seed) {
  SynthOptions o;
  o.frames = 4;
  o.camera = Camera{160, 160, 79.5, 59.5, 160, 120};
  o.depth_noise.model = DepthNoise::kKinect;
  o.outliers.rate = 0.01;
  o.pose_drift_sigma_m = 0.001;
  o.format = OutputFormat::kBoth;
  o.seed = seed;
  o.out_dir = out;
  return o;
}

TEST(SynthGenerator, DeterministicForASeed) {
  TempDir a, b, c;
  GenerateSequence(SmallRoom(a.path(), 7));
  GenerateSequence(SmallRoom(b.path(), 7));
  GenerateSequence(SmallRoom(c.path(), 8));
  for (const char* f : {"tum/depth/000002.png", "tum/rgb/000003.png", "kitti/image_1/000001.png",
                        "tum/outliers/000000.png", "tum/supplied_poses.txt", "gt_mesh.ply",
                        "synth.json", "kitti/calib.txt"}) {
    const std::string fa = ReadAll(a / f);
    ASSERT_FALSE(fa.empty()) << f;
    EXPECT_EQ(fa, ReadAll(b / f)) << f;
  }
  EXPECT_NE(ReadAll(a / "tum/rgb/000003.png"), ReadAll(c / "tum/rgb/000003.png"));
}

TEST(SynthGenerator, ReadersLoadTheOutputBackUnchanged) {
  TempDir dir;
  SynthOptions o = SmallRoom(dir.path(), 3);
  o.depth_noise.model = DepthNoise::kNone;
  o.outliers.rate = 0.0;
  o.pose_drift_sigma_m = 0.0;
  o.image_noise_sigma = 0.0;
  const SynthSummary summary = GenerateSequence(o);
  ASSERT_EQ(summary.frames, 4);
  const Scene scene = BuildRoom(3);
  const Trajectory truth = MakeTrajectory(SceneKind::kRoom, TrajectoryKind::kOrbit, 4, 30);

  const auto tum = OpenDataset(dir / "tum");
  EXPECT_EQ(tum->Info().type, DatasetType::kTum);
  EXPECT_EQ(tum->Size(), 4u);
  EXPECT_EQ(tum->Info().camera, o.camera);
  const auto poses = tum->Poses();
  ASSERT_TRUE(poses.has_value());
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_EQ((*poses)[i].t_ns, truth[i].t_ns);
    EXPECT_LT(((*poses)[i].T_w_c.matrix() - truth[i].T_w_c.matrix()).cwiseAbs().maxCoeff(), 1e-6);
  }
  const Frame f = tum->Read(2);
  const RenderedView view = Render(scene, o.camera, truth[2].T_w_c);
  double worst = 0.0;
  for (int v = 0; v < o.camera.height; ++v) {
    for (int u = 0; u < o.camera.width; ++u) {
      worst =
          std::max(worst, std::abs(double(f.depth.at<float>(v, u)) - view.depth.at<float>(v, u)));
    }
  }
  EXPECT_LE(worst, 0.5 / 5000.0 + 1e-6) << "only the 1/5000 m PNG quantisation";
  EXPECT_EQ(cv::norm(f.color, view.color, cv::NORM_INF), 0.0);

  const auto kitti = OpenDataset(dir / "kitti");
  EXPECT_EQ(kitti->Info().type, DatasetType::kKitti);
  EXPECT_EQ(kitti->Size(), 4u);
  ASSERT_TRUE(kitti->Info().stereo.has_value());
  EXPECT_NEAR(kitti->Info().stereo->baseline_m, 0.12, 1e-9);
  EXPECT_EQ(kitti->Info().camera, o.camera);
  const auto kposes = kitti->Poses();
  ASSERT_TRUE(kposes.has_value());
  EXPECT_LT(((*kposes)[3].T_w_c.matrix() - truth[3].T_w_c.matrix()).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_EQ((*kposes)[3].t_ns, truth[3].t_ns);
  const Frame k = kitti->Read(1);
  EXPECT_TRUE(k.IsStereo());
  EXPECT_EQ(k.gray.cols, 160);
}

TEST(SynthGenerator, BadOptionsNameTheKey) {
  SynthOptions o;
  o.out_dir = "/tmp/x";
  o.frames = 0;
  try {
    GenerateSequence(o);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("frames"));
  }
  o.frames = 3;
  o.trajectory = "/nonexistent/traj.txt";
  EXPECT_THROW(GenerateSequence(o), InputError);
  EXPECT_THROW(ParseSceneKind("moon"), InputError);
  EXPECT_THROW(ParseDepthNoise("pink"), InputError);
}

}  // namespace
}  // namespace dg::synth

namespace dg::synth {
namespace {

TEST(SynthStreetRealPath, KittiZeroZeroDrivesThroughAnOpenStreet) {
  DG_REQUIRE_DATA(poses, "kitti-gt-poses/00.txt");
  const Trajectory kitti = ReadTrajectory(poses);
  const Trajectory world = KittiToStreetWorld(kitti);
  ASSERT_EQ(world.size(), 4541u);
  for (const auto& p : world.poses()) ASSERT_NEAR(p.T_w_c.translation().z(), 1.65, 1e-12);
  // The camera looks horizontally along +x at the start (KITTI z forward -> street x).
  EXPECT_GT(world[0].T_w_c.linear().col(2).x(), 0.99);
  const Scene scene = BuildStreet(GroundPath(world), 1);
  EXPECT_GT(scene.primitives().size(), 500u) << "facades along 3.7 km on both sides";
  int blocked = 0;
  for (std::size_t i = 0; i < world.size(); ++i) {
    const Eigen::Vector3d eye = world[i].T_w_c.translation();
    if (scene.InsideAnySolid(eye)) {
      std::string which;
      for (std::size_t k = 0; k < scene.primitives().size(); ++k) {
        if (Contains(scene.primitives()[k], eye)) {
          which += " #" + std::to_string(k) + " type " +
                   std::to_string(static_cast<int>(scene.primitives()[k].type)) + " centre z " +
                   std::to_string(scene.primitives()[k].T_w_p.translation().z());
        }
      }
      FAIL() << "camera " << i << " at z " << eye.z() << " inside" << which;
    }
    // Nothing stands on the road: the view along the optical axis is free for 4 m.
    const Ray ahead(eye, world[i].T_w_c.linear().col(2));
    const Hit hit = scene.Cast(ahead, 1e-6, 4.0);
    if (hit.primitive >= 0) {
      ++blocked;
      ADD_FAILURE() << "frame " << i << ": view blocked at " << hit.t << " m by #" << hit.primitive
                    << " (type " << static_cast<int>(scene.primitives()[hit.primitive].type) << ")";
    }
  }
  EXPECT_EQ(blocked, 0);
}

// The highway is the far-field scene: most of its corners are tens of metres away, where the
// street's lie on facades 8-15 m from the camera; the road stays free.
TEST(SynthHighway, MostCornersAreFarAndTheRoadIsFree) {
  // 200 m of path: the land ends with it, so the frames looked at are far from its end.
  const Trajectory path = MakeTrajectory(SceneKind::kHighway, TrajectoryKind::kWalk, 200, 10.0);
  const Camera cam{718.856, 718.856, 607.1928, 185.2157, 1241, 376};
  auto orb = cv::ORB::create(4000);
  auto median_corner_depth = [&](const Scene& scene, std::size_t frame) {
    const RenderedView view = Render(scene, cam, path[frame].T_w_c);
    std::vector<cv::KeyPoint> keypoints;
    orb->detect(ToGray(view.color), keypoints);
    std::vector<float> z;
    for (const auto& k : keypoints) {
      const float d = view.depth.at<float>(static_cast<int>(k.pt.y), static_cast<int>(k.pt.x));
      if (std::isfinite(d) && d > 0.0f) z.push_back(d);
    }
    EXPECT_GT(z.size(), 500u) << "frame " << frame;
    std::nth_element(z.begin(), z.begin() + z.size() / 2, z.end());
    return z.empty() ? 0.0 : static_cast<double>(z[z.size() / 2]);
  };
  const Scene highway = BuildHighway(GroundPath(path), 1);
  const Scene street = BuildStreet(GroundPath(path), 1);
  for (std::size_t frame : {20u, 60u, 100u}) {
    const double far = median_corner_depth(highway, frame);
    const double near = median_corner_depth(street, frame);
    std::printf("[ frame %zu ] median ORB corner depth: highway %.1f m, street %.1f m\n", frame,
                far, near);
    EXPECT_GT(far, 40.0);
    EXPECT_GT(far, 3.0 * near);
  }
  for (std::size_t i = 0; i < path.size(); ++i) {
    const Ray ahead(path[i].T_w_c.translation(), path[i].T_w_c.linear().col(2));
    EXPECT_LT(highway.Cast(ahead, 1e-6, 20.0).primitive, 0) << "frame " << i << ": road blocked";
  }
}

}  // namespace
}  // namespace dg::synth
