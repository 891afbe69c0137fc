#include "io/synth/noise.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace dg::synth {

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Bilinear depth at a sub-pixel location; NaN when any of the 4 neighbours is invalid.
float Bilinear(const cv::Mat& depth, double u, double v) {
  const int u0 = static_cast<int>(std::floor(u));
  const int v0 = static_cast<int>(std::floor(v));
  if (u0 < 0 || v0 < 0 || u0 + 1 >= depth.cols || v0 + 1 >= depth.rows) {
    const int ur = std::clamp(static_cast<int>(std::lround(u)), 0, depth.cols - 1);
    const int vr = std::clamp(static_cast<int>(std::lround(v)), 0, depth.rows - 1);
    return depth.at<float>(vr, ur);
  }
  const double fu = u - u0;
  const double fv = v - v0;
  const float a = depth.at<float>(v0, u0), b = depth.at<float>(v0, u0 + 1);
  const float c = depth.at<float>(v0 + 1, u0), d = depth.at<float>(v0 + 1, u0 + 1);
  if (std::isnan(a) || std::isnan(b) || std::isnan(c) || std::isnan(d)) return kNaN;
  return static_cast<float>((1 - fv) * ((1 - fu) * a + fu * b) + fv * ((1 - fu) * c + fu * d));
}

}  // namespace

void ApplyDepthNoise(const DepthNoiseOptions& options, const Camera& camera,
                     const cv::Mat& cos_incidence, std::mt19937_64* rng, cv::Mat* depth) {
  std::normal_distribution<double> n01(0.0, 1.0);
  cv::Mat& z = *depth;
  switch (options.model) {
    case DepthNoise::kNone:
      return;
    case DepthNoise::kGaussian:
      for (int v = 0; v < z.rows; ++v) {
        float* row = z.ptr<float>(v);
        for (int u = 0; u < z.cols; ++u) {
          if (!std::isnan(row[u]))
            row[u] += static_cast<float>(options.gaussian_sigma_m * n01(*rng));
        }
      }
      return;
    case DepthNoise::kStereo: {
      const double fb = camera.fx * options.stereo_baseline_m;
      for (int v = 0; v < z.rows; ++v) {
        float* row = z.ptr<float>(v);
        for (int u = 0; u < z.cols; ++u) {
          if (std::isnan(row[u])) continue;
          const double d = fb / row[u] + options.stereo_sigma_px * n01(*rng);
          row[u] = d > 0.0 ? static_cast<float>(fb / d) : kNaN;
        }
      }
      return;
    }
    case DepthNoise::kKinect: {
      const cv::Mat clean = z.clone();
      const double cos_cutoff = std::sin(options.kinect_grazing_cutoff_deg * M_PI / 180.0);
      const double f = camera.fx;
      for (int v = 0; v < z.rows; ++v) {
        float* row = z.ptr<float>(v);
        const float* cos_row = cos_incidence.ptr<float>(v);
        for (int u = 0; u < z.cols; ++u) {
          // Grazing: the angle between ray and surface is below the cutoff, i.e. the angle
          // between ray and normal is above 90 deg - cutoff.
          if (std::isnan(clean.at<float>(v, u)) || cos_row[u] < cos_cutoff) {
            row[u] = kNaN;
            continue;
          }
          const float shifted = Bilinear(clean, u + n01(*rng) / 3.0, v + n01(*rng) / 3.0);
          if (std::isnan(shifted)) {
            row[u] = kNaN;
            continue;
          }
          const double theta = std::acos(std::clamp<double>(cos_row[u], 0.0, 1.0));
          const double sigma = (0.8 + 0.035 * theta / (M_PI / 2 - theta)) * shifted / f;
          const double noisy = shifted + sigma * n01(*rng);
          const double cm = std::round(100.0 * noisy);
          if (cm <= 0.0) {
            row[u] = kNaN;
            continue;
          }
          double disparity = 35130.0 / cm + n01(*rng) / 6.0;
          if (options.kinect_legacy_half_offset) disparity += 0.5;
          const double q = std::round(disparity);
          row[u] = q > 0.0 ? static_cast<float>(35130.0 / q / 100.0) : kNaN;
        }
      }
      return;
    }
  }
}

