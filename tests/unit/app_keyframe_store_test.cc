// KeyframeStore (app/keyframe_store.h): compression round trips, spilling under a memory budget,
// pose versions, concurrent use (also meant for the ThreadSanitizer build), checkpoints.

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <opencv2/core.hpp>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "app/keyframe_store.h"
#include "core/error.h"
#include "tests/support/test_support.h"

namespace dg::pipeline {
namespace {

namespace fs = std::filesystem;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Deterministic images of keyframe `id`: depth in [z_min, z_max] m with every 13th pixel invalid,
// random colour.
KeyframeImages MakeImages(std::int64_t id, int width, int height, double z_min = 0.3,
                          double z_max = 8.0) {
  KeyframeImages images;
  images.depth.create(height, width, CV_32FC1);
  cv::RNG rng(static_cast<std::uint64_t>(id) * 7919 + 1);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      images.depth.at<float>(r, c) =
          (r * width + c + id) % 13 == 0 ? kNaN : static_cast<float>(rng.uniform(z_min, z_max));
    }
  }
  images.color.create(height, width, CV_8UC3);
  rng.fill(images.color, cv::RNG::UNIFORM, 0, 256);
  return images;
}

Keyframe MakeKeyframe(std::int64_t id, int width = 64, int height = 48) {
  Keyframe kf;
  kf.id = KeyframeId(id);
  kf.frame = FrameId(10 * id);
  kf.t_ns = 1'000'000 * id;
  kf.T_w_c = Pose::Identity();
  kf.T_w_c.translation() = Eigen::Vector3d(0.1 * id, -0.2, 0.3);
  kf.T_w_c.linear() = Eigen::AngleAxisd(0.01 * id, Eigen::Vector3d::UnitY()).toRotationMatrix();
  kf.images = MakeImages(id, width, height);
  return kf;
}

struct DepthComparison {
  double max_error_m = 0.0;
  int nan_mismatches = 0;  // valid in one, NaN in the other
};

DepthComparison CompareDepth(const cv::Mat& expected, const cv::Mat& actual) {
  DepthComparison result;
  EXPECT_EQ(expected.size(), actual.size());
  EXPECT_EQ(actual.type(), CV_32FC1);
  if (expected.size() != actual.size()) return result;
  for (int r = 0; r < expected.rows; ++r) {
    for (int c = 0; c < expected.cols; ++c) {
      const float a = expected.at<float>(r, c), b = actual.at<float>(r, c);
      const bool valid_a = std::isfinite(a) && a > 0.0f;
      if (valid_a != std::isfinite(b)) {
        ++result.nan_mismatches;
      } else if (valid_a) {
        result.max_error_m = std::max(result.max_error_m, std::abs(double(a) - double(b)));
      }
    }
  }
  return result;
}

bool SameColor(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() &&
         (a.empty() || cv::norm(a, b, cv::NORM_INF) == 0.0);
}

// Float rounding of z = v * quantum on top of the quantisation (z <= 80 m: < 1e-5 m).
constexpr double kFloatSlackM = 1e-5;

KeyframeStoreOptions InMemoryOptions() {
  KeyframeStoreOptions options;
  options.memory_budget_mb = 0.0;
  return options;
}

// Spilling to dir/spill beyond `budget_mb`.
KeyframeStoreOptions SpillingOptions(const test::TempDir& dir, double budget_mb) {
  KeyframeStoreOptions options;
  options.memory_budget_mb = budget_mb;
  options.spill_dir = dir / "spill";
  return options;
}

TEST(KeyframeStoreTest, OptionsCheckNamesTheKey) {
  KeyframeStoreOptions options;  // budget 1024 MB without a spill folder
  try {
    options.Check();
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.context().key, "keyframes.spill_dir");
  }
  options = InMemoryOptions();
  options.depth_quantum_m = 0.0;
  EXPECT_NE(test::InputErrorMessage([&] {
              KeyframeStore store(options);
            }).find("keyframes.depth_quantum_m"),
            std::string::npos);
  options = InMemoryOptions();
  options.memory_budget_mb = -1.0;
  EXPECT_NE(test::InputErrorMessage([&] { options.Check(); }).find("keyframes.memory_budget_mb"),
            std::string::npos);
}

