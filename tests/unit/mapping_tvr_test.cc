// TVR, the standalone depth denoiser (thesis §6.2; TGV² over inverse depth, mapping/tvr_filter.h):
// error against the rendered ground truth before and after, clean planes, depth jumps.

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <opencv2/core.hpp>
#include <random>

#include "io/synth/noise.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/synth/trajectories.h"
#include "mapping/tvr_filter.h"
#include "tests/unit/mapping_test_util.h"

namespace dg::mapping {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// RMS of (a - truth) over pixels valid in both; `mask` (CV_8UC1) selects pixels when given.
double RmsError(const cv::Mat& a, const cv::Mat& truth, const cv::Mat& mask = cv::Mat()) {
  double sum = 0.0;
  std::size_t n = 0;
  for (int v = 0; v < a.rows; ++v) {
    for (int u = 0; u < a.cols; ++u) {
      if (!mask.empty() && !mask.at<std::uint8_t>(v, u)) continue;
      const float x = a.at<float>(v, u), t = truth.at<float>(v, u);
      if (!std::isfinite(x) || !std::isfinite(t)) continue;
      sum += (x - t) * (x - t);
      ++n;
    }
  }
  return n ? std::sqrt(sum / n) : 0.0;
}

// Pixels with a 4-neighbour more than `jump_m` away in the ground truth.
cv::Mat EdgeMask(const cv::Mat& truth, float jump_m) {
  cv::Mat mask(truth.size(), CV_8UC1, cv::Scalar(0));
  for (int v = 1; v + 1 < truth.rows; ++v) {
    for (int u = 1; u + 1 < truth.cols; ++u) {
      const float c = truth.at<float>(v, u);
      for (const auto& [du, dv] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
        if (std::abs(truth.at<float>(v + dv, u + du) - c) > jump_m) mask.at<std::uint8_t>(v, u) = 1;
      }
    }
  }
  return mask;
}

TEST(Tvr, CleanSlantedPlaneIsUnchanged) {
  // A plane is affine in inverse depth and w starts at its gradient: TGV² leaves it as it is
  // even when forced to smooth (a given sigma instead of the estimate, which is ~0 here).
  const Camera cam = test::SmallCamera();
  const cv::Mat plane = test::PlaneDepth(cam, test::AxisAlignedPose({0, 0, 0}),
                                         Eigen::Vector3d(0.4, -0.3, 1.0).normalized(), 1.5);
  cv::Mat depth = plane.clone();
  TvrDenoiser estimated(TvrOptions{});
  const TvrResult r = estimated.Denoise(&depth);
  EXPECT_EQ(r.pixels, static_cast<std::size_t>(cam.width * cam.height));
  EXPECT_EQ(r.cut_edges, 0u);
  EXPECT_LT(r.sigma_per_m, 1e-5);
  EXPECT_LT(RmsError(depth, plane), 1e-6);
  TvrOptions forced;
  forced.inverse_depth_sigma_per_m = 0.01;  // as if the data were noisy (1 cm at 1 m)
  depth = plane.clone();
  TvrDenoiser(forced).Denoise(&depth);
  double max_error = 0.0;
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u)
      max_error =
          std::max<double>(max_error, std::abs(depth.at<float>(v, u) - plane.at<float>(v, u)));
  std::printf("clean slanted plane, sigma forced to 0.01/m: max change %.2e m\n", max_error);
  EXPECT_LT(max_error, 1e-5);
}

TEST(Tvr, NoisyRoomErrorDropsAndJumpsStaySharp) {
  // The synthetic room at 320 x 240 with stereo noise (sigma_d 0.5 px, B = 12 cm: 1.6 cm at 1 m,
  // 6.3 cm at 2 m) and with Kinect noise (ICL-NUIM model). The error is split into pixels next to
  // a jump of the truth (> 10 cm) and the rest: the Kinect model's sub-pixel shift makes flying
  // pixels at jumps (RMS ~0.3 m) that a denoiser must leave alone rather than fix.
  const synth::Scene scene = synth::BuildRoom(1);
  const Camera cam{262.5, 262.5, 159.5, 119.5, 320, 240};
  const Trajectory traj =
      synth::MakeTrajectory(synth::SceneKind::kRoom, synth::TrajectoryKind::kOrbit, 5, 30);
  for (const auto model : {synth::DepthNoise::kStereo, synth::DepthNoise::kKinect}) {
    std::mt19937_64 rng(11);
    synth::DepthNoiseOptions noise;
    noise.model = model;
    noise.stereo_sigma_px = 0.5;
    double before = 0.0, after = 0.0, edge_before = 0.0, edge_after = 0.0, ms = 0.0;
    TvrDenoiser tvr(TvrOptions{});
    for (std::size_t f = 0; f < traj.size(); f += 2) {
      const synth::RenderedView view = synth::Render(scene, cam, traj[f].T_w_c);
      cv::Mat noisy = view.depth.clone();
      synth::ApplyDepthNoise(noise, cam, view.cos_incidence, &rng, &noisy);
      cv::Mat denoised = noisy.clone();
      const auto start = std::chrono::steady_clock::now();
      tvr.Denoise(&denoised);
      ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                .count();
      // Invalid stays invalid, valid stays valid.
      for (int v = 0; v < noisy.rows; ++v)
        for (int u = 0; u < noisy.cols; ++u)
          ASSERT_EQ(std::isfinite(noisy.at<float>(v, u)), std::isfinite(denoised.at<float>(v, u)));
      const cv::Mat edges = EdgeMask(view.depth, 0.1f);
      const cv::Mat smooth = edges == 0;
      before += RmsError(noisy, view.depth, smooth);
      after += RmsError(denoised, view.depth, smooth);
      edge_before += RmsError(noisy, view.depth, edges);
      edge_after += RmsError(denoised, view.depth, edges);
    }
    const char* name = model == synth::DepthNoise::kStereo ? "stereo" : "kinect";
    std::printf(
        "TVR room 320x240 %s: RMS away from jumps %.2f -> %.2f mm (%.2fx), at jumps %.2f -> %.2f "
        "mm, "
        "%.0f ms/frame\n",
        name, 1e3 * before / 3, 1e3 * after / 3, before / after, 1e3 * edge_before / 3,
        1e3 * edge_after / 3, ms / 3);
    EXPECT_LT(after, 0.6 * before) << name;
    EXPECT_LT(edge_after, 1.1 * edge_before) << name << ": smoothing across jumps";
  }
}

