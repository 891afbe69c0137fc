#include "tracking/features.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace dg::tracking {

void FeatureOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (max_features < 10) fail("features.max_features", "must be >= 10");
  if (pyramid_levels < 1 || pyramid_levels > 12) fail("features.pyramid_levels", "must be 1..12");
  if (!(pyramid_scale > 1.0 && pyramid_scale <= 2.0))
    fail("features.pyramid_scale", "must be in (1, 2]");
  if (fast_threshold < 1 || fast_threshold > 100) fail("features.fast_threshold", "must be 1..100");
  if (grid_cell_px < 8) fail("features.grid_cell_px", "must be >= 8");
  if (!(oversample >= 1.0 && oversample <= 10.0)) fail("features.oversample", "must be in [1, 10]");
  if (edge_threshold_px < 16) fail("features.edge_threshold_px", "must be >= 16 (ORB patch)");
}

struct FeatureExtractor::Impl {
  cv::Ptr<cv::ORB> orb;
};

FeatureExtractor::FeatureExtractor(const FeatureOptions& options)
    : options_(options), impl_(std::make_unique<Impl>()) {
  options_.Check();
  impl_->orb = cv::ORB::create(static_cast<int>(options_.max_features * options_.oversample),
                               static_cast<float>(options_.pyramid_scale), options_.pyramid_levels,
                               options_.edge_threshold_px, 0, 2, cv::ORB::HARRIS_SCORE, 31,
                               options_.fast_threshold);
}

FeatureExtractor::~FeatureExtractor() = default;
FeatureExtractor::FeatureExtractor(FeatureExtractor&&) noexcept = default;
FeatureExtractor& FeatureExtractor::operator=(FeatureExtractor&&) noexcept = default;

Features FeatureExtractor::Extract(const cv::Mat& gray) const {
  CV_Assert(gray.type() == CV_8UC1);
  return options_.fast_grid ? ExtractFastGrid(gray) : ExtractOrb(gray);
}

Features FeatureExtractor::ExtractOrb(const cv::Mat& gray) const {
  std::vector<cv::KeyPoint> all;
  cv::Mat all_descriptors;
  impl_->orb->detectAndCompute(gray, cv::noArray(), all, all_descriptors);
  const std::vector<int> keep =
      BucketKeypoints(all, gray.cols, gray.rows, options_.grid_cell_px, options_.max_features);
  Features f;
  f.keypoints.reserve(keep.size());
  f.descriptors.create(static_cast<int>(keep.size()), 32, CV_8UC1);
  for (std::size_t i = 0; i < keep.size(); ++i) {
    f.keypoints.push_back(all[keep[i]]);
    all_descriptors.row(keep[i]).copyTo(f.descriptors.row(static_cast<int>(i)));
  }
  return f;
}

namespace {

constexpr int kHalfPatch = 15;  // ORB's 31 px patch

// Half widths of the circular patch per row offset (OpenCV ORB's umax, symmetric).
std::array<int, kHalfPatch + 1> CircleHalfWidths() {
  std::array<int, kHalfPatch + 1> umax{};
  const int vmax = static_cast<int>(std::floor(kHalfPatch * std::sqrt(2.0) / 2 + 1));
  const int vmin = static_cast<int>(std::ceil(kHalfPatch * std::sqrt(2.0) / 2));
  for (int v = 0; v <= vmax; ++v)
    umax[static_cast<std::size_t>(v)] =
        static_cast<int>(std::lround(std::sqrt(double(kHalfPatch * kHalfPatch) - v * v)));
  for (int v = kHalfPatch, v0 = 0; v >= vmin; --v) {
    while (umax[static_cast<std::size_t>(v0)] == umax[static_cast<std::size_t>(v0 + 1)]) ++v0;
    umax[static_cast<std::size_t>(v)] = v0;
    ++v0;
  }
  return umax;
}

// Orientation by the intensity centroid of the circular patch (Rublee et al. 2011, ORB), degrees.
float IntensityCentroidAngle(const cv::Mat& img, int x, int y,
                             const std::array<int, kHalfPatch + 1>& umax) {
  int m01 = 0, m10 = 0;
  const unsigned char* center = img.ptr<unsigned char>(y) + x;
  for (int u = -kHalfPatch; u <= kHalfPatch; ++u) m10 += u * center[u];
  const auto step = static_cast<int>(img.step1());
  for (int v = 1; v <= kHalfPatch; ++v) {
    int v_sum = 0;
    const int d = umax[static_cast<std::size_t>(v)];
    for (int u = -d; u <= d; ++u) {
      const int above = center[u - v * step], below = center[u + v * step];
      v_sum += below - above;
      m10 += u * (below + above);
    }
    m01 += v * v_sum;
  }
  float a = cv::fastAtan2(static_cast<float>(m01), static_cast<float>(m10));
  return a;
}

}  // namespace