TEST(KeyframeStoreTest, DepthRoundTripWithinHalfQuantumAndNaNPreserved) {
  KeyframeStore store(InMemoryOptions());
  Keyframe kf = MakeKeyframe(0, 640, 480);
  kf.images.depth.at<float>(0, 1) = -1.0f;  // invalid inputs come back NaN
  kf.images.depth.at<float>(0, 2) = std::numeric_limits<float>::infinity();
  kf.images.depth.at<float>(0, 3) = 0.0f;
  const KeyframeImages expected{kf.images.depth.clone(), kf.images.color.clone()};
  store.Add(std::move(kf));
  const auto images = store.Images(KeyframeId(0));
  const KeyframeInfo info = store.Info(KeyframeId(0));
  EXPECT_DOUBLE_EQ(info.depth_quantum_m, 0.001);  // 8 m fits 65535 mm
  const DepthComparison cmp = CompareDepth(expected.depth, images->depth);
  EXPECT_EQ(cmp.nan_mismatches, 0);
  EXPECT_LE(cmp.max_error_m, 0.0005 + kFloatSlackM);
  EXPECT_GT(cmp.max_error_m, 0.0004);                      // really quantised to 1 mm
  EXPECT_TRUE(std::isnan(images->depth.at<float>(0, 0)));  // (0 + 0 + 0) % 13 == 0
  for (int c = 1; c <= 3; ++c) EXPECT_TRUE(std::isnan(images->depth.at<float>(0, c)));
  // A VGA depth + colour pair compresses below its raw 16-bit depth + colour size.
  EXPECT_LT(info.image_bytes, 640u * 480u * (2 + 3));
}

TEST(KeyframeStoreTest, FarDepthKeyframeStillFits) {
  KeyframeStore store(InMemoryOptions());
  Keyframe kf = MakeKeyframe(3, 320, 240);
  kf.images = MakeImages(3, 320, 240, 2.0, 79.9);
  kf.images.depth.at<float>(5, 5) = 80.0f;  // KITTI stereo's far end
  const cv::Mat expected = kf.images.depth.clone();
  store.Add(std::move(kf));
  const double quantum = store.Info(KeyframeId(3)).depth_quantum_m;
  EXPECT_NEAR(quantum, 80.0 / 65535.0, 1e-12);  // 1.22 mm
  const auto images = store.Images(KeyframeId(3));
  const DepthComparison cmp = CompareDepth(expected, images->depth);
  EXPECT_EQ(cmp.nan_mismatches, 0);
  EXPECT_LE(cmp.max_error_m, quantum / 2 + kFloatSlackM);
  EXPECT_NEAR(images->depth.at<float>(5, 5), 80.0, quantum / 2 + kFloatSlackM);
}

TEST(KeyframeStoreTest, ColorIsBitExactAndImagesMayBeEmpty) {
  KeyframeStore store(InMemoryOptions());
  Keyframe kf = MakeKeyframe(1, 200, 100);
  const cv::Mat color = kf.images.color.clone();
  store.Add(std::move(kf));
  EXPECT_TRUE(SameColor(store.Images(KeyframeId(1))->color, color));

  Keyframe bare = MakeKeyframe(2);
  bare.images = KeyframeImages{};  // pose and observations only
  store.Add(std::move(bare));
  const auto images = store.Images(KeyframeId(2));
  EXPECT_TRUE(images->depth.empty());
  EXPECT_TRUE(images->color.empty());
  EXPECT_EQ(store.Info(KeyframeId(2)).depth_quantum_m, 0.0);
}

TEST(KeyframeStoreTest, AddChecksIdsImagesAndObservations) {
  KeyframeStore store(InMemoryOptions());
  Keyframe kf = MakeKeyframe(5);
  optimization::BaObservation o;
  o.landmark = LandmarkId(9);
  o.u = 10.0;
  kf.observations.push_back(o);  // keyframe unset: becomes 5
  store.Add(std::move(kf));
  EXPECT_EQ(store.Info(KeyframeId(5)).observations.at(0).keyframe, KeyframeId(5));
  EXPECT_THROW(store.Add(MakeKeyframe(5)), std::invalid_argument);
  EXPECT_THROW(store.Add(MakeKeyframe(4)), std::invalid_argument);
  EXPECT_THROW(store.Add(Keyframe{}), std::invalid_argument);  // invalid id
  Keyframe wrong_depth = MakeKeyframe(6);
  wrong_depth.images.depth.convertTo(wrong_depth.images.depth, CV_16UC1);
  EXPECT_THROW(store.Add(std::move(wrong_depth)), std::invalid_argument);
  Keyframe foreign = MakeKeyframe(7);
  o.keyframe = KeyframeId(3);
  foreign.observations.push_back(o);
  EXPECT_THROW(store.Add(std::move(foreign)), std::invalid_argument);
  EXPECT_EQ(store.size(), 1u);
  EXPECT_THROW(store.Info(KeyframeId(6)), std::out_of_range);
  EXPECT_THROW(store.Images(KeyframeId(6)), std::out_of_range);
  EXPECT_THROW(store.T_w_c(KeyframeId(6)), std::out_of_range);
  store.Add(MakeKeyframe(8));  // gaps are fine
  EXPECT_EQ(store.Ids(), (std::vector<KeyframeId>{KeyframeId(5), KeyframeId(8)}));
}

