// The per-frame depth noise estimate (mapping/depth_noise.h) against the sigma of the noise added
// to rendered depth of the synthetic room.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <random>

#include "io/synth/noise.h"
#include "mapping/depth_noise.h"
#include "tests/unit/mapping_test_util.h"

namespace dg::mapping {
namespace {

using ::testing::HasSubstr;

double EstimateWithGaussianNoise(double sigma_m, std::uint64_t seed) {
  test::RoomFrames room = test::RenderRoom(Camera{262.5, 262.5, 159.5, 119.5, 320, 240}, 3);
  synth::DepthNoiseOptions noise;
  noise.model = sigma_m > 0 ? synth::DepthNoise::kGaussian : synth::DepthNoise::kNone;
  noise.gaussian_sigma_m = sigma_m;
  std::mt19937_64 rng(seed);
  double worst = 0.0;
  for (cv::Mat& depth : room.depth) {
    synth::ApplyDepthNoise(noise, room.camera, {}, &rng, &depth);
    const DepthNoiseEstimate e = EstimateDepthNoise(depth, {});
    EXPECT_GT(e.samples, 20'000u);
    const double error = sigma_m > 0 ? std::abs(e.sigma_m / sigma_m - 1.0) : e.sigma_m;
    worst = std::max(worst, error);
  }
  return worst;
}

TEST(DepthNoise, RecoversTheSigmaOfGaussianNoise) {
  const double err_1cm = EstimateWithGaussianNoise(0.01, 3);
  const double err_3mm = EstimateWithGaussianNoise(0.003, 4);
  std::printf("[ depth noise ] worst relative error: sigma 1 cm %.3f, 3 mm %.3f\n", err_1cm,
              err_3mm);
  EXPECT_LT(err_1cm, 0.1);
  EXPECT_LT(err_3mm, 0.1);
}

TEST(DepthNoise, CleanDepthEstimatesNearZero) {
  const double sigma_m = EstimateWithGaussianNoise(0.0, 5);
  std::printf("[ depth noise ] clean render: %.3g m\n", sigma_m);
  EXPECT_LT(sigma_m, 3e-4) << "a tenth of 3 mm";
}

TEST(DepthNoise, EmptyAndBadInput) {
  const cv::Mat nan(20, 20, CV_32FC1, cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  EXPECT_EQ(EstimateDepthNoise(nan, {}).samples, 0u);
  EXPECT_EQ(EstimateDepthNoise(nan, {}).sigma_m, 0.0);
  EXPECT_THAT(test::InputErrorMessage([] { EstimateDepthNoise(cv::Mat(4, 4, CV_16UC1), {}); }),
              HasSubstr("key 'depth'"));
  DepthNoiseEstimateOptions o;
  o.kept_fraction = 0.0;
  EXPECT_THAT(test::InputErrorMessage([&] { o.Check(); }), HasSubstr("key 'kept_fraction'"));
}

TEST(DepthNoise, TruncationHoldsTheNoise) {
  EXPECT_DOUBLE_EQ(TruncationForNoise(0.0, 0.02), 0.08);   // clean: the 4-voxel floor
  EXPECT_DOUBLE_EQ(TruncationForNoise(0.01, 0.02), 0.08);  // 6 sigma = 6 cm < 8 cm
  EXPECT_DOUBLE_EQ(TruncationForNoise(0.03, 0.02), 0.18);  // 6 sigma = 18 cm
  EXPECT_DOUBLE_EQ(TruncationForNoise(0.03, 0.02, 2.0, 3.0), 0.09);
}

}  // namespace
}  // namespace dg::mapping