Features FeatureExtractor::ExtractFastGrid(const cv::Mat& gray) const {
  static const std::array<int, kHalfPatch + 1> umax = CircleHalfWidths();
  const int levels = options_.pyramid_levels;
  const double s = options_.pyramid_scale;
  // Level budgets as OpenCV ORB: geometric in 1/s, summing to oversample x max_features.
  const double factor = 1.0 / s;
  const double wanted = options_.max_features * options_.oversample;
  double per_level = wanted * (1.0 - factor) / (1.0 - std::pow(factor, levels));
  // The patch and the angle window must stay inside the level image.
  const int edge = std::max(options_.edge_threshold_px, kHalfPatch + 1);
  std::vector<cv::Mat> pyramid(static_cast<std::size_t>(levels));
  std::vector<cv::KeyPoint> all;
  all.reserve(static_cast<std::size_t>(wanted) + 64);
  std::vector<cv::KeyPoint> level_kps;
  for (int l = 0; l < levels; ++l) {
    const double scale = std::pow(s, l);
    cv::Mat& img = pyramid[static_cast<std::size_t>(l)];
    if (l == 0) {
      img = gray;
    } else {
      const cv::Size size(static_cast<int>(std::lround(gray.cols / scale)),
                          static_cast<int>(std::lround(gray.rows / scale)));
      cv::resize(pyramid[static_cast<std::size_t>(l - 1)], img, size, 0, 0, cv::INTER_LINEAR);
    }
    if (img.cols <= 2 * edge || img.rows <= 2 * edge) break;
    level_kps.clear();
    cv::FAST(img(cv::Rect(edge, edge, img.cols - 2 * edge, img.rows - 2 * edge)), level_kps,
             options_.fast_threshold, true);
    const int budget = static_cast<int>(std::lround(per_level));
    per_level *= factor;
    if (static_cast<int>(level_kps.size()) > budget)
      cv::KeyPointsFilter::retainBest(level_kps, budget);
    for (cv::KeyPoint& k : level_kps) {
      k.pt.x = static_cast<float>((k.pt.x + edge) * scale);
      k.pt.y = static_cast<float>((k.pt.y + edge) * scale);
      k.octave = l;
      k.size = static_cast<float>(31.0 * scale);
      all.push_back(k);
    }
  }
  const std::vector<int> keep =
      BucketKeypoints(all, gray.cols, gray.rows, options_.grid_cell_px, options_.max_features);
  Features f;
  f.keypoints.reserve(keep.size());
  for (int i : keep) {
    cv::KeyPoint k = all[static_cast<std::size_t>(i)];
    const double scale = std::pow(s, k.octave);
    const cv::Mat& img = pyramid[static_cast<std::size_t>(k.octave)];
    const int x = std::clamp(static_cast<int>(std::lround(k.pt.x / scale)), kHalfPatch,
                             img.cols - kHalfPatch - 1);
    const int y = std::clamp(static_cast<int>(std::lround(k.pt.y / scale)), kHalfPatch,
                             img.rows - kHalfPatch - 1);
    k.angle = IntensityCentroidAngle(img, x, y, umax);
    f.keypoints.push_back(k);
  }
  // OpenCV ORB with the keypoints given: blurred pyramid and steered descriptors only (it keeps
  // the angles; keypoints it drops at the border leave `keypoints` too).
  impl_->orb->compute(gray, f.keypoints, f.descriptors);
  if (f.descriptors.empty()) f.descriptors.create(0, 32, CV_8UC1);
  return f;
}

std::vector<int> BucketKeypoints(const std::vector<cv::KeyPoint>& keypoints, int width, int height,
                                 int cell_px, int max_keypoints) {
  const int n = static_cast<int>(keypoints.size());
  if (n <= max_keypoints) {
    std::vector<int> all(n);
    for (int i = 0; i < n; ++i) all[i] = i;
    return all;
  }
  const int cols = (width + cell_px - 1) / cell_px;
  const int rows = (height + cell_px - 1) / cell_px;
  const int per_cell = (max_keypoints + cols * rows - 1) / (cols * rows);
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return keypoints[a].response > keypoints[b].response; });
  std::vector<int> count(static_cast<std::size_t>(cols * rows), 0);
  std::vector<char> taken(n, 0);
  int kept = 0;
  for (int i : order) {
    const int cx = std::clamp(static_cast<int>(keypoints[i].pt.x) / cell_px, 0, cols - 1);
    const int cy = std::clamp(static_cast<int>(keypoints[i].pt.y) / cell_px, 0, rows - 1);
    int& c = count[static_cast<std::size_t>(cy * cols + cx)];
    if (c < per_cell && kept < max_keypoints) {
      ++c;
      taken[i] = 1;
      ++kept;
    }
  }
  for (int i : order) {
    if (kept >= max_keypoints) break;
    if (!taken[i]) {
      taken[i] = 1;
      ++kept;
    }
  }
  std::vector<int> result;
  result.reserve(kept);
  for (int i = 0; i < n; ++i)
    if (taken[i]) result.push_back(i);
  return result;
}

int DescriptorDistance(const unsigned char* a, const unsigned char* b) {
  int d = 0;
  for (int k = 0; k < 4; ++k) {
    std::uint64_t x, y;
    std::memcpy(&x, a + 8 * k, 8);
    std::memcpy(&y, b + 8 * k, 8);
    d += __builtin_popcountll(x ^ y);
  }
  return d;
}

}  // namespace dg::tracking