TEST(KeyframeStoreTest, SpillingKeepsMemoryUnderBudgetAndReadsBack) {
  test::TempDir dir;
  const KeyframeStoreOptions options = SpillingOptions(dir, 0.25);
  const int n = 30;
  std::string spill_folder;
  {
    KeyframeStore store(options);
    std::size_t largest_bytes = 0;
    for (int i = 0; i < n; ++i) {
      store.Add(MakeKeyframe(i, 160, 120));
      largest_bytes = std::max(largest_bytes, store.Info(KeyframeId(i)).image_bytes);
      const auto s = store.stats();
      EXPECT_LE(s.memory_mb, options.memory_budget_mb + largest_bytes / (1024.0 * 1024.0)) << i;
      EXPECT_EQ(s.in_memory + s.spilled, static_cast<std::size_t>(i + 1));
    }
    const auto s = store.stats();
    // 160x120 noise: ~70 kB a keyframe, so 0.25 MB holds 3; the other 27 are spilled.
    EXPECT_GE(s.spilled, 20u);
    EXPECT_LE(s.memory_mb, options.memory_budget_mb);
    EXPECT_EQ(s.spill_writes, s.spilled);
    EXPECT_GT(s.spilled_mb, 1.0);
    EXPECT_TRUE(store.Info(KeyframeId(0)).spilled);
    EXPECT_FALSE(store.Info(KeyframeId(n - 1)).spilled);
    for (const auto& entry : fs::directory_iterator(options.spill_dir)) {
      spill_folder = entry.path().string();
    }
    EXPECT_TRUE(fs::exists(spill_folder + "/img_0.bin"));
    const std::size_t reads_before = store.stats().spill_reads;  // Info(0) above read one
    EXPECT_EQ(reads_before, 1u);
    for (int i = 0; i < n; ++i) {
      const KeyframeImages expected = MakeImages(i, 160, 120);
      const auto images = store.Images(KeyframeId(i));
      const DepthComparison cmp = CompareDepth(expected.depth, images->depth);
      EXPECT_EQ(cmp.nan_mismatches, 0) << i;
      EXPECT_LE(cmp.max_error_m, 0.0005 + kFloatSlackM) << i;
      EXPECT_TRUE(SameColor(expected.color, images->color)) << i;
    }
    EXPECT_EQ(store.stats().spill_reads, reads_before + s.spilled);
  }
  EXPECT_FALSE(fs::exists(spill_folder));  // the destructor removes the spill cache
}

TEST(KeyframeStoreTest, CorruptSpillFileIsAnInputErrorNamingIt) {
  test::TempDir dir;
  KeyframeStoreOptions options;
  options.memory_budget_mb = 0.01;
  options.spill_dir = dir.path();
  KeyframeStore store(options);
  store.Add(MakeKeyframe(0, 160, 120));
  store.Add(MakeKeyframe(1, 160, 120));
  ASSERT_TRUE(store.Info(KeyframeId(0)).spilled);
  std::string file;
  for (const auto& entry : fs::directory_iterator(dir.path())) {
    file = entry.path().string() + "/img_0.bin";
  }
  fs::resize_file(file, fs::file_size(file) / 2);
  try {
    store.Images(KeyframeId(0));
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.context().file, file);
  }
}

TEST(KeyframeStoreTest, SetPosesVersionsAndInfoKeepsTheInitialPose) {
  KeyframeStore store(InMemoryOptions());
  for (int i = 0; i < 3; ++i) store.Add(MakeKeyframe(i));
  EXPECT_EQ(store.pose_version(), 0u);
  const Pose initial1 = store.T_w_c(KeyframeId(1));
  Pose corrected = initial1;
  corrected.translation() += Eigen::Vector3d(0.05, 0.0, -0.02);
  Pose corrected2 = store.T_w_c(KeyframeId(2));
  corrected2.linear() = Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  EXPECT_EQ(store.SetPoses({{KeyframeId(1), corrected}, {KeyframeId(2), corrected2}}), 1u);
  EXPECT_EQ(store.pose_version(), 1u);

  const KeyframeInfo info = store.Info(KeyframeId(1));
  EXPECT_TRUE(info.T_w_c.isApprox(corrected, 0.0));
  EXPECT_TRUE(info.T_w_c_initial.isApprox(initial1, 0.0));
  EXPECT_EQ(info.pose_version, 1u);
  EXPECT_EQ(store.Info(KeyframeId(0)).pose_version, 0u);
  EXPECT_NEAR((store.T_w_c(KeyframeId(1)).translation() - initial1.translation()).norm(),
              std::hypot(0.05, 0.02), 1e-15);

  // An unknown id changes nothing; an empty list keeps the version.
  EXPECT_THROW(store.SetPoses({{KeyframeId(0), corrected}, {KeyframeId(7), corrected}}),
               std::out_of_range);
  EXPECT_EQ(store.pose_version(), 1u);
  EXPECT_TRUE(store.T_w_c(KeyframeId(0)).isApprox(store.Info(KeyframeId(0)).T_w_c_initial, 0.0));
  EXPECT_EQ(store.SetPoses({}), 1u);
  EXPECT_EQ(store.SetPoses({{KeyframeId(0), corrected}}), 2u);

  std::uint64_t version = 0;
  const auto poses = store.Poses(&version);
  EXPECT_EQ(version, 2u);
  ASSERT_EQ(poses.size(), 3u);
  EXPECT_EQ(poses[2].first, KeyframeId(2));
  EXPECT_TRUE(poses[2].second.isApprox(corrected2, 0.0));
  EXPECT_EQ(store.Info(KeyframeId(1)).pose_version, 1u);
  EXPECT_EQ(store.Info(KeyframeId(0)).pose_version, 2u);

  Matrix6d covariance = Matrix6d::Identity() * 1e-4;
  covariance(0, 5) = covariance(5, 0) = 2e-6;
  EXPECT_FALSE(store.Info(KeyframeId(2)).covariance_ok);
  store.SetCovariance(KeyframeId(2), covariance);
  EXPECT_TRUE(store.Info(KeyframeId(2)).covariance_ok);
  EXPECT_EQ(store.Info(KeyframeId(2)).covariance, covariance);
  EXPECT_THROW(store.SetCovariance(KeyframeId(9), covariance), std::out_of_range);
}