TEST(Tvr, StepBetweenTwoPlanesIsNotBlurred) {
  // Left half at 1 m, right half at 2 m, stereo-like noise uniform in inverse depth
  // (sigma_rho = 0.01 / m: 1 cm at 1 m, 4 cm at 2 m). No pixel may be pulled across the jump.
  const int w = 80, h = 60;
  cv::Mat truth(h, w, CV_32FC1), noisy(h, w, CV_32FC1);
  std::mt19937_64 rng(2);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      truth.at<float>(v, u) = u < w / 2 ? 1.0f : 2.0f;
      noisy.at<float>(v, u) =
          static_cast<float>(1.0 / (1.0 / truth.at<float>(v, u) + 0.01 * n01(rng)));
    }
  }
  noisy.at<float>(5, 5) = kNaN;
  cv::Mat denoised = noisy.clone();
  const TvrResult r = TvrDenoiser(TvrOptions{}).Denoise(&denoised);
  EXPECT_NEAR(r.sigma_per_m, 0.01, 0.002) << "the estimated inverse-depth noise";
  EXPECT_EQ(r.cut_edges, static_cast<std::size_t>(h)) << "exactly the jump is cut";
  EXPECT_TRUE(std::isnan(denoised.at<float>(5, 5)));
  double max_edge_error = 0.0;
  for (int v = 0; v < h; ++v) {
    for (const int u : {w / 2 - 1, w / 2}) {
      max_edge_error = std::max<double>(
          max_edge_error, std::abs(1.0 / denoised.at<float>(v, u) - 1.0 / truth.at<float>(v, u)));
    }
  }
  cv::Mat edge(h, w, CV_8UC1, cv::Scalar(0));
  edge.colRange(w / 2 - 1, w / 2 + 1).setTo(1);
  std::printf(
      "step: RMS %.2f -> %.2f mm; at the jump %.2f -> %.2f mm; max |d rho| at the jump "
      "%.4f /m\n",
      1e3 * RmsError(noisy, truth), 1e3 * RmsError(denoised, truth),
      1e3 * RmsError(noisy, truth, edge), 1e3 * RmsError(denoised, truth, edge), max_edge_error);
  EXPECT_LT(RmsError(denoised, truth), 0.5 * RmsError(noisy, truth));
  EXPECT_LT(RmsError(denoised, truth, edge), RmsError(noisy, truth, edge));
  EXPECT_LT(max_edge_error, 4 * 0.01) << "within 4 sigma: nothing pulled across 0.5 /m";
}

TEST(Tvr, IsDeterministicAndOptionsNameTheBadKey) {
  const Camera cam = test::SmallCamera();
  cv::Mat a = test::FrontoParallelDepth(cam, 2.0);
  cv::theRNG().state = 4;
  cv::randn(a, 2.0, 0.02);
  cv::Mat b = a.clone();
  TvrDenoiser(TvrOptions{}).Denoise(&a);
  TvrDenoiser(TvrOptions{}).Denoise(&b);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
  TvrOptions o;
  o.tgv_weight = 0.0;
  EXPECT_NE(test::InputErrorMessage([&] { TvrDenoiser d(o); }).find("tvr.tgv_weight"),
            std::string::npos);
  o = {};
  o.iterations = -1;
  EXPECT_NE(test::InputErrorMessage([&] { TvrDenoiser d(o); }).find("tvr.iterations"),
            std::string::npos);
}

}  // namespace
}  // namespace dg::mapping
