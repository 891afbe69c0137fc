#pragma once
// Sensor noise and outliers for synthetic depth (issue 3; ALGORITHMS.md §1 noise models).

#include <cstdint>
#include <opencv2/core/mat.hpp>
#include <random>

#include "core/camera.h"

namespace dg::synth {

enum class DepthNoise { kNone, kGaussian, kKinect, kStereo };

struct DepthNoiseOptions {
  DepthNoise model = DepthNoise::kNone;
  double gaussian_sigma_m = 0.005;  ///< kGaussian: sigma of additive depth noise, metres
  /// kKinect: add 0.5 inside the outer rounding of the disparity quantisation, as the published
  /// ICL-NUIM code does (biases depth by half a disparity step; off by default).
  bool kinect_legacy_half_offset = false;
  double kinect_grazing_cutoff_deg = 8.0;  ///< kKinect: drop pixels within this of grazing
  double stereo_baseline_m = 0.12;         ///< kStereo: baseline of the simulated rig, metres
  double stereo_sigma_px = 0.3;            ///< kStereo: disparity noise sigma, pixels
};

/// Labels of the per-pixel outlier image (CV_8UC1).
enum OutlierLabel : std::uint8_t {
  kInlier = 0,
  kFlyingPixel = 1,
  kSparseOutlier = 2,
  kCluster = 3
};

struct OutlierOptions {
  double rate = 0.0;  ///< share of pixels turned into sparse outliers plus cluster outliers
  /// Share of depth-discontinuity pixels turned into flying pixels (when rate > 0).
  double flying_pixel_probability = 0.5;
  double discontinuity_m = 0.1;  ///< a jump larger than this between neighbours is an edge
  double max_depth_m = 8.0;      ///< sparse and cluster outliers get depths in [0.3, this]
};

/// Applies `options.model` to `depth` (CV_32FC1, NaN invalid) in place. `cos_incidence` is the
/// renderer's cosine between view ray and normal (needed by kKinect).
///  - kGaussian: z += N(0, sigma).
///  - kKinect (ICL-NUIM): bilinear lookup at a pixel shift of N(0,1)/3 px in u and v; axial noise
///    sigma = (0.8 + 0.035 theta/(pi/2 - theta)) z/f; disparity quantisation
///    z = 35130 / round(35130 / round(100 z) + N(0,1)/6) / 100; pixels within the grazing cutoff
///    are dropped.
///  - kStereo: disparity d = f B / z + N(0, sigma_d), z = f B / d (sigma_z = z^2 sigma_d / (f B)).
void ApplyDepthNoise(const DepthNoiseOptions& options, const Camera& camera,
                     const cv::Mat& cos_incidence, std::mt19937_64* rng, cv::Mat* depth);

/// Injects outliers into `depth` and returns the label image (CV_8UC1, OutlierLabel).
/// Half of `rate` goes to sparse uniform outliers, half to isolated clusters of 2-4 px radius;
/// flying pixels interpolate between the two sides of depth discontinuities.
cv::Mat InjectOutliers(const OutlierOptions& options, std::mt19937_64* rng, cv::Mat* depth);

/// How well a filter removed the injected outliers: over the pixels valid before filtering,
/// outliers (any label but kInlier) removed and inliers lost. Add() accumulates frames.
struct OutlierRemovalScore {
  std::size_t inliers = 0, inliers_lost = 0, outliers = 0, outliers_removed = 0;
  /// Per OutlierLabel (index kFlyingPixel..kCluster; [kInlier] unused): outliers and removed.
  std::size_t by_label[kCluster + 1] = {}, removed_by_label[kCluster + 1] = {};
  /// before / after: CV_32FC1 depth before and after the filter (removed = non-finite after);
  /// labels: the CV_8UC1 image InjectOutliers returned for `before`.
  void Add(const cv::Mat& before, const cv::Mat& after, const cv::Mat& labels);
  double Recall() const { return outliers ? double(outliers_removed) / double(outliers) : 0.0; }
  double InlierLoss() const { return inliers ? double(inliers_lost) / double(inliers) : 0.0; }
  /// Recall over the outliers of one label; 0 when there were none.
  double Recall(OutlierLabel label) const {
    return by_label[label] ? double(removed_by_label[label]) / double(by_label[label]) : 0.0;
  }
};

/// Adds N(0, sigma) intensity noise to an 8-bit image (any channel count), saturating.
void AddImageNoise(double sigma, std::mt19937_64* rng, cv::Mat* image);

}  // namespace dg::synth