TEST(KeyframeStoreTest, InfoIsADeepCopy) {
  KeyframeStore store(InMemoryOptions());
  Keyframe kf = MakeKeyframe(0);
  kf.features.keypoints.resize(2);
  kf.features.descriptors = cv::Mat(2, 32, CV_8UC1, cv::Scalar(7));
  cv::Mat callers = kf.features.descriptors;  // shares pixels with what Add gets
  store.Add(std::move(kf));
  callers.setTo(1);  // the caller reuses its buffer
  KeyframeInfo info = store.Info(KeyframeId(0));
  EXPECT_EQ(info.features.descriptors.at<uchar>(1, 31), 7);
  info.features.descriptors.setTo(3);  // a reader scribbles on its copy
  EXPECT_EQ(store.Info(KeyframeId(0)).features.descriptors.at<uchar>(0, 0), 7);
}

// Observations and features equal to the bit (NaN where NaN).
void ExpectSameMetadata(const std::vector<optimization::BaObservation>& x_observations,
                        const tracking::KeyframeFeatures& x_features,
                        const std::vector<optimization::BaObservation>& y_observations,
                        const tracking::KeyframeFeatures& y_features) {
  ASSERT_EQ(x_observations.size(), y_observations.size());
  for (std::size_t j = 0; j < x_observations.size(); ++j) {
    const auto &o = x_observations[j], &p = y_observations[j];
    EXPECT_EQ(o.keyframe, p.keyframe);
    EXPECT_EQ(o.landmark, p.landmark);
    EXPECT_EQ(o.u, p.u);
    EXPECT_EQ(o.v, p.v);
    EXPECT_EQ(std::isnan(o.u_right), std::isnan(p.u_right));
    if (!std::isnan(o.u_right)) {
      EXPECT_EQ(o.u_right, p.u_right);
    }
    EXPECT_EQ(o.sigma_px, p.sigma_px);
  }
  ASSERT_EQ(x_features.size(), y_features.size());
  for (std::size_t j = 0; j < x_features.size(); ++j) {
    const cv::KeyPoint &k = x_features.keypoints[j], &l = y_features.keypoints[j];
    EXPECT_EQ(k.pt, l.pt);
    EXPECT_EQ(k.size, l.size);
    EXPECT_EQ(k.angle, l.angle);
    EXPECT_EQ(k.response, l.response);
    EXPECT_EQ(k.octave, l.octave);
    EXPECT_EQ(k.class_id, l.class_id);
    EXPECT_EQ(x_features.landmarks[j], y_features.landmarks[j]);
    const Eigen::Vector3d &p = x_features.points_c[j], &q = y_features.points_c[j];
    EXPECT_EQ(p.hasNaN(), q.hasNaN());
    if (!p.hasNaN()) {
      EXPECT_EQ(p, q);
    }
  }
  EXPECT_TRUE(SameColor(x_features.descriptors, y_features.descriptors));
}