void OutlierRemovalScore::Add(const cv::Mat& before, const cv::Mat& after, const cv::Mat& labels) {
  for (int v = 0; v < before.rows; ++v) {
    for (int u = 0; u < before.cols; ++u) {
      if (!std::isfinite(before.at<float>(v, u))) continue;
      const bool gone = !std::isfinite(after.at<float>(v, u));
      const std::uint8_t label = labels.at<std::uint8_t>(v, u);
      if (label == kInlier) {
        ++inliers;
        inliers_lost += gone;
      } else {
        ++outliers;
        outliers_removed += gone;
        if (label <= kCluster) {
          ++by_label[label];
          removed_by_label[label] += gone;
        }
      }
    }
  }
}

cv::Mat InjectOutliers(const OutlierOptions& options, std::mt19937_64* rng, cv::Mat* depth) {
  cv::Mat labels(depth->rows, depth->cols, CV_8UC1, cv::Scalar(kInlier));
  if (options.rate <= 0.0) return labels;
  cv::Mat& z = *depth;
  const cv::Mat clean = z.clone();
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::uniform_int_distribution<int> pick_u(0, z.cols - 1), pick_v(0, z.rows - 1);
  auto random_depth = [&] {
    return static_cast<float>(0.3 + uni(*rng) * (options.max_depth_m - 0.3));
  };

  // Flying pixels: between the two sides of a discontinuity, on the nearer (foreground) pixel.
  for (int v = 1; v + 1 < z.rows; ++v) {
    for (int u = 1; u + 1 < z.cols; ++u) {
      const float c = clean.at<float>(v, u);
      if (std::isnan(c)) continue;
      float far = c;
      for (const auto& [du, dv] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
        const float n = clean.at<float>(v + dv, u + du);
        if (!std::isnan(n) && n - c > options.discontinuity_m && n > far) far = n;
      }
      if (far > c && uni(*rng) < options.flying_pixel_probability) {
        z.at<float>(v, u) = static_cast<float>(c + (0.2 + 0.6 * uni(*rng)) * (far - c));
        labels.at<std::uint8_t>(v, u) = kFlyingPixel;
      }
    }
  }
  const double total = static_cast<double>(z.rows) * z.cols;
  const long sparse = std::lround(0.5 * options.rate * total);
  for (long i = 0; i < sparse; ++i) {
    const int u = pick_u(*rng), v = pick_v(*rng);
    z.at<float>(v, u) = random_depth();
    labels.at<std::uint8_t>(v, u) = kSparseOutlier;
  }
  // Clusters: discs of radius 2-4 px (about 25 px each on average).
  long cluster_pixels = std::lround(0.5 * options.rate * total);
  while (cluster_pixels > 0) {
    const int cu = pick_u(*rng), cv0 = pick_v(*rng);
    const int r = 2 + static_cast<int>(uni(*rng) * 3.0);
    const float d = random_depth();
    for (int dv = -r; dv <= r; ++dv) {
      for (int du = -r; du <= r; ++du) {
        const int u = cu + du, v = cv0 + dv;
        if (du * du + dv * dv > r * r || u < 0 || v < 0 || u >= z.cols || v >= z.rows) continue;
        z.at<float>(v, u) = d;
        labels.at<std::uint8_t>(v, u) = kCluster;
        --cluster_pixels;
      }
    }
  }
  return labels;
}

void AddImageNoise(double sigma, std::mt19937_64* rng, cv::Mat* image) {
  if (sigma <= 0.0) return;
  std::normal_distribution<double> n(0.0, sigma);
  cv::Mat& img = *image;
  const int count = img.cols * img.channels();
  for (int v = 0; v < img.rows; ++v) {
    std::uint8_t* row = img.ptr<std::uint8_t>(v);
    for (int i = 0; i < count; ++i) {
      row[i] = static_cast<std::uint8_t>(std::clamp(std::lround(row[i] + n(*rng)), 0L, 255L));
    }
  }
}

}  // namespace dg::synth