// A keyframe's observations and features live in its record: they count against the budget,
// spill with the images and come back bit-exact, so a long run's store stays within the budget
// however many keyframes it holds (docs/benchmarks.md "11 laps").
TEST(KeyframeStoreTest, ObservationsAndFeaturesSpillWithTheImages) {
  test::TempDir dir;
  const KeyframeStoreOptions options = SpillingOptions(dir, 0.5);
  KeyframeStore store(options);
  const int n = 40, features = 1500;  // ~150 kB of metadata and ~12 kB of images per keyframe
  auto make = [&](int i) {
    Keyframe kf = MakeKeyframe(i, 64, 48);
    cv::RNG rng(i);
    for (int j = 0; j < features; ++j) {
      kf.features.keypoints.emplace_back(
          cv::Point2f(rng.uniform(0.f, 64.f), rng.uniform(0.f, 48.f)), 31.0f,
          rng.uniform(0.f, 360.f), rng.uniform(0.f, 1.f), j % 4, -1);
      kf.features.points_c.emplace_back(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0),
                                        j % 7 == 0 ? NAN : rng.uniform(1.0, 20.0));
      kf.features.landmarks.push_back(j % 3 == 0 ? LandmarkId() : LandmarkId(1000 * i + j));
      if (j % 2 == 0) {
        optimization::BaObservation o;
        o.landmark = LandmarkId(1000 * i + j + 1);
        o.u = rng.uniform(0.0, 64.0);
        o.v = rng.uniform(0.0, 48.0);
        o.u_right = j % 4 == 0 ? NAN : o.u - rng.uniform(0.0, 10.0);
        o.sigma_px = 1.0 + 0.2 * (j % 4);
        kf.observations.push_back(o);
      }
    }
    kf.features.descriptors.create(features, 32, CV_8UC1);
    rng.fill(kf.features.descriptors, cv::RNG::UNIFORM, 0, 256);
    return kf;
  };
  double largest_mb = 0.0;
  for (int i = 0; i < n; ++i) {
    store.Add(make(i));
    const KeyframeStore::Stats s = store.stats();
    largest_mb = std::max(largest_mb, store.Info(KeyframeId(i)).image_bytes / (1024.0 * 1024.0));
    EXPECT_LE(s.memory_mb, options.memory_budget_mb + largest_mb) << i;
    EXPECT_GT(s.metadata_mb, 0.0) << i;
    EXPECT_LT(s.metadata_mb, s.memory_mb) << i;
  }
  const KeyframeStore::Stats s = store.stats();
  // 40 keyframes of ~0.16 MB each: ~6.4 MB added, the budget 0.5 MB.
  EXPECT_GT(s.spilled_mb, 4.0);
  EXPECT_GE(s.spilled, 30u);
  EXPECT_LE(s.memory_mb, options.memory_budget_mb);
  for (int i : {0, 7, n - 1}) {
    const Keyframe expected = make(i);
    const KeyframeInfo info = store.Info(KeyframeId(i));
    EXPECT_EQ(info.spilled, i != n - 1) << i;
    std::vector<optimization::BaObservation> expected_observations = expected.observations;
    for (auto& o : expected_observations) o.keyframe = KeyframeId(i);  // Add fills it in
    ExpectSameMetadata(info.observations, info.features, expected_observations, expected.features);
  }
}

// One thread adds keyframes (with spilling) while one reads images and another reads and writes
// poses: every read is consistent, counts add up. Meant to run clean under ThreadSanitizer.
TEST(KeyframeStoreTest, ConcurrentAddWithImageAndPoseReaders) {
  test::TempDir dir;
  KeyframeStoreOptions options;
  options.memory_budget_mb = 0.05;  // ~4 keyframes of 64x48 in memory: spilling while reading
  options.spill_dir = dir.path();
  KeyframeStore store(options);
  const int n = 40;
  std::atomic<bool> done{false};

  std::thread writer([&] {
    for (int i = 0; i < n; ++i) store.Add(MakeKeyframe(i));
    done = true;
  });

  int image_reads = 0, image_mismatches = 0;
  std::thread image_reader([&] {
    while (!done.load() || image_reads < n) {
      const std::vector<KeyframeId> ids = store.Ids();
      if (ids.empty()) continue;
      const KeyframeId id = ids[image_reads % ids.size()];
      const auto images = store.Images(id);
      const KeyframeImages expected = MakeImages(id.value(), 64, 48);
      const DepthComparison cmp = CompareDepth(expected.depth, images->depth);
      if (cmp.nan_mismatches != 0 || cmp.max_error_m > 0.0005 + kFloatSlackM ||
          !SameColor(expected.color, images->color)) {
        ++image_mismatches;
      }
      ++image_reads;
    }
  });

  std::uint64_t set_calls = 0, last_version = 0;
  int order_errors = 0, version_errors = 0;
  std::size_t last_size = 0;
  std::thread pose_thread([&] {
    while (!done.load() || set_calls < 50) {
      std::uint64_t version = 0;
      const auto poses = store.Poses(&version);
      for (std::size_t i = 1; i < poses.size(); ++i) {
        if (!(poses[i - 1].first < poses[i].first)) ++order_errors;
      }
      if (version != set_calls || poses.size() < last_size) ++version_errors;
      last_size = poses.size();
      if (poses.empty()) continue;
      Pose moved = poses.back().second;
      moved.translation().x() += 0.001;
      const std::uint64_t v = store.SetPoses({{poses.back().first, moved}});
      if (v != ++set_calls || v <= last_version) ++version_errors;
      last_version = v;
      if (!store.Info(poses.back().first).T_w_c.isApprox(moved, 0.0)) ++version_errors;
    }
  });

  writer.join();
  image_reader.join();
  pose_thread.join();

  EXPECT_EQ(store.size(), static_cast<std::size_t>(n));
  EXPECT_GE(image_reads, n);
  EXPECT_EQ(image_mismatches, 0);
  EXPECT_EQ(order_errors, 0);
  EXPECT_EQ(version_errors, 0);
  EXPECT_EQ(store.pose_version(), set_calls);
  const auto s = store.stats();
  EXPECT_EQ(s.keyframes, static_cast<std::size_t>(n));
  EXPECT_EQ(s.in_memory + s.spilled, s.keyframes);
  EXPECT_GT(s.spilled, 0u);
  EXPECT_LE(s.memory_mb, options.memory_budget_mb);
  // Every version number went to exactly one SetPoses call and each keyframe reports the last.
  std::uint64_t max_keyframe_version = 0;
  for (const auto& info : store.AllInfo()) {
    max_keyframe_version = std::max(max_keyframe_version, info.pose_version);
  }
  EXPECT_EQ(max_keyframe_version, set_calls);
}

// A store with everything a checkpoint must keep.
void FillForCheckpoint(KeyframeStore* store, int n) {
  for (int i = 0; i < n; ++i) {
    Keyframe kf = MakeKeyframe(i, 96, 72);
    kf.covariance = Matrix6d::Identity() * (1e-5 * (i + 1));
    kf.covariance_ok = i % 2 == 0;
    for (int j = 0; j < 5; ++j) {
      optimization::BaObservation o;
      o.landmark = LandmarkId(100 + i + j);
      o.u = 10.5 + j;
      o.v = 20.25 - i;
      o.u_right = j == 0 ? NAN : o.u - 3.0;
      o.sigma_px = 1.0 + 0.5 * j;
      kf.observations.push_back(o);
    }
    auto& f = kf.features;
    for (int j = 0; j < 4; ++j) {
      f.keypoints.emplace_back(cv::Point2f(1.5f * j, 2.5f * i), 31.0f, 45.0f * j, 0.01f * j, j % 3,
                               -1);
      f.points_c.push_back(j == 3 ? Eigen::Vector3d::Constant(NAN)
                                  : Eigen::Vector3d(0.1 * j, 0.2, 1.0 + i));
      f.landmarks.push_back(j == 2 ? LandmarkId() : LandmarkId(100 + i + j));
    }
    f.descriptors.create(4, 32, CV_8UC1);
    cv::RNG rng(i);
    rng.fill(f.descriptors, cv::RNG::UNIFORM, 0, 256);
    store->Add(std::move(kf));
    // Frames tied to the keyframe (every fused frame is kept for the refresh).
    for (int j = 1; j <= 2; ++j) {
      Pose T_ref_c = Pose::Identity();
      T_ref_c.translation() = Eigen::Vector3d(0.01 * j, 0.0, 0.02 * i);
      store->AddFrame(FrameId(10 * i + j), 1'000'000 * i + j, KeyframeId(i), T_ref_c,
                      MakeImages(100 * i + j, 96, 72));
    }
  }
}

void ExpectSameStore(const KeyframeStore& a, const KeyframeStore& b) {
  ASSERT_EQ(a.Ids(), b.Ids());
  const auto fused_a = a.FusedFrames(), fused_b = b.FusedFrames();
  ASSERT_EQ(fused_a.size(), fused_b.size());
  for (std::size_t i = 0; i < fused_a.size(); ++i) {
    const FusedFrameInfo &x = fused_a[i], &y = fused_b[i];
    EXPECT_EQ(y.sequence, i);
    EXPECT_EQ(x.frame, y.frame);
    EXPECT_EQ(x.t_ns, y.t_ns);
    EXPECT_EQ(x.reference, y.reference);
    EXPECT_EQ(x.is_keyframe, y.is_keyframe);
    EXPECT_EQ(x.T_ref_c.matrix(), y.T_ref_c.matrix());
    EXPECT_EQ(x.depth_quantum_m, y.depth_quantum_m);
    EXPECT_EQ(x.image_bytes, y.image_bytes);
    const auto images_a = a.FusedImages(i), images_b = b.FusedImages(i);
    EXPECT_EQ(CompareDepth(images_a->depth, images_b->depth).max_error_m, 0.0);
    EXPECT_TRUE(SameColor(images_a->color, images_b->color));
  }
  EXPECT_EQ(a.pose_version(), b.pose_version());
  const auto infos_a = a.AllInfo(), infos_b = b.AllInfo();
  for (std::size_t i = 0; i < infos_a.size(); ++i) {
    const KeyframeInfo &x = infos_a[i], &y = infos_b[i];
    EXPECT_EQ(x.frame, y.frame);
    EXPECT_EQ(x.t_ns, y.t_ns);
    EXPECT_EQ(x.T_w_c.matrix(), y.T_w_c.matrix());  // bit-exact
    EXPECT_EQ(x.T_w_c_initial.matrix(), y.T_w_c_initial.matrix());
    EXPECT_EQ(x.pose_version, y.pose_version);
    EXPECT_EQ(x.covariance, y.covariance);
    EXPECT_EQ(x.covariance_ok, y.covariance_ok);
    EXPECT_EQ(x.depth_quantum_m, y.depth_quantum_m);
    EXPECT_EQ(x.image_bytes, y.image_bytes);
    ExpectSameMetadata(x.observations, x.features, y.observations, y.features);
    const auto images_a = a.Images(x.id), images_b = b.Images(y.id);
    const DepthComparison cmp = CompareDepth(images_a->depth, images_b->depth);
    EXPECT_EQ(cmp.nan_mismatches, 0);
    EXPECT_EQ(cmp.max_error_m, 0.0);  // the stored bytes themselves round-trip
    EXPECT_TRUE(SameColor(images_a->color, images_b->color));
  }
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  return line;
}

TEST(KeyframeStoreTest, SaveLoadRoundTrip) {
  test::TempDir dir;
  const KeyframeStoreOptions options =
      SpillingOptions(dir, 0.05);  // some keyframes are saved from their spill files
  KeyframeStore store(options);
  FillForCheckpoint(&store, 8);
  ASSERT_GT(store.stats().spilled, 0u);
  Pose moved = store.T_w_c(KeyframeId(3));
  moved.translation() *= 1.01;
  store.SetPoses({{KeyframeId(3), moved}});
  store.SetPoses({{KeyframeId(5), moved}, {KeyframeId(6), moved}});
  store.SetCovariance(KeyframeId(1), Matrix6d::Identity() * 3e-3);

  const std::string ckpt = dir / "ckpt";
  store.Save(ckpt);
  EXPECT_EQ(ReadText(ckpt + "/CURRENT"), "ckpt_0");
  EXPECT_FALSE(fs::exists(ckpt + "/tmp"));
  // Records are immutable: a spilled one is hard-linked from its spill file, not copied.
  ASSERT_TRUE(store.Info(KeyframeId(0)).spilled);
  EXPECT_EQ(fs::hard_link_count(ckpt + "/ckpt_0/img_0.bin"), 2u);

  KeyframeStoreOptions load_options = InMemoryOptions();
  KeyframeStore loaded = KeyframeStore::Load(ckpt, load_options);
  EXPECT_EQ(loaded.stats().spilled, 0u);
  ExpectSameStore(store, loaded);
  EXPECT_EQ(loaded.pose_version(), 2u);
  EXPECT_EQ(loaded.Info(KeyframeId(3)).pose_version, 1u);

  // A loaded store keeps going: new keyframes and versions continue.
  loaded.Add(MakeKeyframe(8));
  EXPECT_EQ(loaded.SetPoses({{KeyframeId(8), moved}}), 3u);

  // A crash mid-save leaves a half-written dir/tmp: the previous checkpoint still loads, and the
  // next Save replaces it.
  fs::create_directories(ckpt + "/tmp");
  test::WriteTextFile(ckpt + "/tmp/store.bin", "half");
  ExpectSameStore(store, KeyframeStore::Load(ckpt, options));  // spills under the budget
  loaded.Save(ckpt);
  EXPECT_EQ(ReadText(ckpt + "/CURRENT"), "ckpt_1");
  EXPECT_FALSE(fs::exists(ckpt + "/ckpt_0"));
  EXPECT_FALSE(fs::exists(ckpt + "/tmp"));
  ExpectSameStore(loaded, KeyframeStore::Load(ckpt, options));
}

// The checkpoint thread's path: a snapshot taken now and written later holds the store as it was
// when taken, although keyframes were added, poses moved and records spilled in between.
TEST(KeyframeStoreTest, ASnapshotWrittenLaterHoldsTheStoreAsTaken) {
  test::TempDir dir;
  const KeyframeStoreOptions options = SpillingOptions(dir, 0.05);
  KeyframeStore store(options);
  FillForCheckpoint(&store, 5);
  const std::size_t spilled_when_taken = store.stats().spilled;
  const std::size_t fused_when_taken = store.FusedFrames().size();  // keyframes and frames
  const KeyframeStore::Snapshot snapshot = store.TakeSnapshot();
  ASSERT_EQ(snapshot.keyframes.size(), 5u);
  ASSERT_EQ(snapshot.fused.size(), fused_when_taken);

  Pose moved = store.T_w_c(KeyframeId(2));
  moved.translation() += Eigen::Vector3d(0.5, 0.0, 0.0);
  store.SetPoses({{KeyframeId(2), moved}});
  store.Add(MakeKeyframe(5, 96, 72));
  store.Add(MakeKeyframe(6, 96, 72));
  ASSERT_GT(store.stats().spilled, spilled_when_taken);  // records in the snapshot spilled since

  const std::string ckpt = dir / "ckpt";
  KeyframeStore::WriteSnapshot(snapshot, ckpt);
  EXPECT_EQ(ReadText(ckpt + "/CURRENT"), "ckpt_0");
  const KeyframeStore loaded = KeyframeStore::Load(ckpt, InMemoryOptions());
  KeyframeStore as_taken(InMemoryOptions());
  FillForCheckpoint(&as_taken, 5);
  ExpectSameStore(as_taken, loaded);
  EXPECT_EQ(loaded.pose_version(), 0u);
  EXPECT_TRUE(loaded.T_w_c(KeyframeId(2)).isApprox(as_taken.T_w_c(KeyframeId(2))));
}

TEST(KeyframeStoreTest, CorruptCheckpointIsAnInputErrorNamingTheFile) {
  test::TempDir dir;
  KeyframeStore store(InMemoryOptions());
  FillForCheckpoint(&store, 3);
  const std::string ckpt = dir / "ckpt";
  auto load_error_file = [&ckpt](std::string* message) {
    try {
      KeyframeStore::Load(ckpt, InMemoryOptions());
    } catch (const InputError& e) {
      *message = e.what();
      return e.context().file;
    }
    ADD_FAILURE() << "expected an InputError";
    return std::string();
  };
  std::string message;

  EXPECT_EQ(load_error_file(&message), ckpt + "/CURRENT");  // no checkpoint yet

  store.Save(ckpt);
  const std::string manifest = ckpt + "/ckpt_0/store.bin";
  {
    std::fstream f(manifest, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(40);
    f.put('\x5a');  // one byte flipped inside the first keyframe's timestamp
  }
  EXPECT_EQ(load_error_file(&message), manifest);
  EXPECT_NE(message.find("checksum"), std::string::npos) << message;

  store.Save(ckpt);  // ckpt_1, intact
  const std::string record = ckpt + "/ckpt_1/img_2.bin";
  fs::resize_file(record, fs::file_size(record) - 100);
  EXPECT_EQ(load_error_file(&message), record);

  store.Save(ckpt);  // ckpt_2
  fs::remove(ckpt + "/ckpt_2/img_1.bin");
  EXPECT_EQ(load_error_file(&message), ckpt + "/ckpt_2/img_1.bin");

  test::WriteTextFile(ckpt + "/CURRENT", "../elsewhere\n");
  EXPECT_EQ(load_error_file(&message), ckpt + "/CURRENT");
}

// Frames that are not keyframes: numbered with the keyframes in the order added, tied to their
// reference, stored and spilled like keyframe images.
TEST(KeyframeStoreTest, FramesTiedToKeyframes) {
  test::TempDir dir;
  const KeyframeStoreOptions options = SpillingOptions(dir, 0.03);  // about three 64x48 frames
  KeyframeStore store(options);
  EXPECT_THROW(store.AddFrame(FrameId(0), 0, KeyframeId(0), Pose::Identity(), {}),
               std::out_of_range);  // no keyframe yet
  std::vector<KeyframeImages> added;
  std::vector<std::int64_t> expected_reference;
  for (int k = 0; k < 4; ++k) {
    Keyframe kf = MakeKeyframe(k);
    added.push_back(kf.images);
    expected_reference.push_back(k);
    store.Add(std::move(kf));
    for (int j = 0; j < 3; ++j) {
      KeyframeImages images = MakeImages(1000 + 10 * k + j, 64, 48);
      if (j == 2) images.color = cv::Mat();  // colour is optional
      Pose T_ref_c = Pose::Identity();
      T_ref_c.translation().x() = 0.1 * (j + 1);
      const std::size_t sequence =
          store.AddFrame(FrameId(10 * k + j + 1), 5 + j, KeyframeId(k), T_ref_c, images);
      EXPECT_EQ(sequence, added.size());
      added.push_back(images);
      expected_reference.push_back(k);
    }
  }
  EXPECT_EQ(store.size(), 4u);
  EXPECT_EQ(store.fused_frames(), 16u);
  const KeyframeStore::Stats s = store.stats();
  EXPECT_EQ(s.fused_frames, 16u);
  EXPECT_EQ(s.in_memory + s.spilled, 16u);
  EXPECT_GE(s.spilled, 10u);
  const std::vector<FusedFrameInfo> fused = store.FusedFrames();
  ASSERT_EQ(fused.size(), 16u);
  for (std::size_t i = 0; i < fused.size(); ++i) {
    EXPECT_EQ(fused[i].sequence, i);
    EXPECT_EQ(fused[i].reference.value(), expected_reference[i]);
    EXPECT_EQ(fused[i].is_keyframe, i % 4 == 0);
    EXPECT_NEAR(fused[i].T_ref_c.translation().x(), i % 4 == 0 ? 0.0 : 0.1 * (i % 4), 1e-15);
    const auto images = store.FusedImages(i);
    const DepthComparison d = CompareDepth(added[i].depth, images->depth);
    EXPECT_EQ(d.nan_mismatches, 0);
    EXPECT_LE(d.max_error_m, 0.0005 + kFloatSlackM);
    EXPECT_TRUE(SameColor(added[i].color, images->color));
  }
  EXPECT_EQ(store.Info(KeyframeId(2)).sequence, 8u);
  EXPECT_EQ(store.FusedFrames(14).size(), 2u);
  EXPECT_THROW(store.FusedImages(16), std::out_of_range);
  // Keyframe ids keep increasing across frames.
  EXPECT_THROW(store.Add(MakeKeyframe(3)), std::invalid_argument);
}

}  // namespace
}  // namespace dg::pipeline
